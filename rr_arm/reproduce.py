"""``rr-arm reproduce``: runs the report's cases and writes its figures, metrics and logs."""

from pathlib import Path

import numpy as np

from rr_arm.design import make_design
from rr_arm.files import OutputError, atomic_output, write_csv
from rr_arm.metric_format import text_table
from rr_arm.results import METRIC_NAMES
from rr_arm.scenario import load_scenario
from rr_arm.simulation import simulate_design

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
    """Simulates RUNS; returns {run name: (scenario name, Design, SimulationResult)}."""
    runs = {}
    for run, name, text, _ in RUNS:
        design = make_design(load_scenario(name=name, text=text))
        runs[run] = (name, design, simulate_design(design))
    return runs


def metrics_rows(runs):
    """One dict per run with METRICS_HEADER's keys."""
    rows = []
    for run, (name, design, result) in runs.items():
        scenario = design.scenario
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


# The metrics table's text columns, {key: heading}, and its metrics.
TABLE_LABELS = {"run": "run", "plant": "plant", "R": "R", "design_model": "design"}
TABLE_METRICS = (
    "rms_error_to_reference",
    "rms_error_to_path",
    "max_error_to_path",
    "final_error",
    "peak_command_norm",
    "control_effort",
)


def format_metrics_table(rows):
    """The metrics as a fixed-width text table, errors in mm."""
    return text_table(rows, TABLE_LABELS, TABLE_METRICS)


def save_figure(fig, path_stem):
    """Saves ``fig`` as PNG and SVG beside each other, each atomically; returns the paths."""
    paths = []
    for extension in FIGURE_FORMATS:
        path = Path(f"{path_stem}.{extension}")
        with atomic_output(path) as temporary:
            fig.savefig(temporary, dpi=FIGURE_DPI)
        paths.append(path)
    return paths


def _configurations(runs, labels):
    from rr_arm.plotting import plot_configurations

    _, design, result = runs["report"]
    return plot_configurations(
        result,
        design.simulated_kinematics,
        workspace=design.simulated_arm.workspace,
        waypoints=design.scenario.trajectory.waypoints,
        run=labels["report"],
    )


def _tracking(runs, labels):
    from rr_arm.plotting import plot_tracking

    return plot_tracking([(labels[run], runs[run][2]) for run in ("report", "report_low_r")])


def _uncertainty(runs, labels):
    from rr_arm.plotting import plot_uncertainty

    return plot_uncertainty(
        runs["report"][2],
        runs["model_uncertainty"][2],
        labels=("nominal arm 0.5/0.5 m", "mismatched arm 0.55/0.45 m"),
    )


def _dynamic(runs, labels):
    from rr_arm.plotting import plot_dynamic

    return plot_dynamic(
        [
            (labels[run], runs[run][2], runs[f"{run}_dynamic"][2])
            for run in ("report", "report_low_r")
        ]
    )


# The figures reproduce writes, each in FIGURE_FORMATS: file stem → what draws
# it from the runs.
FIGURES = {
    "figure2_configurations": _configurations,
    "figure3_tracking": _tracking,
    "figure_uncertainty": _uncertainty,
    "figure_dynamic": _dynamic,
}


def output_names():
    """The files reproduce writes: the figures, ``metrics.csv`` and each run's CSV."""
    figures = [f"{stem}.{suffix}" for stem in FIGURES for suffix in FIGURE_FORMATS]
    return (*figures, "metrics.csv", *(f"run_{run}.csv" for run, *_ in RUNS))


def reproduce(output_dir):
    """Runs RUNS and writes the FIGURES, ``metrics.csv`` and each run's CSV.

    Returns:
        (metrics rows, list of written paths).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    output_dir = Path(output_dir)
    if output_dir.exists() and not output_dir.is_dir():
        raise OutputError(output_dir, "exists and is not a directory")
    runs = run_report_cases()
    output_dir.mkdir(parents=True, exist_ok=True)
    written = []
    labels = {run: label for run, _, _, label in RUNS}
    for stem, draw in FIGURES.items():
        fig = draw(runs, labels)
        written += save_figure(fig, output_dir / stem)
        plt.close(fig)

    rows = metrics_rows(runs)
    write_csv(output_dir / "metrics.csv", METRICS_HEADER, rows)
    written.append(output_dir / "metrics.csv")

    for run, (_, _, result) in runs.items():
        path = output_dir / f"run_{run}.csv"
        result.to_csv(path)
        written.append(path)
    return rows, written
