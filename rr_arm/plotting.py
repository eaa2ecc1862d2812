"""Figures after the report: the arm's configurations, tracking, and model mismatch.

Each function takes ``ax=`` or ``fig=`` and returns the figure; none calls
``plt.show()``, so notebooks and the CLI share them. matplotlib is imported
here only, so simulating does not pay for it.
"""

import numpy as np

from rr_arm.arm import TASK_AXES

# Colours shared across figures.
PATH_COLOUR = "tab:green"
REFERENCE_COLOUR = "tab:red"
X_COLOUR, Y_COLOUR, Z_COLOUR = "tab:blue", "tab:orange", "tab:purple"
AXIS_COLOURS = {"x": X_COLOUR, "y": Y_COLOUR, "z": Z_COLOUR}


class TaskView:
    """How a figure looks at an arm: its task plane, or an oblique view of a spatial task.

    For two task coordinates (e.g. x and y) the view is that plane, the
    first coordinate to the right; for any other number, an oblique
    projection seen from the front right and above, z up.

    Args:
        task_coordinates: the arm's task coordinates, e.g. ("x", "y").
    """

    # The oblique view's camera: azimuth from +x and elevation (rad).
    AZIMUTH, ELEVATION = np.radians(-60.0), np.radians(22.0)

    def __init__(self, task_coordinates):
        self.task_coordinates = tuple(task_coordinates)
        self._rows = [TASK_AXES.index(axis) for axis in self.task_coordinates]
        self.planar = len(self._rows) == 2
        if self.planar:
            self.matrix = np.zeros((2, 3))
            self.matrix[0, self._rows[0]] = self.matrix[1, self._rows[1]] = 1.0
            self.labels = tuple(f"{axis} (m)" for axis in self.task_coordinates)
        else:
            az, el = self.AZIMUTH, self.ELEVATION
            right = np.array([-np.sin(az), np.cos(az), 0.0])
            toward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            self.matrix = np.vstack([right, np.cross(toward, right)])
            self.labels = ("oblique view (m)", "")

    @property
    def T_VW(self):
        """The 3×4 projection for Drake's PlanarSceneGraphVisualizer."""
        return np.vstack([np.hstack([self.matrix, np.zeros((2, 1))]), [0.0, 0.0, 0.0, 1.0]])

    def world(self, points):
        """World points (k×3, m) in the view (k×2)."""
        return np.atleast_2d(points) @ self.matrix.T

    def task(self, points):
        """Task-coordinate points (k×m, m) in the view (k×2); untracked coordinates at 0."""
        points = np.atleast_2d(points)
        world = np.zeros((len(points), 3))
        world[:, self._rows] = points
        return self.world(world)

    def draw_axes(self, ax, length=0.15):
        """Draws the world's x, y and z directions at the origin (oblique views only)."""
        if self.planar:
            return
        for i, axis in enumerate(TASK_AXES):
            tip = self.world(np.eye(3)[i] * length)[0]
            ax.annotate(
                axis,
                tip,
                xytext=(0, 0),
                textcoords="offset points",
                color="0.4",
                ha="center",
                va="center",
            )
            ax.plot([0.0, tip[0] * 0.8], [0.0, tip[1] * 0.8], color="0.6", lw=1)

    def limits(self, ax, points, margin=0.08):
        """Sets equal axis limits that hold every view point (k×2) with a margin."""
        low, high = points.min(axis=0), points.max(axis=0)
        half = 0.5 * (high - low).max() * (1.0 + 2 * margin) + 1e-3
        centre = 0.5 * (low + high)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)


def _pyplot():
    import matplotlib.pyplot as plt

    return plt


def _new_axes(ax, figsize):
    if ax is not None:
        return ax.get_figure(), ax
    fig, ax = _pyplot().subplots(figsize=figsize, layout="constrained")
    return fig, ax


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


def draw_arm(ax, kinematics, joint_positions, *, colour, label, view=None):
    """Draws the arm's links from the plant's frame positions at ``joint_positions``."""
    view = view or TaskView(kinematics.task_coordinates)
    points = view.world(kinematics.link_points(joint_positions))
    ax.plot(
        points[:, 0], points[:, 1], "-", color=colour, lw=4, solid_capstyle="round", label=label
    )
    ax.plot(points[:-1, 0], points[:-1, 1], "o", color="k", ms=5, zorder=3)
    ax.plot(points[-1, 0], points[-1, 1], "o", color=colour, mec="k", ms=6, zorder=3)


