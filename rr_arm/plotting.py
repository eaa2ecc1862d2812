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


def plot_workspace(kinematics, *, ax=None):
    """The constrained workspace: the ring |p| ∈ [r(π − δθ), r(δθ)], and the arm at home."""
    fig, ax = _new_axes(ax, (5.5, 5.5))
    angles = np.linspace(0.0, 2.0 * np.pi, 361)
    ring = kinematics.workspace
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
    ax.set_title(f"Constrained workspace, δθ = {kinematics.home_bend:g} rad")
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


def plot_gains(controller, *, ax=None):
    """The four entries of the per-knot gain K against knot time (rad/s per m)."""
    fig, ax = _new_axes(ax, (8, 4))
    for i in range(2):
        for j in range(2):
            ax.plot(
                controller.knot_times, controller.gains[:, i, j], ".-", label=f"K[{i + 1},{j + 1}]"
            )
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
        ax.plot(knot_times, rates[:, 1], "--", color=colour, label=f"{label}: fast mode")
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
