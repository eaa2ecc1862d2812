import csv

import numpy as np
import pytest
from scipy.linalg import expm

from rr_arm import CSV_COLUMNS, load_scenario, scenario_names, simulate
from rr_arm.scipy_loop import fk, gain, ik, jacobian, run


@pytest.fixture(scope="module")
def results():
    return {name: simulate(load_scenario(name=name)) for name in scenario_names()}


def test_logs_every_signal_on_the_sample_grid(results):
    result = results["report"]
    np.testing.assert_allclose(result.time, 0.01 * np.arange(601), atol=1e-12)
    for signal in (
        result.ee_position,
        result.reference,
        result.path,
        result.joint_positions,
        result.joint_velocity_commands,
    ):
        assert signal.shape == (601, 2)
    np.testing.assert_allclose(result.joint_positions[0], [0.1, 0.1])
    np.testing.assert_allclose(
        result.ee_position, [fk(q, (0.5, 0.5)) for q in result.joint_positions], atol=1e-14
    )
    # The path holds the goal after 5 s.
    held_goal = result.path[result.time >= 5.0]
    np.testing.assert_allclose(held_goal - [-0.5, 0.6], 0.0, atol=1e-15)


@pytest.mark.parametrize(
    "name, expectation",
    [
        ("report", {}),
        ("report_low_r", {"R": 0.1 * np.eye(2)}),
        ("model_uncertainty", {"plant_lengths": (0.55, 0.45)}),
    ],
)
def test_matches_an_independent_scipy_loop(results, name, expectation):
    times, ee, held = run(**expectation)
    result = results[name]
    np.testing.assert_allclose(result.time, times, atol=1e-12)
    # Held knots are exact: the same knot at every sample, knot times included.
    np.testing.assert_allclose(result.reference, held, rtol=0, atol=1e-14)
    np.testing.assert_allclose(result.ee_position, ee, rtol=0, atol=1e-5)


@pytest.mark.parametrize("design_model", ["kinematic", "discrete"])
def test_other_design_models_match_the_scipy_loop(design_model):
    result = simulate(load_scenario(text=f"controller: {{design_model: {design_model}}}"))
    _, ee, held = run(design_model=design_model)
    np.testing.assert_allclose(result.reference, held, rtol=0, atol=1e-14)
    np.testing.assert_allclose(result.ee_position, ee, rtol=0, atol=1e-5)


def test_commands_are_the_law_on_the_logs(results):
    result = results["report_low_r"]
    # u = −K (x − x̄) with the held gain, rebuilt from the logs at each sample.
    knots = (0.5, 0.5)
    for i in range(0, 601, 37):
        x_bar = result.reference[i]
        K = gain(jacobian(ik(x_bar, knots), knots), np.eye(2), 0.1 * np.eye(2), "report", 0.1)
        np.testing.assert_allclose(
            result.joint_velocity_commands[i], -K @ (result.ee_position[i] - x_bar), atol=1e-9
        )


def test_low_r_tracks_the_held_knots_more_closely(results):
    low = results["report_low_r"].metrics()["rms_error_to_reference"]
    high = results["report"].metrics()["rms_error_to_reference"]
    assert low < 0.9 * high


def final_error_bound(result, R):
    """|e(6)| predicted from |e(5)| by the goal's linearized closed loop, plus 10%.

    From 4.9 s on the block holds the goal with the last gain K, so near the
    goal e_dot = −J(θ_goal) K e and e(6) ≈ expm(−J K · 1 s) e(5). The 10%
    covers the nonlinearity over a few millimetres of error.
    """
    theta = ik(np.array([-0.5, 0.6]), (0.5, 0.5))
    J = jacobian(theta, (0.5, 0.5))
    K = gain(J, np.eye(2), R, "report", 0.1)
    e5 = result.ee_position[result.time == 5.0][0] - result.goal
    return 1.1 * np.linalg.norm(expm(-J @ K * 1.0), 2) * np.linalg.norm(e5)