def plot_configurations(result, kinematics, *, workspace=None, waypoints=(), ax=None):
    """The report's Fig. 2: the arm at its initial, interim and final configurations.

    Args:
        result: a SimulationResult; its joint positions give the
            configurations at t = 0, mid-trajectory (half the path's
            duration) and the end.
        kinematics: the simulated arm's ArmKinematics, whose MultibodyPlant
            frames draw the links, in its task plane (or an oblique view of a
            spatial task).
        workspace: the shipped 2R's Workspace ring to draw, or None.
        waypoints: intermediate points to mark (m, task coordinates).
        ax: axes to draw on; a new figure when None.
    """
    fig, ax = _new_axes(ax, (6.4, 6.0))
    view = TaskView(kinematics.task_coordinates)
    view.draw_axes(ax)
    if workspace is not None:
        draw_workspace(ax, workspace)
    path, ee = view.task(result.path), view.task(result.ee_position)
    ax.plot(path[:, 0], path[:, 1], "-", color=PATH_COLOUR, lw=2, label="Cartesian path")
    ax.plot(ee[:, 0], ee[:, 1], ":", color="k", lw=1, label="end effector")
    interim_time = result.path_duration / 2
    instants = [
        (0, "(a) initial, t = 0 s", "tab:blue"),
        (int(np.argmin(np.abs(result.time - interim_time))), "(b) interim", "tab:purple"),
        (len(result.time) - 1, "(c) final", "tab:red"),
    ]
    for index, label, colour in instants:
        if index:
            label = f"{label}, t = {result.time[index]:.2g} s"
        draw_arm(
            ax, kinematics, result.joint_positions[index], colour=colour, label=label, view=view
        )
    ax.plot(*path[0], "s", color=PATH_COLOUR, mec="k", ms=9, label="start x0", zorder=4)
    interim = instants[1][0]
    ax.plot(
        *path[interim],
        "o",
        color=PATH_COLOUR,
        mec="k",
        ms=7,
        zorder=4,
        label=f"path point p(t) at t = {result.time[interim]:.2g} s",
    )
    ax.plot(
        *view.task(result.goal)[0], "*", color=PATH_COLOUR, mec="k", ms=15, label="goal", zorder=4
    )
    if len(waypoints):
        marks = view.task(np.asarray(waypoints, dtype=float))
        ax.plot(marks[:, 0], marks[:, 1], "D", color=PATH_COLOUR, mec="k", label="waypoints")
    ax.set_aspect("equal")
    if workspace is not None:
        reach = workspace.outer_radius * 1.08
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
    else:
        arms = [
            view.world(kinematics.link_points(result.joint_positions[i])) for i, _, _ in instants
        ]
        view.limits(ax, np.vstack([path, ee, *arms, np.zeros((1, 2))]))
    ax.set_xlabel(view.labels[0])
    ax.set_ylabel(view.labels[1])
    ax.set_title("Initial, interim and final configurations")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize="small", framealpha=0.9)
    return fig


def _errors_mm(result):
    return (
        1e3 * np.linalg.norm(result.ee_position - result.reference, axis=1),
        1e3 * np.linalg.norm(result.ee_position - result.path, axis=1),
    )


def plot_tracking(rows, *, fig=None):
    """The report's Fig. 3: error, end-effector position and joint angles, one row per run.

    Args:
        rows: a list of (title, SimulationResult), e.g. R = I and R = 0.1 I.
        fig: figure to draw on; a new one when None.
    """
    if fig is None:
        fig = _pyplot().figure(figsize=(15, 4 * len(rows)), layout="constrained")
    axes = fig.subplots(len(rows), 3, sharex=True, sharey="col", squeeze=False)
    letters = iter("abcdefghijkl")
    for (title, result), (ax_error, ax_position, ax_joints) in zip(rows, axes, strict=True):
        t = result.time
        to_reference, to_path = _errors_mm(result)
        ax_error.plot(t, to_reference, color=REFERENCE_COLOUR, label="to the held knot |x − x̄|")
        ax_error.plot(t, to_path, color=PATH_COLOUR, label="to the path |x − p(t)|")
        ax_error.set_ylabel("displacement error (mm)")
        ax_error.set_title(f"({next(letters)}) displacement error, {title}")

        for axis, name in enumerate(result.task_coordinates):
            colour = AXIS_COLOURS[name]
            ax_position.plot(
                t, result.ee_position[:, axis], color=colour, label=f"{name} end effector"
            )
            ax_position.plot(
                t, result.path[:, axis], "--", color=colour, lw=1, alpha=0.8, label=f"{name} path"
            )
            ax_position.plot(
                t,
                result.reference[:, axis],
                color=colour,
                lw=0.8,
                alpha=0.6,
                drawstyle="steps-post",
                label=f"{name} held knot",
            )
        ax_position.set_ylabel("end-effector position (m)")
        ax_position.legend(fontsize="small", ncol=2, loc="lower left")
        ax_position.set_title(f"({next(letters)}) end-effector position, {title}")

        for joint in range(result.joint_positions.shape[1]):
            ax_joints.plot(t, result.joint_positions[:, joint], label=f"θ{joint + 1}")
        ax_joints.set_ylabel("joint angle (rad)")
        ax_joints.set_title(f"({next(letters)}) joint angles, {title}")
        for ax in (ax_error, ax_position, ax_joints):
            ax.grid(True, alpha=0.3)
        ax_error.legend(fontsize="small", loc="upper right")
        ax_joints.legend(fontsize="small", loc="upper left")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    return fig


