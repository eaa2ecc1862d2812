"""The closed-loop Drake diagram: TVLQR block → Integrator (θ) → arm → tip kinematics → back."""

import dataclasses

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort, System
from pydrake.systems.primitives import Integrator

from rr_arm.controller import AddTrackingLaw, TrackingLawPorts
from rr_arm.dynamic_arm import AddTorqueDrivenArm, DynamicArm
from rr_arm.kinematics import AddEndEffectorPosition
from rr_arm.sensor import Sensor, check_sensor_config, has_effect
from rr_arm.simulated_arm import AddSimulatedArm

# The signals a run logs, as ClosedLoop.signals names them.
LOGGED_SIGNALS = ("ee_position", "reference", "joint_positions", "joint_velocity_command")


@dataclasses.dataclass
class ClosedLoop:
    """The built diagram and handles to its subsystems.

    AddClosedLoop fills in the systems and ports; MakeClosedLoop also the
    diagram and the state indices, which AddClosedLoop leaves None as they
    belong to whichever diagram the builder makes.

    Attributes:
        diagram: the closed-loop Diagram.
        design: the Design it was built from (rr_arm.design).
        controller: the TrackingLawPorts of the block's systems (AddTrackingLaw).
        integrator: the Integrator of the commanded joint velocities: the
            arm's joint positions on the kinematic plant, the desired θ_d on
            the dynamic one. It starts at the design's initial joint
            positions. None for a law that commands the torques itself.
        ee_kinematics: the simulated arm's tip kinematics (AddEndEffectorPosition).
        signals: the output port of each of LOGGED_SIGNALS: the command is
            the one the arm receives (after any speed limit), the joint
            positions are the arm's own; on the dynamic plant also
            ``joint_torques``, the torques the plant receives (after any
            torque limit). A law on the arm's dynamics has
            ``joint_torque_command`` in place of the velocity command, and its
            ``reference`` is the nominal joint state. The diagram has no
            loggers: rr_arm.simulation
            records the run from the integrator's dense output, which
            costs less (docs/design.md gives the measurement); add Drake's
            LogVectorOutput to these ports through AddClosedLoop to log
            them in the diagram instead.
        joint_position_indices: where the arm's joint positions sit in the
            diagram's continuous state vector.
        integrator_state_indices: where the integrator's state sits in it,
            or None without one.
        dynamic: the dynamic arm's handles (rr_arm.dynamic_arm.DynamicArm:
            its plant, the InverseDynamicsController, the torque limit), or
            None on the kinematic plant.
        plant_state_indices: where the dynamic arm's state [θ, θ̇] sits in
            the diagram's continuous state vector, or None.
        sensor: the Sensor between the tip and a sampled controller, or None
            when the measurement is the tip itself.
    """

    diagram: Diagram | None
    design: object
    controller: TrackingLawPorts
    integrator: Integrator | None
    ee_kinematics: System
    signals: dict[str, OutputPort]
    joint_position_indices: np.ndarray | None = None
    integrator_state_indices: np.ndarray | None = None
    dynamic: DynamicArm | None = None
    plant_state_indices: np.ndarray | None = None
    sensor: Sensor | None = None


def MakeClosedLoop(design):
    """Builds a design's closed-loop diagram and returns it with its handles.

    The diagram is AddClosedLoop's systems alone, named
    ``rr_arm_<plant>_closed_loop``.

    Args:
        design: a Design (rr_arm.design.make_design).

    Raises:
        TypeError: ``design`` is not a Design.
    """
    # By what it has: rr_arm.design, a layer above, makes it.
    if not all(hasattr(design, name) for name in ("scenario", "law", "kinematics", "path")):
        raise TypeError(
            f"MakeClosedLoop: design must be a Design (from make_design), "
            f"got {type(design).__name__}"
        )
    builder = DiagramBuilder()
    closed_loop = AddClosedLoop(builder, design)
    diagram = builder.Build()
    diagram.set_name(f"rr_arm_{design.scenario.plant}_closed_loop")
    # The joint positions are the integrator's state, or the plant's first n.
    n = design.kinematics.num_joints
    integrator = closed_loop.integrator
    integrator_indices = None if integrator is None else state_indices(diagram, integrator)
    dynamic = closed_loop.dynamic
    plant_indices = None if dynamic is None else state_indices(diagram, dynamic.plant)
    return dataclasses.replace(
        closed_loop,
        diagram=diagram,
        joint_position_indices=(integrator_indices if dynamic is None else plant_indices)[:n],
        integrator_state_indices=integrator_indices,
        plant_state_indices=plant_indices,
    )