@pytest.mark.parametrize("name, r", [("report", 1.0), ("report_low_r", 0.1)])
def test_error_at_six_seconds_decays_as_the_closed_loop_predicts(results, name, r):
    result = results[name]
    bound = final_error_bound(result, r * np.eye(2))
    final = result.metrics()["final_error"]
    assert final < bound
    # And it is converging: well below the error when the goal was reached.
    e5 = np.linalg.norm(result.ee_position[result.time == 5.0][0] - result.goal)
    assert final < 0.2 * e5


def test_mismatched_arm_still_converges(results):
    result = results["model_uncertainty"]
    errors = np.linalg.norm(result.ee_position - result.goal, axis=1)
    assert errors[-1] < 0.2 * errors[result.time == 5.0][0]
    assert errors[-1] < 5e-3
    # Its tip starts where its own links put it, 5 mm off the nominal path.
    np.testing.assert_allclose(result.ee_position[0], fk(np.array([0.1, 0.1]), (0.55, 0.45)))
    assert np.linalg.norm(result.ee_position[0] - result.path[0]) > 4e-3


def test_every_named_scenario_runs_short():
    for name in scenario_names():
        result = simulate(load_scenario(name=name, text="simulation: {duration: 0.25}"))
        assert result.time[-1] == pytest.approx(0.25)
        assert np.isfinite(result.ee_position).all()


def test_csv_has_the_exact_header_and_the_logs(results, tmp_path):
    result = results["report"]
    path = tmp_path / "run.csv"
    result.to_csv(path)
    with open(path) as f:
        rows = list(csv.reader(f))
    assert rows[0] == list(CSV_COLUMNS)
    assert rows[0] == "time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2".split(",")
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (601, 11)
    np.testing.assert_allclose(table[:, 0], result.time, rtol=1e-11)
    np.testing.assert_allclose(table[:, 1:3], result.ee_position, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(table[:, 3:5], result.reference, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(
        table[:, 9:11], result.joint_velocity_commands, rtol=1e-11, atol=1e-14
    )
    assert list(tmp_path.iterdir()) == [path], "no temporary file is left behind"


def test_metrics_against_their_definitions(results):
    result = results["report"]
    metrics = result.metrics()
    to_path = np.linalg.norm(result.ee_position - result.path, axis=1)
    assert metrics["rms_error_to_path"] == pytest.approx(np.sqrt(np.mean(to_path**2)))
    assert metrics["max_error_to_path"] == pytest.approx(to_path.max())
    assert metrics["final_error"] == pytest.approx(
        np.linalg.norm(result.ee_position[-1] - [-0.5, 0.6])
    )
    speed = np.abs(result.joint_velocity_commands)
    assert metrics["peak_joint_speed"] == pytest.approx(speed.max())
    norms = np.linalg.norm(result.joint_velocity_commands, axis=1)
    assert metrics["peak_command_norm"] == pytest.approx(norms.max())
    # ∫|u|² dt by the rectangle rule agrees with the trapezoid to O(dt).
    effort = np.sum(np.sum(result.joint_velocity_commands**2, axis=1)[:-1] * 0.01)
    assert metrics["control_effort"] == pytest.approx(effort, rel=0.01)


def test_make_design_refuses_an_unknown_place_naming_the_argument():
    from rr_arm import RrArmError, make_design

    with pytest.raises(
        RrArmError, match=r"make_design: where must be one of 'single run', 'sweep', got 'bogus'"
    ):
        make_design(load_scenario(), where="bogus")


@pytest.mark.parametrize("design", [None, "report", load_scenario()])
def test_simulate_design_refuses_what_is_not_a_design(design):
    from rr_arm import simulate_design
    from rr_arm.simulation import simulate_closed_loop

    with pytest.raises(TypeError, match=r"simulate_design: design must be a Design \(from make"):
        simulate_design(design)
    with pytest.raises(TypeError, match=r"simulate_closed_loop: closed_loop must be a ClosedLoop"):
        simulate_closed_loop(design)


def test_make_closed_loop_refuses_what_is_not_a_design():
    # rr_arm's own MakeClosedLoop still takes a Scenario, with a DeprecationWarning.
    from rr_arm.closed_loop import MakeClosedLoop

    for wrong in (load_scenario(name="report"), "report", None):
        with pytest.raises(TypeError, match=r"MakeClosedLoop: design must be a Design"):
            MakeClosedLoop(wrong)
