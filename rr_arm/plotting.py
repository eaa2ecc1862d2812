"""Figures of a run: the arm's configurations, its path, gains and tracking, model mismatch.

(rr_arm.study_plots has the figures that compare runs as a parameter moves.)

Each public plot function takes ``ax=`` or ``fig=`` and returns the figure;
none calls ``plt.show()``, so notebooks and the CLI share them. Each draws
under one style, its legends and labels placed where they cover nothing
(rr_arm.plot_layout). matplotlib is imported inside functions only, so
simulating does not pay for it.
"""

import numpy as np

from rr_arm.plot_layout import (
    AXIS_COLORS,
    CORNERS,
    LEGEND_LOCATIONS,
    PATH_COLOR,
    REFERENCE_COLOR,
    TaskView,
    new_axes,
    place_legend,
    place_legends,
    pyplot,
    root_figure,
    styled,
)


def draw_workspace(ax, workspace):
    """Draws the constrained workspace's inner and outer circles on ``ax``."""
    angles = np.linspace(0.0, 2.0 * np.pi, 361)
    for radius, label in (
        (workspace.outer_radius, "workspace boundary r(δθ), r(π − δθ)"),
        (workspace.inner_radius, None),
    ):
        ax.plot(
            radius * np.cos(angles), radius * np.sin(angles), "--", color="0.6", lw=1, label=label
        )


def draw_arm(ax, kinematics, joint_positions, *, color, label, view=None):
    """Draws the arm's links from the plant's frame positions at ``joint_positions``."""
    view = view or TaskView(kinematics.task_coordinates)
    points = view.world(kinematics.link_points(joint_positions))
    ax.plot(points[:, 0], points[:, 1], "-", color=color, lw=4, solid_capstyle="round", label=label)
    ax.plot(points[:-1, 0], points[:-1, 1], "o", color="k", ms=5, zorder=3)
    ax.plot(points[-1, 0], points[-1, 1], "o", color=color, mec="k", ms=6, zorder=3)


def arm_name(kinematics):
    """The arm's name: its model's (the URDF's robot name), as the plant holds it."""
    plant = kinematics.plant
    return plant.GetModelInstanceName(kinematics.end_effector_frame.model_instance())


@styled
def plot_configurations(
    result, kinematics, *, workspace=None, waypoints=(), run=None, title=None, ax=None
):
    """The report's Fig. 2: the arm at its initial, interim and final configurations.

    A planar task is drawn in its plane. A spatial one is drawn in two
    orthogonal views of the world, each with its axes in metres: from
    above (x, y), and from the side (x or y, whichever the arm spans more
    of, and z).

    Args:
        result: a SimulationResult; its joint positions give the
            configurations at t = 0, mid-trajectory (half the path's
            duration) and the end.
        kinematics: the simulated arm's ArmKinematics, whose MultibodyPlant
            frames draw the links.
        workspace: the shipped 2R's Workspace ring to draw, or None.
        waypoints: intermediate points to mark (m, task coordinates).
        run: what ran, for the title (e.g. "R = 0.1 I"), or None.
        title: the whole title, or None for one naming the arm and ``run``.
        ax: axes to draw on: one for a planar task, a pair (above, side)
            for a spatial one; a new figure when None (widened to hold the
            legend beside the axes when it fits nowhere inside).
    """
    interim_time = result.path_duration / 2
    instants = [
        (0, "(a) initial, t = 0 s", "tab:blue"),
        (int(np.argmin(np.abs(result.time - interim_time))), "(b) interim", "tab:purple"),
        (len(result.time) - 1, "(c) final", "tab:red"),
    ]
    arms = [kinematics.link_points(result.joint_positions[i]) for i, _, _ in instants]
    if title is None:
        title = f"{arm_name(kinematics)}: initial, interim and final configurations"
        if run:
            title = f"{title}, {run}"
    coordinates = kinematics.task_coordinates
    if TaskView(coordinates).planar:
        grow = ax is None
        fig, ax = new_axes(ax, (6.4, 6.0))
        _draw_configurations(
            ax, TaskView(coordinates), result, kinematics, instants, arms, workspace, waypoints
        )
        ax.set_title(title)
        place_legend(ax, locations=CORNERS, ncols=(1, 2), grow=grow)
        return fig
    # From the side: along the horizontal axis the arm and the path span least.
    world = np.vstack([*arms, TaskView(coordinates).positions(result.path)])
    span = np.ptp(world, axis=0)
    side = "x" if span[0] >= span[1] else "y"
    views = (
        ("from above", TaskView(coordinates, plane=("x", "y"))),
        ("from the side", TaskView(coordinates, plane=(side, "z"))),
    )
    if ax is None:
        fig, axes = pyplot().subplots(1, 2, figsize=(11.0, 6.4))
        # Fixed margins: the title above, the shared legend below.
        fig.subplots_adjust(left=0.07, right=0.98, top=0.86, bottom=0.2, wspace=0.2)
    else:
        axes = np.ravel(ax)
        if len(axes) != 2:
            raise ValueError(
                f"a spatial task is drawn in two views: ax must be a pair of axes, got {len(axes)}"
            )
        fig = root_figure(axes[0])
    for axes_, (label, view) in zip(axes, views, strict=True):
        new_axes(axes_, None)
        _draw_configurations(axes_, view, result, kinematics, instants, arms, None, waypoints)
        axes_.set_title(label)
    fig.suptitle(title)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncols=4)
    return fig