def AddClosedLoop(builder, design):
    """Adds a design's closed loop to ``builder`` and returns its handles.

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
        builder: the DiagramBuilder to add the systems to.
        design: a Design (rr_arm.design.make_design).

    Returns:
        A ClosedLoop without its diagram and state indices.
    """
    n = design.kinematics.num_joints

    # The block's and the tip kinematics' systems go straight into the
    # builder, not in diagrams of their own (TvlqrController and
    # EndEffectorPosition are those): each level of nesting costs time at
    # every derivative evaluation.
    controller = AddTrackingLaw(
        builder=builder, law=design.law, config=design.controller, name="tvlqr_controller"
    )
    if design.law.command_name == "joint_torque_command":
        return _add_torque_loop(builder, design, controller)
    integrator = builder.AddNamedSystem("joint_integrator", Integrator(n))
    integrator.set_default_integral_value(design.initial_joint_positions)
    ee_kinematics = AddEndEffectorPosition(
        builder=builder, kinematics=design.simulated_kinematics, name="arm_kinematics"
    )
    command = controller.joint_velocity_command
    builder.Connect(command, integrator.get_input_port())

    # θ_d = ∫u and θ̇_d = u: the arm itself on the kinematic plant.
    arm = AddSimulatedArm(
        builder=builder,
        design=design,
        joint_positions_desired=integrator.get_output_port(),
        joint_velocities_desired=command,
    )
    joint_positions, dynamic = arm.joint_positions, arm.dynamic
    builder.Connect(joint_positions, ee_kinematics.get_input_port())
    sensor = _AddMeasurement(builder, design, ee_kinematics.get_output_port(), controller)

    signals = {
        "ee_position": ee_kinematics.get_output_port(),
        "reference": controller.reference,
        "joint_positions": joint_positions,
        "joint_velocity_command": command,
    }
    if arm.joint_torques is not None:
        signals["joint_torques"] = arm.joint_torques

    # Without its diagram, which the builder has yet to make.
    return ClosedLoop(
        None, design, controller, integrator, ee_kinematics, signals, dynamic=dynamic, sensor=sensor
    )


def _add_torque_loop(builder, design, controller):
    """The closed loop of a law on the arm's dynamics: its torques drive the plant directly.

    The law reads the plant's joint state [θ, θ̇] and its torques go to the
    plant's actuation (rr_arm.dynamic_arm.AddTorqueDrivenArm), through the
    torque limits when set; there is no integrator and no inverse-dynamics
    servo. The tip, from the plant's joint positions, is logged, not fed back.
    """
    scenario = design.scenario
    ee_kinematics = AddEndEffectorPosition(
        builder=builder, kinematics=design.simulated_kinematics, name="arm_kinematics"
    )
    command = controller.joint_velocity_command
    dynamic = AddTorqueDrivenArm(
        builder=builder,
        simulated_arm=design.simulated_arm,
        config=scenario.dynamics,
        initial_joint_positions=design.initial_joint_positions,
        torques=command,
    )
    builder.Connect(dynamic.joint_positions, ee_kinematics.get_input_port())
    sensor = _AddMeasurement(builder, design, dynamic.plant.get_state_output_port(), controller)
    if controller.joint_torque_applied is not None:
        builder.Connect(
            dynamic.plant.get_net_actuation_output_port(), controller.joint_torque_applied
        )
    signals = {
        "ee_position": ee_kinematics.get_output_port(),
        "reference": controller.reference,
        "joint_positions": dynamic.joint_positions,
        "joint_torque_command": command,
        "joint_torques": dynamic.torques,
    }
    return ClosedLoop(
        None, design, controller, None, ee_kinematics, signals, dynamic=dynamic, sensor=sensor
    )


def _AddMeasurement(builder, design, measured, controller):
    """Connects what the law measures to it: ``measured`` itself, or through the Sensor.

    The Sensor (rr_arm.sensor) delays and disturbs a sampled controller's
    measurement when the scenario asks; it is returned, or None.
    """
    sensor = None
    period = design.controller.control_period
    config = design.scenario.sensor
    check_sensor_config(config, control_period=period)
    if period is not None and has_effect(config):
        size = measured.size()
        sensor = builder.AddNamedSystem(
            "sensor", Sensor(config=config, control_period=period, size=size)
        )
        builder.Connect(measured, sensor.get_ee_position_input_port())
        measured = sensor.get_measurement_output_port()
    for port in controller.ee_position:
        builder.Connect(measured, port)
    return sensor


def state_indices(diagram, system):
    """Where a subsystem's continuous state sits in its diagram's continuous state vector."""
    # A diagram's continuous state is its subsystems' states, in order.
    offset = 0
    for candidate in diagram.GetSystems():
        if candidate is system:
            return offset + np.arange(system.num_continuous_states())
        offset += candidate.num_continuous_states()
    raise ValueError(f"{system.get_name()} is not a subsystem of {diagram.get_name()}")
