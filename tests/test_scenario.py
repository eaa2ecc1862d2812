import dataclasses
import inspect
import math
import re
import sys
import typing

import numpy as np
import pytest
from helpers import BAD_SCENARIOS, designed

from rr_arm import RrArmError, Scenario, load_scenario, make_arm_kinematics, scenario_names
from rr_arm.arm import RR_ARM_MODEL
from rr_arm.arm_models import make_arm_model
from rr_arm.laws import weights
from rr_arm.planar_2r import rr_home_bend, rr_link_lengths
from rr_arm.trajectory import make_path


def test_report_scenario_has_the_reports_values():
    scenario = load_scenario(name="report")
    assert scenario.arm.model == RR_ARM_MODEL
    assert rr_link_lengths(scenario.arm) == (0.5, 0.5)
    assert rr_home_bend(scenario.arm) == 0.1
    assert scenario.arm.task_coordinates == ["x", "y"]
    assert scenario.plant_link_lengths is None and scenario.plant_model is None
    assert scenario.trajectory.goal == [-0.5, 0.6]
    assert scenario.trajectory.waypoints == []
    assert (scenario.trajectory.duration, scenario.trajectory.knot_period) == (5.0, 0.1)
    Q, R = weights(scenario.controller, num_task_coordinates=2, num_joints=2)
    assert Q.tolist() == [[1, 0], [0, 1]] and R.tolist() == [[1, 0], [0, 1]]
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
    assert {"report", "report_low_r", "model_uncertainty", "planar_3r", "spatial_3r"} <= set(
        scenario_names()
    )
    assert load_scenario(name="report_low_r").controller.R == [[0.1, 0], [0, 0.1]]
    assert load_scenario(name="model_uncertainty").plant_link_lengths == [0.55, 0.45]


def test_scenarios_merge_over_the_report():
    # Each shipped scenario writes only what it changes; the rest is the report's.
    report = load_scenario(name="report")
    for name in scenario_names():
        scenario = load_scenario(name=name)
        assert repr(scenario.simulation) == repr(report.simulation), name
        assert scenario.trajectory.knot_period == 0.1, name


@pytest.mark.parametrize(
    "name, model, home, goal, task",
    [
        ("planar_3r", "planar_3r", [0.2, 0.3, 0.3], [-0.3, 0.5], ["x", "y"]),
        ("spatial_3r", "spatial_3r", [0.0, -0.3, 0.6], [0.1, 0.45, 0.55], ["x", "y", "z"]),
    ],
)
def test_the_new_arms_scenarios(name, model, home, goal, task):
    scenario = load_scenario(name=name)
    assert scenario.arm.model == f"package://rr_arm/models/{model}.urdf"
    assert (scenario.arm.home, scenario.trajectory.goal) == (home, goal)
    assert scenario.arm.task_coordinates == task
    assert (scenario.trajectory.duration, scenario.simulation.duration) == (5.0, 6.0)
    assert np.array_equal(scenario.controller.Q, np.eye(len(task)))
    assert np.array_equal(scenario.controller.R, np.eye(3))
    assert scenario.controller.design_model == "report"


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
        designed(filename=several)


@pytest.mark.parametrize("text, match", BAD_SCENARIOS)
def test_bad_scenarios_name_the_field(text, match):
    with pytest.raises(RrArmError, match=match) as info:
        designed(text=text)
    assert "\n" not in str(info.value)


def test_loading_reads_no_model_and_designing_checks_it(tmp_path):
    # Loading checks types, shapes and ranges only: cheap, and no file is read.
    text = f"arm: {{model: {tmp_path / 'missing.urdf'}}}"
    scenario = load_scenario(text=text)
    with pytest.raises(RrArmError, match=r"arm\.model: .*missing\.urdf cannot be read"):
        designed(text=text)
    # What needs the model's joints is checked when it is designed.
    short_r = load_scenario(text="controller: {R: [[1]]}")
    assert short_r.controller.R == [[1]]
    with pytest.raises(RrArmError, match=r"controller\.R: must be 2×2"):
        designed(base=short_r)
    assert scenario.arm.model.endswith("missing.urdf")


def test_unknown_scenario_name_lists_the_names():
    with pytest.raises(RrArmError, match=r"scenario name 'nope': not in .*; pick one of report"):
        designed(name="nope")


def test_missing_scenario_file():
    with pytest.raises(RrArmError, match=r"scenario file /no/such\.yaml: cannot be read"):
        designed(filename="/no/such.yaml")


PLANAR = "arm: {model: package://rr_arm/models/planar_3r.urdf, home: [0.2, 0.3, 0.3]}\n"
PLANAR_GOAL = "trajectory: {goal: [-0.3, 0.5]}\n"
PLANAR_R = "controller: {R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}\n"

