import math

import pytest

from rr_arm import RrArmError, Scenario, load_scenario, scenario_names
from rr_arm.scenario import make_kinematics, make_path


def test_report_scenario_has_the_issue_keys_and_values():
    scenario = load_scenario(name="report")
    assert scenario.arm.link_lengths == [0.5, 0.5]
    assert scenario.arm.home_bend == 0.1
    assert scenario.plant_link_lengths is None
    assert scenario.trajectory.goal == [-0.5, 0.6]
    assert scenario.trajectory.waypoints == []
    assert (scenario.trajectory.duration, scenario.trajectory.knot_period) == (5.0, 0.1)
    assert scenario.controller.Q == [[1, 0], [0, 1]]
    assert scenario.controller.R == [[1, 0], [0, 1]]
    assert scenario.controller.design_model == "report"
    assert (scenario.simulation.duration, scenario.simulation.log_period) == (6.0, 0.01)
    simulator = scenario.simulation.simulator
    assert simulator.integration_scheme == "runge_kutta3"
    assert simulator.use_error_control
    assert simulator.accuracy == 1e-6


def test_defaults_are_the_report_scenario():
    # SimulatorConfig has no __eq__; its repr lists every field.
    assert repr(load_scenario(name="report")) == repr(Scenario())
    assert repr(load_scenario()) == repr(Scenario())


def test_shipped_scenarios():
    assert {"report", "report_low_r", "model_uncertainty"} <= set(scenario_names())
    assert load_scenario(name="report_low_r").controller.R == [[0.1, 0], [0, 0.1]]
    assert load_scenario(name="model_uncertainty").plant_link_lengths == [0.55, 0.45]


def test_text_merges_over_the_named_scenario():
    scenario = load_scenario(name="report_low_r", text="simulation: {duration: 1.5}")
    assert scenario.simulation.duration == 1.5
    assert scenario.controller.R == [[0.1, 0], [0, 0.1]]
    assert scenario.simulation.log_period == 0.01


def test_scenario_files_with_one_or_several_scenarios(tmp_path):
    single = tmp_path / "single.yaml"
    single.write_text("controller: {design_model: kinematic}\n")
    assert load_scenario(filename=single).controller.design_model == "kinematic"
    several = tmp_path / "several.yaml"
    several.write_text("a: {trajectory: {goal: [0.5, 0.5]}}\nb: {trajectory: {goal: [0.0, 0.7]}}\n")
    assert load_scenario(filename=several, name="b").trajectory.goal == [0.0, 0.7]
    with pytest.raises(RrArmError, match="holds several scenarios; pick one of a, b"):
        load_scenario(filename=several)