def plot_uncertainty(nominal, mismatched, *, labels=("nominal arm", "mismatched arm"), fig=None):
    """Nominal against mismatched links: error against time, and the paths in the plane.

    Args:
        nominal: the SimulationResult with the plant equal to the model.
        mismatched: the SimulationResult with other plant link lengths.
        labels: legend labels of the two runs.
        fig: figure to draw on; a new one when None.
    """
    if fig is None:
        fig = _pyplot().figure(figsize=(10, 8.5), layout="constrained")
    ax_error, ax_plane = fig.subplots(2, 1, height_ratios=(1.3, 1))
    runs = zip((nominal, mismatched), labels, ("tab:blue", "tab:red"), strict=True)
    view = TaskView(nominal.task_coordinates)
    for result, label, colour in runs:
        to_reference, to_path = _errors_mm(result)
        final = result.metrics()["final_error"] * 1e3
        ax_error.plot(
            result.time, to_path, color=colour, label=f"{label}: to the path (final {final:.1f} mm)"
        )
        ax_error.plot(
            result.time, to_reference, ":", color=colour, label=f"{label}: to the held knot"
        )
        ee = view.task(result.ee_position)
        ax_plane.plot(ee[:, 0], ee[:, 1], color=colour, label=label)
    ax_error.set_yscale("log")
    ax_error.set_ylim(bottom=0.1)
    ax_error.set_xlabel("time (s)")
    ax_error.set_ylabel("displacement error (mm)")
    ax_error.set_title("(a) tracking error (log scale)")
    path = view.task(nominal.path)
    ax_plane.plot(path[:, 0], path[:, 1], "--", color=PATH_COLOUR, label="path")
    ax_plane.plot(*path[0], "s", color=PATH_COLOUR, mec="k", ms=9, label="start x0")
    ax_plane.plot(*view.task(nominal.goal)[0], "*", color=PATH_COLOUR, mec="k", ms=14, label="goal")
    ax_plane.set_aspect("equal")
    ax_plane.set_xlabel(view.labels[0])
    ax_plane.set_ylabel(view.labels[1])
    ax_plane.set_title("(b) end-effector path in the plane")
    for ax in (ax_error, ax_plane):
        ax.grid(True, alpha=0.3)
    ax_error.legend(fontsize="small", loc="lower center")
    ax_plane.legend(fontsize="small", loc="lower left")
    return fig


def plot_workspace(kinematics, workspace, *, home_bend, ax=None):
    """The shipped 2R's workspace: the ring |p| ∈ [r(π − δθ), r(δθ)], and the arm at home.

    Args:
        kinematics: the 2R's ArmKinematics.
        workspace: its Workspace (rr_arm.kinematics.rr_workspace).
        home_bend: δθ (rad).
    """
    fig, ax = _new_axes(ax, (5.5, 5.5))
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
        colour="tab:blue",
        label="home pose θ1 = θ2 = δθ",
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Constrained workspace, δθ = {home_bend:g} rad")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize="small")
    return fig


def plot_time_scaling(*, fig=None):
    """The quintic time scaling s(τ), ṡ(τ) and s̈(τ)."""
    from rr_arm.trajectory import quintic_time_scaling

    if fig is None:
        fig = _pyplot().figure(figsize=(12, 3.5), layout="constrained")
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
        ax.grid(True, alpha=0.3)
    return fig


