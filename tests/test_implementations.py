"""The two implementations of every law, and how simulate() samples them.

``controller.implementation: compiled`` builds each law from the same gains
in Drake's C++ systems; its logs must equal the LeafSystem's. simulate()
samples the integrator's dense output; its logs must equal those of a run
that stops at every sample.
"""

import copy

import numpy as np
import pytest
from helpers import designed
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from rr_arm import LAWS, MakeClosedLoop, load_scenario, make_design, scenario_names, simulate
from rr_arm.gains import DESIGN_MODELS
from rr_arm.sweep import load_case

# Every logged signal, and how far apart the implementations may be.
SIGNALS = ("ee_position", "reference", "joint_positions", "joint_velocity_commands")
EQUAL = 3e-9


def run(scenario, implementation):
    scenario = copy.deepcopy(scenario)
    scenario.controller.implementation = implementation
    return simulate(scenario)


def assert_same_logs(a, b, tolerance, velocity_tolerance=None):
    np.testing.assert_array_equal(a.time, b.time)
    for signal in SIGNALS:
        within = tolerance
        if signal == "joint_velocity_commands" and velocity_tolerance is not None:
            within = velocity_tolerance
        np.testing.assert_allclose(
            getattr(a, signal), getattr(b, signal), rtol=0, atol=within, err_msg=signal
        )


@pytest.mark.parametrize("name", scenario_names())
def test_compiled_logs_equal_the_leaf_systems_on_every_shipped_scenario(name):
    scenario = load_scenario(name=name)
    # A law on the arm's dynamics logs the joint velocities of its stiff loop
    # (its state, not a command), which two step sequences leave 1e-7 rad/s
    # apart: within the integrator's accuracy.
    velocities = 1e-6 if scenario.controller.command == "joint_torque" else None
    assert_same_logs(run(scenario, "leaf_system"), run(scenario, "compiled"), EQUAL, velocities)


@pytest.mark.parametrize("design_model", DESIGN_MODELS)
@pytest.mark.parametrize("combination", LAWS, ids=lambda c: "-".join(map(str, c)))
@pytest.mark.parametrize("name", ["report", "planar_3r"])
def test_compiled_logs_equal_the_leaf_systems_for_every_combination(
    name, combination, design_model
):
    reference, feedforward, synthesis = combination
    text = (
        f"controller: {{reference: {reference}, feedforward: {str(feedforward).lower()}, "
        f"synthesis: {synthesis}, design_model: {design_model}, max_joint_speed: 0.9}}\n"
        f"simulation: {{duration: 2.0}}"
    )
    scenario = load_scenario(name=name, text=text)
    assert_same_logs(run(scenario, "leaf_system"), run(scenario, "compiled"), EQUAL)


@pytest.mark.parametrize("implementation", ["leaf_system", "compiled"])
def test_a_sample_at_a_knot_time_shows_the_new_knot_and_its_command(implementation):
    scenario = load_scenario(name="report_low_r")
    result = run(scenario, implementation)
    schedule = MakeClosedLoop(make_design(scenario)).controller.schedule
    for k in range(len(schedule.times) - 1):
        (i,) = np.flatnonzero(np.abs(result.time - schedule.times[k]) < 1e-9)
        x = result.ee_position[i]
        np.testing.assert_array_equal(result.reference[i], schedule.points[k + 1])
        np.testing.assert_allclose(
            result.joint_velocity_commands[i],
            -schedule.gains[k + 1] @ (x - schedule.points[k + 1]),
            rtol=0,
            atol=1e-12,
        )
        if k:
            # The sample just before shows the knot held until then.
            np.testing.assert_array_equal(result.reference[i - 1], schedule.points[k])


def stop_at_every_sample(scenario):
    """The closed loop sampled as before dense output: advance to each sample, switch, read."""
    closed_loop = MakeClosedLoop(make_design(scenario))
    simulator = Simulator(closed_loop.diagram)
    ApplySimulatorConfig(scenario.simulation.simulator, simulator)
    context = simulator.get_mutable_context()
    times = 0.01 * np.arange(601)
    knots = closed_loop.controller.schedule.times
    samples = {name: [] for name in closed_loop.signals}
    simulator.Initialize()
    for t in times:
        knot = knots[np.argmin(np.abs(knots - t))]
        at_knot = abs(knot - t) < 1e-9
        simulator.AdvanceTo(knot if at_knot else t)
        if at_knot:
            simulator.AdvancePendingEvents()
        for name, port in closed_loop.signals.items():
            samples[name].append(port.Eval(port.get_system().GetMyContextFromRoot(context)))
    return {name: np.array(values) for name, values in samples.items()}


@pytest.mark.parametrize("name", ["report", "feedforward", "finite_horizon"])
def test_dense_output_logs_equal_those_of_a_run_that_stops_at_every_sample(name):
    scenario = load_scenario(name=name)
    result = simulate(scenario)
    stopped = stop_at_every_sample(scenario)
    # Different steps at RK3's accuracy of 1e-6: the two agree far inside it.
    for signal, logged in (
        ("ee_position", result.ee_position),
        ("joint_positions", result.joint_positions),
        ("joint_velocity_command", result.joint_velocity_commands),
    ):
        np.testing.assert_allclose(logged, stopped[signal], rtol=0, atol=1e-6, err_msg=signal)
    np.testing.assert_allclose(result.reference, stopped["reference"], rtol=0, atol=1e-12)


def test_a_sweep_runs_the_compiled_law_unless_the_scenario_names_one():
    from pydrake.common.yaml import yaml_dump_typed

    base = load_scenario(name="report")
    case = load_case(yaml_dump_typed(base), {})
    # Loading leaves the field as it was; the design says what null means there.
    assert case.controller.implementation is None
    assert make_design(case, where="sweep").controller.implementation == "compiled"
    assert make_design(case).controller.implementation == "leaf_system"
    named = load_scenario(name="report", text="controller: {implementation: leaf_system}")
    case = load_case(yaml_dump_typed(named), {})
    assert make_design(case, where="sweep").controller.implementation == "leaf_system"
    assert simulate(load_scenario(name="report", text="simulation: {duration: 0.2}"))


def test_an_unknown_implementation_is_refused():
    from rr_arm import RrArmError

    with pytest.raises(RrArmError, match=r"controller\.implementation: must be null or one of"):
        designed(text="controller: {implementation: fortran}")