# (scenario text, what the one-line message must say). Each is one of the
# issue's bad inputs.
BAD_SCENARIOS = [
    (
        "trajectory: {goal: [1.5, 0.0]}",
        r"trajectory\.goal: \(1\.5, 0\) has radius 1\.5 m, outside.*\[0\.0499792, 0\.99875\] m",
    ),
    ("trajectory: {goal: [0.01, 0.02]}", r"trajectory\.goal: .*radius 0\.0223607 m, outside"),
    (
        "trajectory: {waypoints: [[0.5, 0.5], [0.0, 1.2]]}",
        r"trajectory\.waypoints\[1\]: \(0, 1\.2\) has radius 1\.2 m",
    ),
    (
        "trajectory: {goal: [-0.9, -0.1]}",
        r"trajectory: the straight segment from \(0\.9875, 0\.1493\) to \(-0\.9, -0\.1\) "
        r"crosses the inner hole at t = 2\.5\d* s",
    ),
    (
        "trajectory: {waypoints: [[-0.3, -0.3]], goal: [0.5, 0.5]}",
        r"crosses the inner hole at t = ",
    ),
    (
        "arm: {link_lengths: [0.5, 0.0]}",
        r"arm\.link_lengths\[1\]: must be positive \(> 0 m\), got 0\.0",
    ),
    ("arm: {link_lengths: [-0.5, 0.5]}", r"arm\.link_lengths\[0\]: must be positive"),
    ("plant_link_lengths: [0.55, -0.45]", r"plant_link_lengths\[1\]: must be positive"),
    ("arm: {link_lengths: [0.5]}", r"arm\.link_lengths: must hold two link lengths"),
    ("controller: {Q: [[1, 0], [0, -1]]}", r"controller\.Q: must be positive semidefinite"),
    ("controller: {Q: [[1, 2], [0, 1]]}", r"controller\.Q: must be symmetric"),
    ("controller: {Q: [[1, 0, 0], [0, 1, 0]]}", r"controller\.Q: must be 2×2"),
    (
        "controller: {Q: [[1, 0], [0, 0]]}",
        r"controller\.Q: must be positive definite for the report design model",
    ),
    ("controller: {R: [[1, 0], [0, 0]]}", r"controller\.R: must be positive definite"),
    ("controller: {R: [[1, 0], [0, -2]]}", r"controller\.R: must be positive definite"),
    ("controller: {R: [[1]]}", r"controller\.R: must be 2×2"),
    ("controller: {R: [[1, 0.1], [0, 1]]}", r"controller\.R: must be symmetric"),
    (
        "controller: {R: [[1, 0], [0, .nan]]}",
        r"controller\.R\[1\]\[1\]: must be a finite number, got nan",
    ),
    ("trajectory: {goal: [.inf, 0.5]}", r"trajectory\.goal\[0\]: must be a finite number, got inf"),
    ("arm: {home_bend: .nan}", r"arm\.home_bend: must be a finite number"),
    (
        "simulation: {simulator: {accuracy: .nan}}",
        r"simulation\.simulator\.accuracy: must be a finite number",
    ),
    (
        "controller: {design_model: lqr}",
        r"controller\.design_model: must be one of report, kinematic, discrete, got 'lqr'",
    ),
    (
        "arm: {lenghts: [0.5, 0.5]}",
        r"arm\.lenghts: unknown key; allowed keys here are link_lengths, home_bend",
    ),
    ("speed: 3", r"speed: unknown key; allowed keys here are arm, plant_link_lengths"),
    (
        "simulation: {simulator: {integrator: rk3}}",
        r"simulation\.simulator\.integrator: unknown key",
    ),
    ("trajectory: {goal: [0.5, 0.5", r"scenario text: malformed YAML at line 1"),
    ("controller: {Q: [[1, 0], [0, 1]]\n  R: 3", r"scenario text: malformed YAML at line \d"),
    ("- just\n- a list", r"scenario text: must be a YAML mapping"),
    ("arm: {home_bend: big}", r"arm\.home_bend: must be a number, got 'big'"),
    ("trajectory: {goal: 0.5}", r"trajectory\.goal: must be a list of numbers, got 0\.5"),
    ("trajectory: {duration: 0}", r"trajectory\.duration: must be positive \(> 0\), got 0"),
    ("trajectory: {duration: -5}", r"trajectory\.duration: must be positive"),
    ("trajectory: {knot_period: 0.0}", r"trajectory\.knot_period: must be positive"),
    (
        "trajectory: {knot_period: 0.3}",
        r"trajectory\.knot_period: 0\.3 s does not divide trajectory\.duration 5\.0 s",
    ),
    ("simulation: {duration: 0}", r"simulation\.duration: must be positive"),
    ("simulation: {log_period: -0.01}", r"simulation\.log_period: must be positive"),
    (
        "simulation: {simulator: {max_step_size: 0}}",
        r"simulation\.simulator\.max_step_size: must be positive",
    ),
    (
        "simulation: {simulator: {integration_scheme: rk45}}",
        r"simulation\.simulator\.integration_scheme: must be one of .*runge_kutta3",
    ),
    ("arm: {home_bend: 1.6}", r"arm\.home_bend: must lie in \(0, π/2\)"),
    ("arm: {home_bend: 0}", r"arm\.home_bend: must lie in \(0, π/2\)"),
]


@pytest.mark.parametrize("text, match", BAD_SCENARIOS)
def test_bad_scenarios_name_the_field(text, match):
    with pytest.raises(RrArmError, match=match) as info:
        load_scenario(text=text)
    assert "\n" not in str(info.value)


def test_unknown_scenario_name_lists_the_names():
    with pytest.raises(RrArmError, match=r"scenario name 'nope': not in .*; pick one of report"):
        load_scenario(name="nope")


def test_missing_scenario_file():
    with pytest.raises(RrArmError, match=r"scenario file /no/such\.yaml: cannot be read"):
        load_scenario(filename="/no/such.yaml")


def test_home_tip_on_the_outer_boundary_is_accepted():
    # The report starts at FK(δθ, δθ), exactly on the outer boundary r(δθ):
    # the boundary belongs to the workspace, up to rounding.
    scenario = load_scenario(name="report")
    nominal, _ = make_kinematics(scenario)
    start = make_path(scenario, nominal).value(0.0).ravel()
    assert math.hypot(*start) == pytest.approx(math.sqrt(0.5 + 0.5 * math.cos(0.1)), rel=1e-14)
    assert nominal.workspace.contains(start)