def plot_gains(schedule, *, ax=None):
    """The entries of the per-knot gain K (n×m) against knot time (rad/s per m).

    Args:
        schedule: a KnotSchedule (e.g. ``closed_loop.controller.schedule``).
    """
    fig, ax = _new_axes(ax, (8, 4))
    _, n, m = schedule.gains.shape
    for i in range(n):
        for j in range(m):
            ax.plot(schedule.times, schedule.gains[:, i, j], ".-", label=f"K[{i + 1},{j + 1}]")
    ax.set_xlabel("knot time t_k (s)")
    ax.set_ylabel("gain entry (rad/s per m)")
    ax.set_title("Per-knot LQR gains")
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=4, fontsize="small")
    return fig


def plot_tradeoff(rows, *, x="control_effort", y="rms_error_to_path", label="R", ax=None):
    """Tracking error against effort, one point per run, labelled (a Pareto curve).

    Args:
        rows: dicts holding the ``x`` and ``y`` metrics (as metrics() gives)
            and a ``label`` entry.
    """
    fig, ax = _new_axes(ax, (7, 5))
    xs = [row[x] for row in rows]
    ys = [row[y] * 1e3 for row in rows]
    ax.plot(xs, ys, "o-")
    for row, xi, yi in zip(rows, xs, ys, strict=True):
        ax.annotate(
            f"{label} = {row[label]:g}",
            (xi, yi),
            textcoords="offset points",
            xytext=(6, 4),
            fontsize="small",
        )
    ax.set_xlabel({"control_effort": "control effort ∫|u|² dt (rad²/s)"}.get(x, x))
    ax.set_ylabel(f"{y.replace('_', ' ')} (mm)")
    ax.set_title("Tracking error against control effort")
    ax.grid(True, alpha=0.3)
    return fig


def plot_closed_loop_rates(rates_by_label, knot_times, *, knot_period, ax=None):
    """The closed-loop rates at each knot (1/s), slow and fast mode, per run."""
    fig, ax = _new_axes(ax, (10, 4))
    for (label, rates), colour in zip(
        rates_by_label.items(),
        _pyplot().rcParams["axes.prop_cycle"].by_key()["color"],
        strict=False,
    ):
        ax.plot(knot_times, rates[:, 0], "-", color=colour, label=f"{label}: slow mode")
        ax.plot(knot_times, rates[:, -1], "--", color=colour, label=f"{label}: fast mode")
    ax.axhline(1.0 / knot_period, color="k", lw=0.8, ls=":", label="1 / knot period")
    ax.set_yscale("log")
    ax.set_xlabel("knot time t_k (s)")
    ax.set_ylabel("closed-loop rate (1/s)")
    ax.set_title("How fast the arm closes on each held knot")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def plot_final_error_histogram(final_errors, *, bins=20, ax=None):
    """A histogram of final errors (m), drawn in mm."""
    fig, ax = _new_axes(ax, (7, 4))
    ax.hist(np.asarray(final_errors) * 1e3, bins=bins, color="tab:blue", edgecolor="k")
    ax.set_xlabel("final error at the end of the run (mm)")
    ax.set_ylabel("runs")
    ax.set_title(f"Final errors of {len(final_errors)} runs")
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.grid(True, alpha=0.3)
    return fig


def plot_commands(results_by_label, *, ax=None):
    """The joint-velocity command norm |u(t)| (rad/s) of several runs."""
    fig, ax = _new_axes(ax, (9, 4))
    for label, result in results_by_label.items():
        ax.plot(result.time, np.linalg.norm(result.joint_velocity_commands, axis=1), label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|u| (rad/s)")
    ax.set_title("Joint-velocity command")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return fig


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
        fig = _pyplot().figure(figsize=(6 * len(keys), 4), layout="constrained")
    axes = fig.subplots(1, len(keys), squeeze=False)[0]
    for ax, key in zip(axes, keys, strict=True):
        for label, rows in rows_by_label.items():
            ax.plot(values, [row[key] * 1e3 for row in rows], "o-", label=label)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{key.replace('_', ' ')} (mm)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    return fig


def plot_dynamic(rows, *, fig=None):
    """Kinematic against dynamic arm: error to the path, and how far the two tips part.

    Args:
        rows: a list of (title, kinematic SimulationResult, dynamic SimulationResult).
        fig: figure to draw on; a new one when None.
    """
    if fig is None:
        fig = _pyplot().figure(figsize=(6.5 * len(rows), 7.5), layout="constrained")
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
        ax_gap.set_ylabel("dynamic tip − kinematic tip (mm)")
        ax_gap.set_xlabel("time (s)")
        ax_gap.set_title(f"({next(letters)}) what the torque loop costs, {title}")
        for ax in (ax_error, ax_gap):
            ax.grid(True, alpha=0.3)
        ax_error.legend(fontsize="small")
    return fig
