"""Figures after the report: the arm's configurations, tracking, and model mismatch.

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
    label_points,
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


def _position_legend_handles(task_coordinates):
    """plot_tracking's position legend: the line styles, then a color per coordinate."""
    from matplotlib.lines import Line2D

    styles = [
        Line2D([], [], color="0.3", label="end effector"),
        Line2D([], [], color="0.3", ls="--", lw=1, label="path p(t)"),
        Line2D([], [], color="0.3", lw=0.8, alpha=0.6, label="held knot x̄"),
    ]
    axes = [Line2D([], [], color=AXIS_COLORS[name], lw=3, label=name) for name in task_coordinates]
    return styles + axes


@styled
def plot_tracking(rows, *, fig=None):
    """The report's Fig. 3: error, end-effector position and joint angles, one row per run.

    Args:
        rows: a list of (title, SimulationResult), e.g. R = I and R = 0.1 I.
        fig: figure to draw on; a new one when None.
    """
    pose = any(result.task.has_orientation for _, result in rows)
    columns = 4 if pose else 3
    if fig is None:
        fig = pyplot().figure(figsize=(5 * columns, 4 * len(rows)), layout="constrained")
    axes = fig.subplots(len(rows), columns, sharex=True, sharey="col", squeeze=False)
    letters = iter("abcdefghijklmnop")
    legends = []
    for (title, result), row_axes in zip(rows, axes, strict=True):
        ax_error, ax_position, ax_joints = row_axes[:3]
        t = result.time
        to_reference, to_path = _errors_mm(result)
        ax_error.plot(t, to_reference, color=REFERENCE_COLOR, label="to the held knot |x − x̄|")
        ax_error.plot(t, to_path, color=PATH_COLOR, label="to the path |x − p(t)|")
        ax_error.set_ylabel("displacement error (mm)")
        ax_error.set_title(f"({next(letters)}) displacement error, {title}")

        for axis, name in enumerate(result.task.positions):
            color = AXIS_COLORS[name]
            ax_position.plot(t, result.ee_position[:, axis], color=color)
            ax_position.plot(t, result.path[:, axis], "--", color=color, lw=1, alpha=0.8)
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
        handles = _position_legend_handles(result.task.positions)
        legends += [
            (ax_error, {}),
            (ax_position, {"handles": handles, "ncols": (2, 1, len(handles))}),
            (ax_joints, {"ncols": (1, result.joint_positions.shape[1])}),
        ]
        if pose:
            ax_angle = row_axes[3]
            if result.task.has_orientation:
                ax_angle.plot(
                    t,
                    np.degrees(result.task.angle(result.ee_position, result.reference)),
                    color=REFERENCE_COLOR,
                    label="to the reference",
                )
                ax_angle.plot(
                    t,
                    np.degrees(result.task.angle(result.ee_position, result.path)),
                    color=PATH_COLOR,
                    ls="--",
                    label="to the path",
                )
                legends.append((ax_angle, {}))
            ax_angle.set_ylabel("orientation error |r| (°)")
            ax_angle.set_title(f"({next(letters)}) orientation error, {title}")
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
def plot_tradeoff(rows, *, x="control_effort", y="rms_error_to_path", label="R", ax=None):
    """Tracking error against effort, one point per run, labelled (a Pareto curve).

    Each point is labelled beside it where the labels fit without touching
    each other, the curve or the axes' edges; otherwise the points take
    colors from a sequence and a legend names them.

    Args:
        rows: dicts holding the ``x`` and ``y`` metrics (as metrics() gives)
            and a ``label`` entry.
    """
    import matplotlib

    grow = ax is None
    fig, ax = new_axes(ax, (7, 5))
    xs = [row[x] for row in rows]
    ys = [row[y] * 1e3 for row in rows]
    marker_size = matplotlib.rcParams["lines.markersize"]
    (curve,) = ax.plot(xs, ys, "o-", ms=marker_size)
    ax.margins(0.1)
    ax.set_xlabel({"control_effort": "control effort ∫|u|² dt (rad²/s)"}.get(x, x))
    ax.set_ylabel(f"{y.replace('_', ' ')} (mm)")
    ax.set_title("Tracking error against control effort")
    texts = [f"{label} = {row[label]:g}" for row in rows]
    fontsize = matplotlib.rcParams["legend.fontsize"]  # labels as large as legend text
    if not label_points(
        ax, np.column_stack([xs, ys]), texts, fontsize=fontsize, marker_size=marker_size
    ):
        curve.set(color="0.6", marker="")
        colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.9, len(rows)))
        for xi, yi, text, color in zip(xs, ys, texts, colors, strict=True):
            ax.plot(xi, yi, "o", color=color, mec="k", ms=marker_size + 1, label=text)
        place_legend(ax, ncols=(1, 2), grow=grow)
    return fig