def _draw_configurations(ax, view, result, kinematics, instants, arms, workspace, waypoints):
    if workspace is not None:
        draw_workspace(ax, workspace)
    path, ee = view.task(result.path), view.task(result.ee_position)
    ax.plot(path[:, 0], path[:, 1], "-", color=PATH_COLOR, lw=2, label="Cartesian path")
    ax.plot(ee[:, 0], ee[:, 1], ":", color="k", lw=1, label="end effector")
    for index, label, color in instants:
        if index:
            label = f"{label}, t = {result.time[index]:.2g} s"
        draw_arm(ax, kinematics, result.joint_positions[index], color=color, label=label, view=view)
    ax.plot(*path[0], "s", color=PATH_COLOR, mec="k", ms=9, label="start x0", zorder=4)
    interim = instants[1][0]
    ax.plot(
        *path[interim],
        "o",
        color=PATH_COLOR,
        mec="k",
        ms=7,
        zorder=4,
        label=f"path point p(t) at t = {result.time[interim]:.2g} s",
    )
    ax.plot(
        *view.task(result.goal)[0], "*", color=PATH_COLOR, mec="k", ms=15, label="goal", zorder=4
    )
    if len(waypoints):
        marks = view.task(np.asarray(waypoints, dtype=float))
        ax.plot(marks[:, 0], marks[:, 1], "D", color=PATH_COLOR, mec="k", label="waypoints")
    ax.set_aspect("equal")
    if workspace is not None:
        reach = workspace.outer_radius * 1.08
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
    else:
        view.limits(ax, np.vstack([path, ee, *map(view.world, arms), np.zeros((1, 2))]))
    ax.set_xlabel(view.labels[0])
    ax.set_ylabel(view.labels[1])


def _errors_mm(result):
    return (
        1e3 * result.task.distance(result.ee_position, result.reference),
        1e3 * result.task.distance(result.ee_position, result.path),
    )


def _holds_knots(result):
    """Whether ``result``'s law held knots, the report's: a reference x̄ apart from the path.

    Any other law's reference is the path p(t) itself (sampled with the
    controller, when sampled), which a figure draws once, as the path. A
    run of no controller of ours (Drake's differential IK, rr_arm.compare)
    has the path as its reference too.
    """
    return result.controller is not None and result.controller.reference == "knots"


def _position_legend_handles(task_coordinates, *, held_knot):
    """plot_tracking's position legend: the line styles, then a color per coordinate."""
    from matplotlib.lines import Line2D

    styles = [
        Line2D([], [], color="0.3", label="end effector"),
        Line2D([], [], color="0.3", ls="--", lw=1, label="path p(t)"),
    ]
    if held_knot:
        styles.append(Line2D([], [], color="0.3", lw=0.8, alpha=0.6, label="held knot x̄"))
    axes = [Line2D([], [], color=AXIS_COLORS[name], lw=3, label=name) for name in task_coordinates]
    return styles + axes


