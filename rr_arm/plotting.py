"""Figures after the report: the arm's configurations, tracking, and model mismatch.

Each function takes ``ax=`` or ``fig=`` and returns the figure; none calls
``plt.show()``, so notebooks and the CLI share them. matplotlib is imported
here only, so simulating does not pay for it.
"""

import numpy as np

# Colours shared across figures.
PATH_COLOUR = "tab:green"
REFERENCE_COLOUR = "tab:red"
X_COLOUR, Y_COLOUR = "tab:blue", "tab:orange"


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


def draw_arm(ax, kinematics, joint_positions, *, colour, label):
    """Draws the arm's links from the plant's frame positions at ``joint_positions``."""
    points = kinematics.link_points(joint_positions)
    ax.plot(
        points[:, 0], points[:, 1], "-", color=colour, lw=4, solid_capstyle="round", label=label
    )
    ax.plot(points[:2, 0], points[:2, 1], "o", color="k", ms=5, zorder=3)
    ax.plot(points[2, 0], points[2, 1], "o", color=colour, mec="k", ms=6, zorder=3)


def plot_configurations(result, kinematics, *, waypoints=(), ax=None):
    """The report's Fig. 2: the arm at its initial, interim and final configurations.

    Args:
        result: a SimulationResult; its joint angles give the configurations
            at t = 0, mid-trajectory (half the path's duration) and the end.
        kinematics: the simulated arm's ArmKinematics, whose MultibodyPlant
            frames draw the links (and whose workspace is drawn).
        waypoints: intermediate points to mark, [x, y] (m).
        ax: axes to draw on; a new figure when None.
    """
    fig, ax = _new_axes(ax, (6.4, 6.0))
    draw_workspace(ax, kinematics.workspace)
    ax.plot(
        result.path[:, 0], result.path[:, 1], "-", color=PATH_COLOUR, lw=2, label="Cartesian path"
    )
    ax.plot(
        result.ee_position[:, 0],
        result.ee_position[:, 1],
        ":",
        color="k",
        lw=1,
        label="end effector",
    )
    interim_time = result.path_duration / 2
    instants = [
        (0, "(a) initial, t = 0 s", "tab:blue"),
        (int(np.argmin(np.abs(result.time - interim_time))), "(b) interim", "tab:purple"),
        (len(result.time) - 1, "(c) final", "tab:red"),
    ]
    for index, label, colour in instants:
        if index:
            label = f"{label}, t = {result.time[index]:.2g} s"
        draw_arm(ax, kinematics, result.joint_positions[index], colour=colour, label=label)
    ax.plot(*result.path[0], "s", color=PATH_COLOUR, mec="k", ms=9, label="start x0", zorder=4)
    interim = instants[1][0]
    ax.plot(
        *result.path[interim],
        "o",
        color=PATH_COLOUR,
        mec="k",
        ms=7,
        zorder=4,
        label=f"path point p(t) at t = {result.time[interim]:.2g} s",
    )
    ax.plot(*result.goal, "*", color=PATH_COLOUR, mec="k", ms=15, label="goal", zorder=4)
    if len(waypoints):
        waypoints = np.asarray(waypoints)
        ax.plot(
            waypoints[:, 0], waypoints[:, 1], "D", color=PATH_COLOUR, mec="k", label="waypoints"
        )
    ax.set_aspect("equal")
    reach = kinematics.workspace.outer_radius * 1.08
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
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

        for axis, name, colour in ((0, "x", X_COLOUR), (1, "y", Y_COLOUR)):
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

        ax_joints.plot(t, result.joint_positions[:, 0], label="θ1")
        ax_joints.plot(t, result.joint_positions[:, 1], label="θ2")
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
    for result, label, colour in runs:
        to_reference, to_path = _errors_mm(result)
        final = result.metrics()["final_error"] * 1e3
        ax_error.plot(
            result.time, to_path, color=colour, label=f"{label}: to the path (final {final:.1f} mm)"
        )
        ax_error.plot(
            result.time, to_reference, ":", color=colour, label=f"{label}: to the held knot"
        )
        ax_plane.plot(result.ee_position[:, 0], result.ee_position[:, 1], color=colour, label=label)
    ax_error.set_yscale("log")
    ax_error.set_ylim(bottom=0.1)
    ax_error.set_xlabel("time (s)")
    ax_error.set_ylabel("displacement error (mm)")
    ax_error.set_title("(a) tracking error (log scale)")
    ax_plane.plot(nominal.path[:, 0], nominal.path[:, 1], "--", color=PATH_COLOUR, label="path")
    ax_plane.plot(*nominal.path[0], "s", color=PATH_COLOUR, mec="k", ms=9, label="start x0")
    ax_plane.plot(*nominal.goal, "*", color=PATH_COLOUR, mec="k", ms=14, label="goal")
    ax_plane.set_aspect("equal")
    ax_plane.set_xlabel("x (m)")
    ax_plane.set_ylabel("y (m)")
    ax_plane.set_title("(b) end-effector path in the plane")
    for ax in (ax_error, ax_plane):
        ax.grid(True, alpha=0.3)
    ax_error.legend(fontsize="small", loc="lower center")
    ax_plane.legend(fontsize="small", loc="lower left")
    return fig
