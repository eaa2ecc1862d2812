"""Figures of studies across runs: tradeoffs, rates, sweeps, sampling, and a run over LCM.

The figures that compare runs as a parameter moves (rr_arm.plotting draws
one run: its arm, path, gains and tracking). Each public plot function takes
``ax=`` or ``fig=`` and returns the figure; none calls ``plt.show()``, so
notebooks and the CLI share them. Each draws under one style, its legends
and labels placed where they cover nothing (rr_arm.plot_layout). matplotlib
is imported inside functions only, so simulating does not pay for it.
"""

import numpy as np

from rr_arm.plot_layout import (
    REFERENCE_COLOR,
    legend_below,
    new_axes,
    place_legend,
    place_legends,
    pyplot,
    styled,
)
from rr_arm.point_labels import label_points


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
    # The swept grid fills the axes, and the colour bar is beside them.
    legend_below(ax, ncols=len(predicted))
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