@styled
def plot_tracking(rows, *, fig=None):
    """The report's Fig. 3: error, end-effector position and joint angles, one row per run.

    A run whose law held knots (the report's) also has its error to the
    held knot and the knot drawn; any other's reference is its path.

    Args:
        rows: a list of (title, SimulationResult), e.g. R = I and R = 0.1 I.
        fig: figure to draw on; a new one when None.
    """
    # A panel per angle that any run reports (TaskSpace.angle_names), after the three.
    angle_names = tuple(dict.fromkeys(name for _, r in rows for name in r.task.angle_names))
    columns = 3 + len(angle_names)
    if fig is None:
        fig = pyplot().figure(figsize=(5 * columns, 4 * len(rows)), layout="constrained")
    axes = fig.subplots(len(rows), columns, sharex=True, sharey="col", squeeze=False)
    letters = iter("abcdefghijklmnop")
    legends = []
    for (title, result), row_axes in zip(rows, axes, strict=True):
        ax_error, ax_position, ax_joints = row_axes[:3]
        t = result.time
        held_knot = _holds_knots(result)
        to_reference, to_path = _errors_mm(result)
        if held_knot:
            ax_error.plot(t, to_reference, color=REFERENCE_COLOR, label="to the held knot |x − x̄|")
        ax_error.plot(t, to_path, color=PATH_COLOR, label="to the path |x − p(t)|")
        ax_error.set_ylabel("displacement error (mm)")
        ax_error.set_title(f"({next(letters)}) displacement error, {title}")

        for axis, name in enumerate(result.task.positions):
            color = AXIS_COLORS[name]
            ax_position.plot(t, result.ee_position[:, axis], color=color)
            ax_position.plot(t, result.path[:, axis], "--", color=color, lw=1, alpha=0.8)
            if held_knot:
                ax_position.plot(
                    t,
                    result.reference[:, axis],
                    color=color,
                    lw=0.8,
                    alpha=0.6,
                    drawstyle="steps-post",
                )
        ax_position.set_ylabel("end-effector position (m)")
        ax_position.set_title(f"({next(letters)}) end-effector position, {title}")

        for joint in range(result.joint_positions.shape[1]):
            ax_joints.plot(t, result.joint_positions[:, joint], label=f"θ{joint + 1}")
        ax_joints.set_ylabel("joint angle (rad)")
        ax_joints.set_title(f"({next(letters)}) joint angles, {title}")
        handles = _position_legend_handles(result.task.positions, held_knot=held_knot)
        legends += [
            (ax_error, {}),
            (ax_position, {"handles": handles, "ncols": (2, 1, len(handles))}),
            (ax_joints, {"ncols": (1, result.joint_positions.shape[1])}),
        ]
        angles_to_path = result.task.angles(result.ee_position, result.path)
        for ax_angle, name in zip(row_axes[3:], angle_names, strict=True):
            if name in angles_to_path:
                if held_knot:
                    ax_angle.plot(
                        t,
                        np.degrees(result.task.angles(result.ee_position, result.reference)[name]),
                        color=REFERENCE_COLOR,
                        label="to the reference",
                    )
                ax_angle.plot(
                    t,
                    np.degrees(angles_to_path[name]),
                    color=PATH_COLOR,
                    ls="--",
                    label="to the path",
                )
                legends.append((ax_angle, {}))
            ax_angle.set_ylabel(f"{name} error |r| (°)")
            ax_angle.set_title(f"({next(letters)}) {name} error, {title}")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    place_legends(fig, legends)
    return fig


@styled
def plot_uncertainty(nominal, mismatched, *, labels=("nominal arm", "mismatched arm"), fig=None):
    """Nominal against mismatched links: error against time, and the paths in the plane.

    Args:
        nominal: the SimulationResult with the plant equal to the model.
        mismatched: the SimulationResult with other plant link lengths.
        labels: legend labels of the two runs.
        fig: figure to draw on; a new one when None.
    """
    if fig is None:
        fig = pyplot().figure(figsize=(10, 8.5), layout="constrained")
    ax_error, ax_plane = fig.subplots(2, 1, height_ratios=(1.3, 1))
    runs = zip((nominal, mismatched), labels, ("tab:blue", "tab:red"), strict=True)
    view = TaskView(nominal.task_coordinates)
    for result, label, color in runs:
        to_reference, to_path = _errors_mm(result)
        final = result.metrics()["final_error"] * 1e3
        ax_error.plot(
            result.time, to_path, color=color, label=f"{label}: to the path (final {final:.1f} mm)"
        )
        if _holds_knots(result):
            ax_error.plot(
                result.time, to_reference, ":", color=color, label=f"{label}: to the held knot"
            )
        ee = view.task(result.ee_position)
        ax_plane.plot(ee[:, 0], ee[:, 1], color=color, label=label)
    ax_error.set_yscale("log")
    ax_error.set_ylim(bottom=0.1)
    ax_error.set_xlabel("time (s)")
    ax_error.set_ylabel("displacement error (mm)")
    ax_error.set_title("(a) tracking error (log scale)")
    path = view.task(nominal.path)
    ax_plane.plot(path[:, 0], path[:, 1], "--", color=PATH_COLOR, label="path")
    ax_plane.plot(*path[0], "s", color=PATH_COLOR, mec="k", ms=9, label="start x0")
    ax_plane.plot(*view.task(nominal.goal)[0], "*", color=PATH_COLOR, mec="k", ms=14, label="goal")
    ax_plane.set_aspect("equal")
    ax_plane.set_xlabel(view.labels[0])
    ax_plane.set_ylabel(view.labels[1])
    ax_plane.set_title("(b) end-effector path in the plane")
    place_legends(
        fig,
        [
            (ax_error, {"locations": ("lower center", *LEGEND_LOCATIONS)}),
            (ax_plane, {"locations": ("lower left", *LEGEND_LOCATIONS)}),
        ],
    )
    return fig


