"""The closed-loop Drake diagram: TVLQR block → Integrator (θ) → arm → tip kinematics → back."""

import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import Demultiplexer, Integrator, Multiplexer, Saturation

from rr_arm.controller import TvlqrController
from rr_arm.dynamic_arm import make_arm_plant, make_inverse_dynamics_controller
from rr_arm.kinematics import EndEffectorPosition
from rr_arm.sensor import Sensor, has_effect

# The signals a run logs, as ClosedLoop.signals names them.
LOGGED_SIGNALS = ("ee_position", "reference", "joint_positions", "joint_velocity_command")


@dataclasses.dataclass
class ClosedLoop:
    """The built diagram and handles to its subsystems.

    Attributes:
        diagram: the closed-loop Diagram.
        design: the Design it was built from (rr_arm.design).
        controller: the TvlqrController.
        integrator: the Integrator of the commanded joint velocities: the
            arm's joint positions on the kinematic plant, the desired θ_d on
            the dynamic one. It starts at the design's initial joint
            positions.
        ee_kinematics: the simulated arm's tip kinematics.
        signals: the output port of each of LOGGED_SIGNALS: the command is
            the one the arm receives (after any speed limit), the joint
            positions are the arm's own; on the dynamic plant also
            ``joint_torques``, the torques the plant receives (after any
            torque limit). The diagram has no loggers: rr_arm.simulation
            records the run from the integrator's dense output, as every
            system in a diagram costs time at every derivative evaluation.
        joint_position_indices: where the arm's joint positions sit in the
            diagram's continuous state vector.
        plant: the dynamic arm's MultibodyPlant, or None on the kinematic plant.
        inverse_dynamics: the InverseDynamicsController, or None.
        sensor: the Sensor between the tip and a sampled controller, or None
            when the measurement is the tip itself.
        torque_limit: the Saturation of the dynamic arm's joint torques, or None.
    """

    diagram: Diagram
    design: object
    controller: TvlqrController
    integrator: Integrator
    ee_kinematics: EndEffectorPosition
    signals: dict[str, OutputPort]
    joint_position_indices: np.ndarray
    plant: MultibodyPlant | None = None
    inverse_dynamics: InverseDynamicsController | None = None
    sensor: Sensor | None = None
    torque_limit: Saturation | None = None


def MakeClosedLoop(design):
    """Builds a design's closed-loop diagram and returns it with its handles.

    The controller is the design's law; the simulated arm and its measured
    tip are the design's simulated arm. The commanded joint velocities go to
    an Integrator that starts at the design's initial joint positions. On the
    kinematic plant its output is the arm's θ; on the dynamic plant it is
    θ_d, and [θ_d, u] is the desired state of Drake's
    InverseDynamicsController, which drives a MultibodyPlant with torques
    (see rr_arm.dynamic_arm), through a Saturation at the design's torque
    limits when set. Either way the tip is computed from the arm's own joint
    positions and fed back to the controller, through the Sensor
    (rr_arm.sensor) when a sampled controller's measurement is delayed or
    noisy.

    Args:
        design: a Design (rr_arm.design.make_design).
    """
    scenario = design.scenario
    n = design.kinematics.num_joints

    builder = DiagramBuilder()
    controller = builder.AddNamedSystem(
        "tvlqr_controller", TvlqrController(law=design.law, config=design.controller)
    )
    integrator = builder.AddNamedSystem("joint_integrator", Integrator(n))
    integrator.set_default_integral_value(design.initial_joint_positions)
    ee_kinematics = builder.AddNamedSystem(
        "arm_kinematics", EndEffectorPosition(kinematics=design.simulated_kinematics)
    )
    command = controller.get_joint_velocity_command_output_port()
    builder.Connect(command, integrator.get_input_port())

    plant = inverse_dynamics = torque_limit = None
    if scenario.plant == "kinematic":
        joint_positions = integrator.get_output_port()
    else:
        plant = builder.AddNamedSystem(
            "arm_plant",
            make_arm_plant(
                arm=design.simulated_arm,
                gravity_in_plane=scenario.dynamics.gravity_in_plane,
                initial_joint_positions=design.initial_joint_positions,
            ),
        )
        inverse_dynamics = builder.AddNamedSystem(
            "inverse_dynamics_controller",
            make_inverse_dynamics_controller(model=design.dynamic_model, config=scenario.dynamics),
        )
        torques = inverse_dynamics.get_output_port_control()
        limits = design.torque_limits
        if limits is not None:
            torque_limit = builder.AddNamedSystem("torque_limit", Saturation(-limits, limits))
            builder.Connect(torques, torque_limit.get_input_port())
            torques = torque_limit.get_output_port()
        desired_state = builder.AddNamedSystem("desired_joint_state", Multiplexer([n, n]))
        plant_state = builder.AddNamedSystem("arm_state_split", Demultiplexer([n, n]))
        builder.Connect(integrator.get_output_port(), desired_state.get_input_port(0))
        builder.Connect(command, desired_state.get_input_port(1))
        builder.Connect(
            desired_state.get_output_port(), inverse_dynamics.get_input_port_desired_state()
        )
        builder.Connect(
            plant.get_state_output_port(), inverse_dynamics.get_input_port_estimated_state()
        )
        builder.Connect(torques, plant.get_actuation_input_port())
        builder.Connect(plant.get_state_output_port(), plant_state.get_input_port())
        joint_positions = plant_state.get_output_port(0)
    builder.Connect(joint_positions, ee_kinematics.get_joint_positions_input_port())
    measured = ee_kinematics.get_ee_position_output_port()
    sensor = None
    period = design.controller.control_period
    if period is not None and has_effect(scenario.sensor):
        sensor = builder.AddNamedSystem(
            "sensor",
            Sensor(config=scenario.sensor, control_period=period, size=design.task.size),
        )
        builder.Connect(measured, sensor.get_ee_position_input_port())
        measured = sensor.get_measurement_output_port()
    builder.Connect(measured, controller.get_ee_position_input_port())

    signals = {
        "ee_position": ee_kinematics.get_ee_position_output_port(),
        "reference": controller.get_reference_output_port(),
        "joint_positions": joint_positions,
        "joint_velocity_command": command,
    }
    if plant is not None:
        signals["joint_torques"] = torques

    diagram = builder.Build()
    diagram.set_name(f"rr_arm_{scenario.plant}_closed_loop")
    # The joint positions are the integrator's state, or the plant's first n.
    owner = integrator if plant is None else plant
    return ClosedLoop(
        diagram=diagram,
        design=design,
        controller=controller,
        integrator=integrator,
        ee_kinematics=ee_kinematics,
        signals=signals,
        joint_position_indices=state_indices(diagram, owner)[:n],
        plant=plant,
        inverse_dynamics=inverse_dynamics,
        sensor=sensor,
        torque_limit=torque_limit,
    )


def state_indices(diagram, system):
    """Where a subsystem's continuous state sits in its diagram's continuous state vector."""
    # A diagram's continuous state is its subsystems' states, in order.
    offset = 0
    for candidate in diagram.GetSystems():
        if candidate is system:
            return offset + np.arange(system.num_continuous_states())
        offset += candidate.num_continuous_states()
    raise ValueError(f"{system.get_name()} is not a subsystem of {diagram.get_name()}")
