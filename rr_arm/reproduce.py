"""``rr-arm reproduce``: runs the report's cases and writes its figures, metrics and logs."""

from pathlib import Path

import numpy as np

from rr_arm.arm import simulated_arm_config
from rr_arm.files import OutputError, atomic_output, write_csv
from rr_arm.kinematics import make_arm_kinematics, rr_workspace
from rr_arm.scenario import load_scenario
from rr_arm.simulation import METRIC_NAMES, simulate

# The runs behind the report's pictures: (run name, scenario name, scenario
# text over it, figure label).
RUNS = (
    ("report", "report", None, "R = I"),
    ("report_low_r", "report_low_r", None, "R = 0.1 I"),
    ("model_uncertainty", "model_uncertainty", None, "0.55/0.45 m arm, 0.5/0.5 m model"),
    ("report_dynamic", "report", "plant: dynamic", "R = I"),
    ("report_low_r_dynamic", "report_low_r", "plant: dynamic", "R = 0.1 I"),
)
FIGURE_FORMATS = ("png", "svg")
FIGURE_DPI = 150
METRIC_COLUMNS = METRIC_NAMES
METRICS_HEADER = ("run", "scenario", "plant", "R", "design_model", *METRIC_COLUMNS)


def describe_matrix(matrix):
    """``0.1 I`` for a multiple of the identity (``I`` for null), else the nested list."""
    if matrix is None:
        return "I"
    M = np.asarray(matrix, dtype=float)
    if np.array_equal(M, M[0, 0] * np.eye(len(M))):
        return "I" if M[0, 0] == 1 else f"{M[0, 0]:g} I"
    return str(M.tolist())


def run_report_cases():
    """Simulates RUNS; returns {run name: (scenario name, scenario, SimulationResult)}."""
    runs = {}
    for run, name, text, _ in RUNS:
        scenario = load_scenario(name=name, text=text)
        runs[run] = (name, scenario, simulate(scenario))
    return runs


def metrics_rows(runs):
    """One dict per run with METRICS_HEADER's keys."""
    rows = []
    for run, (name, scenario, result) in runs.items():
        row = {
            "run": run,
            "scenario": name,
            "plant": scenario.plant,
            "R": describe_matrix(scenario.controller.R),
            "design_model": scenario.controller.design_model,
        }
        row.update(result.metrics())
        rows.append(row)
    return rows


def format_metrics_table(rows):
    """The metrics as a fixed-width text table, errors in mm."""
    header = (
        f"{'run':<21} {'plant':<9} {'R':<6} {'design':<9} {'RMS knot':>9} {'RMS path':>9} "
        f"{'max path':>9} {'final':>8} {'peak |u|':>9} {'effort':>8}"
    )
    units = (
        f"{'':<47} {'(mm)':>9} {'(mm)':>9} {'(mm)':>9} {'(mm)':>8} {'(rad/s)':>9} {'(rad²/s)':>8}"
    )
    lines = [header, units]
    for row in rows:
        lines.append(
            f"{row['run']:<21} {row['plant']:<9} {row['R']:<6} {row['design_model']:<9} "
            f"{row['rms_error_to_reference'] * 1e3:9.2f} {row['rms_error_to_path'] * 1e3:9.2f} "
            f"{row['max_error_to_path'] * 1e3:9.2f} {row['final_error'] * 1e3:8.3f} "
            f"{row['peak_command_norm']:9.3f} {row['control_effort']:8.3f}"
        )
    return "\n".join(lines)


def save_figure(fig, path_stem):
    """Saves ``fig`` as PNG and SVG beside each other, each atomically; returns the paths."""
    paths = []
    for extension in FIGURE_FORMATS:
        path = Path(f"{path_stem}.{extension}")
        with atomic_output(path) as temporary:
            fig.savefig(temporary, dpi=FIGURE_DPI)
        paths.append(path)
    return paths


def reproduce(output_dir):
    """Runs RUNS and writes the figures, ``metrics.csv`` and each run's CSV.

    Returns:
        (metrics rows, list of written paths).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rr_arm.plotting import (
        plot_configurations,
        plot_dynamic,
        plot_tracking,
        plot_uncertainty,
    )

    output_dir = Path(output_dir)
    if output_dir.exists() and not output_dir.is_dir():
        raise OutputError(output_dir, "exists and is not a directory")
    runs = run_report_cases()
    output_dir.mkdir(parents=True, exist_ok=True)
    written = []
    labels = {run: label for run, _, _, label in RUNS}
    results = {run: result for run, (_, _, result) in runs.items()}

    _, report_scenario, report_result = runs["report"]
    plant = simulated_arm_config(
        report_scenario.arm, plant_link_lengths=report_scenario.plant_link_lengths
    )
    fig = plot_configurations(
        report_result,
        make_arm_kinematics(plant),
        workspace=rr_workspace(plant),
        waypoints=report_scenario.trajectory.waypoints,
    )
    written += save_figure(fig, output_dir / "figure2_configurations")
    plt.close(fig)

    fig = plot_tracking([(labels[run], results[run]) for run in ("report", "report_low_r")])
    written += save_figure(fig, output_dir / "figure3_tracking")
    plt.close(fig)

    fig = plot_uncertainty(
        report_result,
        results["model_uncertainty"],
        labels=("nominal arm 0.5/0.5 m", "mismatched arm 0.55/0.45 m"),
    )
    written += save_figure(fig, output_dir / "figure_uncertainty")
    plt.close(fig)

    fig = plot_dynamic(
        [
            (labels[run], results[run], results[f"{run}_dynamic"])
            for run in ("report", "report_low_r")
        ]
    )
    written += save_figure(fig, output_dir / "figure_dynamic")
    plt.close(fig)

    rows = metrics_rows(runs)
    write_csv(output_dir / "metrics.csv", METRICS_HEADER, rows)
    written.append(output_dir / "metrics.csv")

    for run, result in results.items():
        path = output_dir / f"run_{run}.csv"
        result.to_csv(path)
        written.append(path)
    return rows, written
