import numpy as np
import pytest

from rr_arm import LOGGED_SIGNALS, MakeClosedLoop, load_scenario, make_design
from rr_arm.scipy_loop import fk


def test_subsystems_and_ports_are_named():
    closed_loop = MakeClosedLoop(make_design(load_scenario(name="report")))
    diagram = closed_loop.diagram
    names = {system.get_name() for system in diagram.GetSystems()}
    assert names == {"tvlqr_controller", "joint_integrator", "arm_kinematics"}
    assert set(closed_loop.signals) == set(LOGGED_SIGNALS)
    # The block is one LeafSystem here, straight in the closed loop.
    controller = diagram.GetSubsystemByName("tvlqr_controller")
    assert controller.get_ee_position_input_port().get_name() == "ee_position"
    assert closed_loop.controller.ee_position == [controller.get_ee_position_input_port()]
    command = controller.get_joint_velocity_command_output_port()
    assert closed_loop.signals["joint_velocity_command"] is command
    assert command.get_name() == "joint_velocity_command"
    kinematics = diagram.GetSubsystemByName("arm_kinematics")
    assert closed_loop.signals["ee_position"] is kinematics.get_output_port()
    # Closed: the diagram has no free input port.
    assert diagram.num_input_ports() == 0


def test_state_is_the_joint_angles_and_the_held_knot():
    closed_loop = MakeClosedLoop(make_design(load_scenario(name="report")))
    context = closed_loop.diagram.CreateDefaultContext()
    # θ, and the zero-dynamics state of the C++ tip kinematics.
    assert context.num_continuous_states() == 3
    state = context.get_continuous_state_vector().CopyToVector()
    np.testing.assert_allclose(state[closed_loop.joint_position_indices], [0.1, 0.1])
    # The index of the knot interval, which starts at [t_0, t_1): knot 1 is held.
    assert context.num_discrete_state_groups() == 1
    law = closed_loop.diagram.GetSubsystemByName("tvlqr_controller")
    assert law.knot_interval(law.GetMyContextFromRoot(context)) == 0


def test_derivatives_at_the_start_are_the_control_law():
    scenario = load_scenario(name="model_uncertainty")
    closed_loop = MakeClosedLoop(make_design(scenario))
    diagram = closed_loop.diagram
    context = diagram.CreateDefaultContext()
    derivatives = diagram.EvalTimeDerivatives(context).CopyToVector()
    derivatives = derivatives[closed_loop.joint_position_indices]
    controller = closed_loop.controller
    # The simulated arm (0.55/0.45) measures its own tip; the held knot is knot 1.
    x = fk(np.array([0.1, 0.1]), (0.55, 0.45))
    schedule = controller.schedule
    expected = -schedule.gains[1] @ (x - schedule.points[1])
    np.testing.assert_allclose(derivatives, expected, rtol=1e-12)


def test_graphviz_shows_the_loop():
    dot = MakeClosedLoop(make_design(load_scenario(name="report"))).diagram.GetGraphvizString()
    for name in (
        "tvlqr_controller",
        "joint_integrator",
        "arm_kinematics",
        "joint_velocity_command",
    ):
        assert name in dot


@pytest.mark.parametrize("name, n, m", [("planar_3r", 3, 2), ("spatial_3r", 3, 3)])
def test_any_arm_closes_the_same_loop_with_its_sizes(name, n, m):
    closed_loop = MakeClosedLoop(make_design(load_scenario(name=name)))
    context = closed_loop.diagram.CreateDefaultContext()
    assert context.num_continuous_states() == n + 1
    controller = closed_loop.controller
    assert [port.size() for port in controller.ee_position] == [m]
    assert controller.joint_velocity_command.size() == n
    assert controller.reference.size() == m
    # The derivatives at the start are the law at the home pose.
    derivatives = closed_loop.diagram.EvalTimeDerivatives(context).CopyToVector()
    derivatives = derivatives[closed_loop.joint_position_indices]
    home = closed_loop.design.kinematics.home_joint_positions
    x = closed_loop.design.kinematics.forward(home)
    schedule = controller.schedule
    np.testing.assert_allclose(
        derivatives, -schedule.gains[1] @ (x - schedule.points[1]), rtol=1e-12
    )


@pytest.mark.parametrize("implementation", ["leaf_system", "compiled"])
def test_the_closed_loop_added_to_a_builder_takes_drakes_loggers(implementation):
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from rr_arm import AddClosedLoop, simulate_design
    from rr_arm.simulation import make_simulator

    scenario = load_scenario(
        name="report", text=f"controller: {{implementation: {implementation}}}"
    )
    design = make_design(scenario)
    builder = DiagramBuilder()
    closed_loop = AddClosedLoop(builder, design)
    assert closed_loop.diagram is None
    loggers = {
        name: LogVectorOutput(port, builder, publish_period=scenario.simulation.log_period)
        for name, port in closed_loop.signals.items()
    }
    simulator = make_simulator(builder.Build(), scenario.simulation.simulator)
    simulator.AdvanceTo(scenario.simulation.duration)
    context = simulator.get_context()
    logs = {name: logger.FindLog(context) for name, logger in loggers.items()}
    recorded = simulate_design(design)
    np.testing.assert_allclose(logs["ee_position"].sample_times(), recorded.time, atol=1e-12)
    # The same ODE to the integrator's accuracy (1e-6), with other steps: a
    # logger's publish ends a step.
    logged_tip = logs["ee_position"].data().T
    np.testing.assert_allclose(logged_tip, recorded.ee_position, rtol=0, atol=1e-6)
    # The logged tip is the closed-form forward kinematics of the logged θ.
    np.testing.assert_allclose(
        logged_tip, fk(logs["joint_positions"].data(), (0.5, 0.5)).T, rtol=0, atol=1e-12
    )