# Bad input for the arm keys: (scenario text over report, the message).
BAD_ARMS = [
    (
        "arm: {end_effector_frame: tip}",
        r"arm\.end_effector_frame: package://rr_arm/models/rr_arm\.urdf has no frame 'tip'; "
        r"its frames are .*ee",
    ),
    ("arm: {base_frame: plate}", r"arm\.base_frame: .* has no frame 'plate'; its frames are"),
    ("arm: {base_frame: link1}", r"arm\.base_frame: 'link1' is moved by joint 'joint1'"),
    (
        "arm: {model: /no/such/arm.urdf}",
        r"arm\.model: the model file /no/such/arm\.urdf cannot be read",
    ),
    ("arm: {model: arm.obj}", r"arm\.model: must be a \.urdf, \.sdf or \.xacro file"),
    ("arm: {model: package://nobody/arm.urdf}", r"arm\.model: package://nobody/arm\.urdf cannot"),
    (
        "arm: {task_coordinates: [y, x]}",
        r"arm\.task_coordinates: must be a subset of x, y, z, rx, ry, rz in that order",
    ),
    (
        "arm: {task_coordinates: [x, w]}",
        r"arm\.task_coordinates: must be a subset of x, y, z, rx, ry, rz in that order",
    ),
    (
        "arm: {task_coordinates: []}",
        r"arm\.task_coordinates: must be a subset of x, y, z, rx, ry, rz in that order",
    ),
    (
        "arm: {task_coordinates: [x, y, z]}\ntrajectory: {goal: [-0.5, 0.6, 0.0]}",
        r"arm\.task_coordinates: 3 coordinates \['x', 'y', 'z'\] are more than the 2 joints",
    ),
    (
        "arm: {home: [0.1, 0.1, 0.1]}",
        r"arm\.home: must hold one position per joint, 2 for .* in this order: joint1, joint2",
    ),
    ("arm: {home: [7.0, 0.1]}", r"arm\.home\[0\]: 7 lies outside joint1's limits \[-6\.28"),
    (
        "arm: {model: package://rr_arm/models/planar_3r.urdf, link_lengths: [0.5, 0.5]}",
        r"arm\.link_lengths: parameterizes the shipped 2R .* only",
    ),
    (
        PLANAR + PLANAR_GOAL + PLANAR_R + "plant_link_lengths: [0.5, 0.5]",
        r"plant_link_lengths: parameterizes the shipped 2R .* use plant_model",
    ),
    (
        "plant_model: package://rr_arm/models/planar_3r.urdf",
        r"plant_model: must have the joints of arm\.model \['joint1', 'joint2'\], got "
        r"\['joint1', 'joint2', 'joint3'\]",
    ),
    (
        PLANAR + PLANAR_GOAL + "controller: {R: [[1, 0], [0, 1]]}",
        r"controller\.R: must be 3×3 \(one row and column per joint, 3 here\), got shape \(2, 2\)",
    ),
    (
        PLANAR + PLANAR_GOAL + "controller: {Q: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}",
        r"controller\.Q: must be 2×2 \(one row and column per task coordinate, 2 here\)",
    ),
    (
        PLANAR + PLANAR_R + "trajectory: {goal: [-0.3, 0.5, 0.1]}",
        r"trajectory\.goal: must be a point \[x, y\] in metres",
    ),
    (
        PLANAR + PLANAR_R + "trajectory: {goal: [1.2, 0.0]}",
        r"trajectory: the nominal joint path comes too near a singularity at t = 1\.\d+ s, "
        r"point \(0\.9\d*, 0\.3\d*\): the task Jacobian's smallest singular value is "
        r"[\d.e-]+ < arm\.min_singular_value 0\.01",
    ),
    (
        PLANAR + PLANAR_R + "trajectory: {goal: [-0.05, 0.0]}",
        r"trajectory: the nominal joint path leaves joint\d's limits \[-2\.6, 2\.6\] at "
        r"p\(4\.\d{3} s\) = \(-0\.0\d*, [\d.e-]+\), where it would be",
    ),
    ("arm: {min_singular_value: 0}", r"arm\.min_singular_value: must lie in \(0, 1000\]"),
    (
        "arm: {min_singular_value: 0.05}",
        r"arm\.home: the home pose \(0\.1, 0\.1\) is too near a singularity: .* 0\.0224 < "
        r"arm\.min_singular_value 0\.05",
    ),
    (
        "initial_joint_offset: [0.1]",
        r"initial_joint_offset: must hold one offset per joint \(2\)",
    ),
]


@pytest.mark.parametrize("text, match", BAD_ARMS)
def test_bad_arm_keys_name_the_field(text, match):
    with pytest.raises(RrArmError, match=match) as info:
        designed(text=text)
    assert "\n" not in str(info.value)


def test_a_model_file_that_does_not_parse(tmp_path):
    model = tmp_path / "broken.urdf"
    model.write_text("<robot name='broken'><link name='base'></robot>")
    with pytest.raises(RrArmError, match=r"arm\.model: .*broken\.urdf does not parse: "):
        designed(text=f"arm: {{model: {model}}}")


def test_home_tip_on_the_outer_boundary_is_accepted():
    # The report starts at FK(δθ, δθ), exactly on the outer boundary r(δθ):
    # the boundary belongs to the workspace, up to rounding.
    scenario = load_scenario(name="report")
    nominal = make_arm_kinematics(scenario.arm)
    start = make_path(scenario.trajectory, start=nominal.forward([0.1, 0.1])).value(0.0).ravel()
    assert math.hypot(*start) == pytest.approx(math.sqrt(0.5 + 0.5 * math.cos(0.1)), rel=1e-14)
    assert make_arm_model(scenario.arm).workspace.contains(start)


def _config_types(schema, found):
    """Every config dataclass reachable from ``schema``'s field types."""
    if dataclasses.is_dataclass(schema) and schema not in found:
        found.add(schema)
        for hint in typing.get_type_hints(schema).values():
            _config_types(hint, found)
    for argument in typing.get_args(schema):
        _config_types(argument, found)
    return found


def test_no_config_module_postpones_its_annotations():
    # yaml_load_typed reads each config's field types at run time: under
    # `from __future__ import annotations` they would be strings.
    modules = {sys.modules[schema.__module__] for schema in _config_types(Scenario, set())}
    assert sys.modules["rr_arm.arm"] in modules and len(modules) >= 8
    for module in modules:
        source = inspect.getsource(module)
        assert not re.search(r"^from __future__ import annotations", source, re.M), module