@styled
def plot_workspace(kinematics, workspace, *, home_bend, ax=None):
    """The shipped 2R's workspace: the ring |p| ∈ [r(π − δθ), r(δθ)], and the arm at home.

    Args:
        kinematics: the 2R's ArmKinematics.
        workspace: its Workspace (rr_arm.kinematics.rr_workspace).
        home_bend: δθ (rad).
    """
    grow = ax is None
    fig, ax = new_axes(ax, (5.5, 5.5))
    angles = np.linspace(0.0, 2.0 * np.pi, 361)
    ring = workspace
    ax.fill(
        np.concatenate(
            [ring.outer_radius * np.cos(angles), ring.inner_radius * np.cos(angles[::-1])]
        ),
        np.concatenate(
            [ring.outer_radius * np.sin(angles), ring.inner_radius * np.sin(angles[::-1])]
        ),
        color="tab:green",
        alpha=0.15,
        label="reachable with δθ ≤ θ2 ≤ π − δθ",
    )
    draw_workspace(ax, ring)
    draw_arm(
        ax,
        kinematics,
        kinematics.home_joint_positions,
        color="tab:blue",
        label="home pose θ1 = θ2 = δθ",
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Constrained workspace, δθ = {home_bend:g} rad")
    place_legend(ax, locations=CORNERS, grow=grow)
    return fig


@styled
def plot_time_scaling(*, fig=None):
    """The quintic time scaling s(τ), ṡ(τ) and s̈(τ)."""
    from rr_arm.trajectory import quintic_time_scaling

    if fig is None:
        fig = pyplot().figure(figsize=(12, 3.5), layout="constrained")
    tau = np.linspace(0.0, 1.0, 201)
    axes = fig.subplots(1, 3, sharex=True)
    for ax, values, label in zip(
        axes, quintic_time_scaling(tau), ("s", "ds/dτ", "d²s/dτ²"), strict=True
    ):
        ax.plot(tau, values)
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_xlabel("τ = t / T")
        ax.set_ylabel(label)
        ax.set_title(label)
    return fig


@styled
def plot_gains(schedule, *, ax=None):
    """The entries of the per-knot gain K (n×m) against knot time (rad/s per m).

    Args:
        schedule: a KnotSchedule (e.g. ``closed_loop.controller.schedule``).
    """
    fig, ax = new_axes(ax, (8, 4))
    _, n, m = schedule.gains.shape
    for i in range(n):
        for j in range(m):
            ax.plot(schedule.times, schedule.gains[:, i, j], ".-", label=f"K[{i + 1},{j + 1}]")
    ax.set_xlabel("knot time t_k (s)")
    ax.set_ylabel("gain entry (rad/s per m)")
    ax.set_title("Per-knot LQR gains")
    place_legend(ax, ncols=(4, 2, 1))
    return fig


@styled
def plot_commands(results_by_label, *, ax=None):
    """The joint-velocity command norm |u(t)| (rad/s) of several runs."""
    fig, ax = new_axes(ax, (9, 4))
    for label, result in results_by_label.items():
        ax.plot(result.time, np.linalg.norm(result.joint_velocity_commands, axis=1), label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|u| (rad/s)")
    ax.set_title("Joint-velocity command")
    place_legend(ax)
    return fig


@styled
def plot_dynamic(rows, *, fig=None):
    """Kinematic against dynamic arm: error to the path, and how far the two tips part.

    Args:
        rows: a list of (title, kinematic SimulationResult, dynamic SimulationResult).
        fig: figure to draw on; a new one when None.
    """
    if fig is None:
        fig = pyplot().figure(figsize=(6.5 * len(rows), 7.5), layout="constrained")
    axes = fig.subplots(2, len(rows), sharex=True, sharey="row", squeeze=False)
    letters = iter("abcdefgh")
    for column, (title, kinematic, dynamic) in enumerate(rows):
        ax_error, ax_gap = axes[0, column], axes[1, column]
        for result, label, style in (
            (kinematic, "kinematic arm", "-"),
            (dynamic, "dynamic arm", "--"),
        ):
            _, to_path = _errors_mm(result)
            ax_error.plot(result.time, to_path, style, label=label)
        ax_error.set_ylabel("error to the path |x − p(t)| (mm)")
        ax_error.set_title(f"({next(letters)}) tracking error, {title}")
        gap = 1e3 * np.linalg.norm(dynamic.ee_position - kinematic.ee_position, axis=1)
        ax_gap.plot(kinematic.time, gap, color="tab:red")
        ax_gap.set_ylabel("|dynamic tip − kinematic tip| (mm)")
        ax_gap.set_xlabel("time (s)")
        ax_gap.set_title(f"({next(letters)}) what the torque loop costs, {title}")
    place_legends(fig, [(ax, {}) for ax in axes[0]])
    return fig