@styled
def plot_closed_loop_rates(rates_by_label, knot_times, *, knot_period, ax=None):
    """The closed-loop rates at each knot (1/s), slow and fast mode, per run."""
    fig, ax = new_axes(ax, (10, 4))
    for (label, rates), color in zip(
        rates_by_label.items(),
        pyplot().rcParams["axes.prop_cycle"].by_key()["color"],
        strict=False,
    ):
        ax.plot(knot_times, rates[:, 0], "-", color=color, label=f"{label}: slow mode")
        ax.plot(knot_times, rates[:, -1], "--", color=color, label=f"{label}: fast mode")
    ax.axhline(1.0 / knot_period, color="k", lw=0.8, ls=":", label="1 / knot period")
    ax.set_yscale("log")
    # Plain numbers on the log axis ("2", "30"), not "2×10⁰"; minor ones
    # only where it spans few decades, as matplotlib's own formatter does.
    from matplotlib.ticker import LogFormatter

    ax.yaxis.set_major_formatter(LogFormatter())
    ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
    ax.set_xlabel("knot time t_k (s)")
    ax.set_ylabel("closed-loop rate (1/s)")
    ax.set_title("How fast the arm closes on each held knot")
    ax.grid(True, which="both")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


@styled
def plot_final_error_histogram(final_errors, *, outcomes=None, bins=20, ax=None):
    """A histogram of final errors (m), drawn in mm, on a log count axis.

    On a log axis one run in a thousand shows as a bar; each run that did
    not converge (``outcomes``, from SimulationResult.outcome) is also
    marked by a red tick under the axis, so that none is hidden in a bar.
    """
    fig, ax = new_axes(ax, (7, 4))
    errors = np.asarray(final_errors) * 1e3
    ax.hist(errors, bins=bins, color="tab:blue", edgecolor="k")
    ax.set_yscale("log")
    ax.set_ylim(bottom=0.5)
    ax.set_xlabel("final error at the end of the run (mm)")
    ax.set_ylabel("runs (log scale)")
    title = f"Final errors of {len(final_errors)} runs"
    if outcomes is not None:
        failed = np.array([not outcome.startswith("converged") for outcome in outcomes])
        if failed.any():
            ax.plot(
                errors[failed],
                np.full(failed.sum(), 0.7),
                "|",
                color=REFERENCE_COLOR,
                ms=14,
                mew=2,
                label="did not converge",
            )
            ax.legend(loc="upper right")
        title += f": {failed.sum()} did not converge"
    ax.set_title(title)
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
def plot_metrics_against(
    values, rows_by_label, *, xlabel, keys=("rms_error_to_path", "final_error"), fig=None
):
    """Metrics (drawn in mm) against a swept parameter, one panel per metric.

    Args:
        values: the swept parameter's values.
        rows_by_label: {label: [metrics dict per value]}.
        xlabel: the parameter's name and unit.
        keys: metrics() keys to draw, each in metres.
    """
    if fig is None:
        fig = pyplot().figure(figsize=(6 * len(keys), 4), layout="constrained")
    axes = fig.subplots(1, len(keys), squeeze=False)[0]
    for ax, key in zip(axes, keys, strict=True):
        for label, rows in rows_by_label.items():
            ax.plot(values, [row[key] * 1e3 for row in rows], "o-", label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{key.replace('_', ' ')} (mm)")
    place_legends(fig, [(ax, {}) for ax in axes])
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


@styled
def plot_delay_boundary(rows, *, predicted, ax=None):
    """Swept (control period, delay) cases against the predicted largest stable delay.

    Args:
        rows: sweep rows with ``controller.control_period``, ``sensor.delay``
            and ``final_error`` (m).
        predicted: {label: (control periods, largest stable delays)} (s), each
            drawn as marks at the periods it is given (a delay is a whole
            number of periods, so the bound is not continuous in T).
    """
    fig, ax = new_axes(ax, (8, 4.5))
    periods = np.array([row["controller.control_period"] for row in rows]) * 1e3
    delays = np.array([row["sensor.delay"] for row in rows])
    errors = np.array([row["final_error"] for row in rows]) * 1e3
    points = ax.scatter(
        delays,
        periods,
        c=np.log10(np.maximum(errors, 1e-3)),
        cmap="viridis",
        s=60,
        edgecolor="k",
        zorder=3,
    )
    colorbar = fig.colorbar(points, ax=ax)
    colorbar.set_label("log10 final error (mm)")
    for (label, (line_periods, line_delays)), style in zip(
        predicted.items(), ("-", "--", ":"), strict=False
    ):
        marker = {"-": "|", "--": "_", ":": "x"}[style]
        ax.plot(
            line_delays,
            np.asarray(line_periods) * 1e3,
            marker,
            color="tab:red",
            ms=16,
            mew=2.5,
            linestyle="none",
            label=label,
        )
    ax.set_xlabel("sensor delay d (s)")
    ax.set_ylabel("control period T (ms)")
    ax.set_title("Final error, and the predicted stability boundary")
    place_legend(ax)
    return fig


@styled
def plot_noise_response(sigmas, measured, predicted, *, ax=None):
    """The tip's error deviation while the goal is held against the measurement noise σ.

    Args:
        sigmas: the noise standard deviations (m).
        measured: the tip's deviation from the goal per σ (m).
        predicted: {label: deviations per σ (m)}, drawn as lines.
    """
    fig, ax = new_axes(ax, (7, 4))
    sigmas = np.asarray(sigmas) * 1e3
    ax.plot(sigmas, np.asarray(measured) * 1e3, "o", color="k", label="simulated", zorder=3)
    for (label, values), style in zip(predicted.items(), ("-", "--", ":"), strict=False):
        ax.plot(sigmas, np.asarray(values) * 1e3, style, label=label)
    ax.set_xlabel("measurement noise σ (mm)")
    ax.set_ylabel("tip deviation at the goal (mm)")
    ax.set_title("Noise through the sampled loop")
    place_legend(ax)
    return fig


@styled
def plot_sweep(rows, variations):
    """A sweep's rows: the final errors' histogram for random draws, else the grid's trade-off.

    For a grid, the points are labelled by the first varied key's value (its
    first number, for a matrix such as controller.R).
    """
    if variations.random:
        return plot_final_error_histogram(
            [row["final_error"] for row in rows],
            outcomes=[row.get("outcome") or "converged" for row in rows],
        )
    key = next(iter(variations.grid))
    name = key.rsplit(".", 1)[-1]
    labelled = [{**row, name: _first_number(row[key])} for row in rows]
    fig = plot_tradeoff(labelled, label=name)
    fig.axes[0].set_title(f"Tracking error against control effort, varying {key}")
    return fig


def _first_number(value):
    array = np.asarray(value, dtype=float)
    return float(array.ravel()[0]) if array.size else float("nan")


@styled
def plot_lcm_run(run, in_process, *, fig=None):
    """A run over LCM: its tracking against the same run in one process, its latency, its losses.

    (a) The distance from the tool each controller measured to the path,
    and between the two measurements (mm, log scale), at the control
    samples; (b) the latency from each status's arrival to the command sent
    on it (ms), with its p50 and p99; (c) the statuses lost so far, against
    the driver's clock.

    Args:
        run: a ControlRun (rr_arm.lcm_runs).
        in_process: the SimulationResult of the same scenario in one
            process (rr_arm.lcm_runs.in_process_run).
        fig: a figure to draw in; a new one when None.
    """
    from rr_arm.lcm_link import quantile_ms

    fig = fig or pyplot().figure(figsize=(13.0, 4.2), layout="constrained")
    ax_error, ax_latency, ax_lost = fig.subplots(1, 3)
    result = run.result
    t = result.time
    task = result.task
    floor = 1e-6  # mm: zero distances are drawn here, on a log axis
    mine = 1e3 * task.distance(result.ee_position, result.path)
    # What each controller measured at its samples: over LCM, the status;
    # in one process, the delayed measurement y_n = x(t_n − d).
    seen = (
        in_process.measurements if in_process.measurements is not None else in_process.ee_position
    )
    when = (
        in_process.measurement_times
        if in_process.measurement_times is not None
        else in_process.time
    )
    theirs = np.array([np.interp(t, when, c) for c in seen.T]).T
    path = result.path
    ax_error.semilogy(
        t, np.maximum(mine, floor), color="tab:blue", label="over LCM: measured to the path"
    )
    ax_error.semilogy(
        t,
        np.maximum(1e3 * task.distance(theirs, path), floor),
        ":",
        color="k",
        label="in one process: measured to the path",
    )
    ax_error.semilogy(
        t,
        np.maximum(1e3 * task.distance(result.ee_position, theirs), floor),
        color=REFERENCE_COLOR,
        label="between the two runs",
    )
    ax_error.set_xlabel("time (s)")
    ax_error.set_ylabel("distance (mm; 0 drawn at 1e-6)")
    ax_error.set_title("(a) tracking\nover LCM and in one process")
    finite = run.latency[np.isfinite(run.latency)]
    if not len(finite):
        finite = np.zeros(0)
    ax_latency.hist(1e3 * finite, bins=40, color="tab:blue", alpha=0.8)
    quantiles = {q: quantile_ms(finite, q) for q in (0.5, 0.99)}
    for value, style in zip(quantiles.values(), ("--", ":"), strict=True):
        if np.isfinite(value):
            ax_latency.axvline(value, color="k", ls=style)
    ax_latency.set_xlabel("status received → first command on it (ms)")
    ax_latency.set_ylabel("statuses used")
    ax_latency.set_title(
        f"(b) latency\np50 {quantiles[0.5]:.2f} ms (dashed), p99 {quantiles[0.99]:.2f} ms (dotted)"
        if len(finite)
        else "(b) latency\nnone measured"
    )
    arrivals = run.status_arrivals
    if len(arrivals):
        made = arrivals[:, 0]
        gaps = np.round(np.diff(made) / run.status_period)
        lost = np.r_[0, np.cumsum(np.maximum(gaps - 1, 0))]
        ax_lost.step(made - made[0], lost, where="post", color="tab:blue")
    ax_lost.set_xlabel("time on the driver's clock since the first status (s)")
    ax_lost.set_ylabel("statuses lost")
    ax_lost.set_title(f"(c) statuses lost\n{run.statuses_lost} of {run.statuses_expected}")
    ax_lost.yaxis.get_major_locator().set_params(integer=True)
    ax_error.legend(loc="best")
    ax_lost.set_ylim(bottom=0)
    return fig
