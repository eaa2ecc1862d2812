import csv

import matplotlib.image
import numpy as np
import pytest

from rr_arm import load_scenario, make_design, simulate, simulate_design
from rr_arm.cli import COMMANDS, main
from rr_arm.plotting import plot_configurations, plot_tracking
from rr_arm.reproduce import METRICS_HEADER, reproduce
from rr_arm.results import METRIC_NAMES

COMMANDS_BY_NAME = {command.name: command for command in COMMANDS}
EXPECTED_FILES = {
    "figure2_configurations.png",
    "figure2_configurations.svg",
    "figure3_tracking.png",
    "figure3_tracking.svg",
    "figure_uncertainty.png",
    "figure_uncertainty.svg",
    "figure_dynamic.png",
    "figure_dynamic.svg",
    "metrics.csv",
    "run_report.csv",
    "run_report_low_r.csv",
    "run_model_uncertainty.csv",
    "run_report_dynamic.csv",
    "run_report_low_r_dynamic.csv",
}


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    output_dir = tmp_path_factory.mktemp("figures")
    rows, written = reproduce(output_dir)
    return output_dir, rows, written


def test_reproduce_writes_every_file_and_nothing_else(reproduced):
    output_dir, _, written = reproduced
    assert {path.name for path in written} == EXPECTED_FILES
    assert {path.name for path in output_dir.iterdir()} == EXPECTED_FILES


def test_the_command_declares_every_file_reproduce_writes(reproduced):
    # The command line checks these before any work, so they must be all of them.
    _, _, written = reproduced
    (output,) = COMMANDS_BY_NAME["reproduce"].outputs
    assert output.option == "--output-dir" and output.kind == "folder"
    assert sorted(output.names) == sorted(path.name for path in written)


def test_figures_are_large_enough(reproduced):
    output_dir, _, _ = reproduced
    height, width, _ = matplotlib.image.imread(output_dir / "figure3_tracking.png").shape
    assert width >= 1200 and height >= 600
    for name in ("figure2_configurations.svg", "figure3_tracking.svg", "figure_uncertainty.svg"):
        assert (output_dir / name).read_text().lstrip().startswith("<?xml")


def test_metrics_csv_agrees_with_simulation_metrics(reproduced):
    output_dir, _, _ = reproduced
    with open(output_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == METRICS_HEADER
    assert [row["run"] for row in rows] == [
        "report",
        "report_low_r",
        "model_uncertainty",
        "report_dynamic",
        "report_low_r_dynamic",
    ]
    assert [row["R"] for row in rows] == ["I", "0.1 I", "I", "I", "0.1 I"]
    assert [row["plant"] for row in rows] == ["kinematic"] * 3 + ["dynamic"] * 2
    for row in rows:
        text = "plant: dynamic" if row["plant"] == "dynamic" else None
        expected = simulate(load_scenario(name=row["scenario"], text=text)).metrics()
        # Every metric the table has (a dynamic run's metrics also hold its torques).
        assert set(METRIC_NAMES) <= set(row) and set(METRIC_NAMES) <= set(expected)
        for key in METRIC_NAMES:
            assert float(row[key]) == pytest.approx(expected[key], rel=1e-8)


def test_run_csvs_are_the_simulate_format(reproduced):
    output_dir, _, _ = reproduced
    header = (output_dir / "run_report_low_r.csv").read_text().splitlines()[0]
    assert header == "time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2"


def test_figure3_has_six_axes_with_units():
    rows = [
        (label, simulate(load_scenario(name=name, text="simulation: {duration: 1.0}")))
        for name, label in (("report", "R = I"), ("report_low_r", "R = 0.1 I"))
    ]
    fig = plot_tracking(rows)
    axes = fig.get_axes()
    assert len(axes) == 6
    for ax in axes:
        assert ax.get_title()
        assert ax.get_ylabel().endswith(("(mm)", "(m)", "(rad)"))
        assert ax.get_legend() is not None
        assert ax.has_data()
    for ax in axes[3:]:
        assert ax.get_xlabel() == "time (s)"
    # The two rows share their axes for comparison.
    np.testing.assert_allclose(axes[0].get_ylim(), axes[3].get_ylim())


@pytest.mark.parametrize(
    "name, holds_knots",
    [("report", True), ("feedforward", False), ("redundant_7r_pose", False)],
)
def test_figure3_names_a_held_knot_only_where_one_is_drawn(name, holds_knots):
    result = simulate(load_scenario(name=name, text="simulation: {duration: 1.0}"))
    fig = plot_tracking([(name, result)])
    ax_error, ax_position = fig.get_axes()[:2]
    texts = [text.get_text() for ax in fig.get_axes() for text in ax.get_legend().get_texts()]
    assert any("held knot" in text or "reference" in text for text in texts) == holds_knots
    # Beside the run's end effector and path, the held knots (a staircase
    # per coordinate, and the error to them) and nothing else.
    coordinates = len(result.task.positions)
    assert len(ax_position.get_lines()) == (3 if holds_knots else 2) * coordinates
    assert len(ax_error.get_lines()) == (2 if holds_knots else 1)


def test_a_spatial_arm_is_drawn_in_two_world_views_in_metres():
    design = make_design(load_scenario(name="spatial_3r", text="simulation: {duration: 1.0}"))
    result = simulate_design(design)
    kinematics = design.simulated_kinematics
    fig = plot_configurations(result, kinematics, run="held knots")
    above, side = fig.get_axes()
    assert (above.get_xlabel(), above.get_ylabel()) == ("x (m)", "y (m)")
    horizontal = side.get_xlabel()[0]
    assert horizontal in "xy" and side.get_ylabel() == "z (m)"
    assert fig.get_suptitle() == (
        "spatial_3r: initial, interim and final configurations, held knots"
    )
    # Each view shows world coordinates: the goal where it is, the final tip
    # where the plant's kinematics put it.
    goal = dict(zip("xyz", result.goal, strict=True))
    tip = kinematics.link_points(result.joint_positions[-1])[-1]
    for ax, axes_names in ((above, "xy"), (side, horizontal + "z")):
        (marker,) = [line for line in ax.get_lines() if line.get_label() == "goal"]
        np.testing.assert_allclose(marker.get_xydata()[0], [goal[a] for a in axes_names])
        final = [line for line in ax.get_lines() if line.get_label().startswith("(c) final")]
        np.testing.assert_allclose(
            final[0].get_xydata()[-1], [tip["xyz".index(a)] for a in axes_names]
        )
    with pytest.raises(ValueError, match="pair of axes"):
        plot_configurations(result, kinematics, ax=above)


def test_a_planar_arms_title_names_the_arm_and_the_run():
    result = simulate(load_scenario(text="simulation: {duration: 1.0}"))
    design = make_design(load_scenario(text="simulation: {duration: 1.0}"))
    fig = plot_configurations(result, design.simulated_kinematics, run="R = I")
    (ax,) = fig.get_axes()
    assert ax.get_title() == "rr_arm: initial, interim and final configurations, R = I"
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")


def test_reproduce_refuses_a_file_as_output_dir(tmp_path, capsys):
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("")
    assert main(["reproduce", "--output-dir", str(not_a_dir)]) == 2
    assert "--output-dir" in capsys.readouterr().err
