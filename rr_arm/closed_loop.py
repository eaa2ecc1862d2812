"""The closed-loop Drake diagram: TVLQR block → Integrator (θ) → arm → tip kinematics → back."""

import dataclasses
import time

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import Demultiplexer, Integrator, Multiplexer, Saturation

from rr_arm.arm import simulated_arm_config
from rr_arm.controller import TvlqrController
from rr_arm.dynamic_arm import make_arm_plant, make_inverse_dynamics_controller, torque_limits
from rr_arm.errors import RrArmError
from rr_arm.joint_path import make_joint_path
from rr_arm.kinematics import ArmKinematics, EndEffectorPosition, make_arm_kinematics
from rr_arm.sensor import Sensor, has_effect
from rr_arm.trajectory import make_path

# The signals simulate() samples, as ClosedLoop.signals names them.
LOGGED_SIGNALS = ("ee_position", "reference", "joint_positions", "joint_velocity_command")


@dataclasses.dataclass
class ClosedLoop:
    """The built diagram and handles to its subsystems.

    Attributes:
        diagram: the closed-loop Diagram.
        controller: the TvlqrController.
        integrator: the Integrator of the commanded joint velocities: the
            arm's joint positions on the kinematic plant, the desired θ_d on
            the dynamic one. It starts at the home pose plus
            ``initial_joint_offset``.
        ee_kinematics: the simulated arm's tip kinematics.
        signals: the output port of each of LOGGED_SIGNALS: the command is
            the one the arm receives (after any speed limit), the joint
            positions are the arm's own; on the dynamic plant also
            ``joint_torques``, the torques the plant receives (after any
            torque limit). simulate() samples them from the integrator's
            dense output (see rr_arm.simulation); the diagram has no
            loggers, as every system in it costs time at every derivative
            evaluation.
        joint_position_indices: where the arm's joint positions sit in the
            diagram's continuous state vector.
        nominal_kinematics: the controller's model of the arm.
        plant_kinematics: the simulated arm's kinematics.
        initial_ee_position: x(0), the simulated arm's tracked point at the start (m).
        path: the PiecewisePolynomial p(t).
        joint_path: the nominal joint path θ̄(t) along it.
        synthesis_wall_time: the seconds the controller took to build (its gains).
        plant: the dynamic arm's MultibodyPlant, or None on the kinematic plant.
        inverse_dynamics: the InverseDynamicsController, or None.
        sensor: the Sensor between the tip and a sampled controller, or None
            when the measurement is the tip itself.
        torque_limit: the Saturation of the dynamic arm's joint torques, or None.
    """

    diagram: Diagram
    controller: TvlqrController
    integrator: Integrator
    ee_kinematics: EndEffectorPosition
    signals: dict[str, OutputPort]
    joint_position_indices: np.ndarray
    nominal_kinematics: ArmKinematics
    plant_kinematics: ArmKinematics
    initial_ee_position: np.ndarray
    path: object
    joint_path: object
    synthesis_wall_time: float
    plant: MultibodyPlant | None = None
    inverse_dynamics: InverseDynamicsController | None = None
    sensor: Sensor | None = None
    torque_limit: Saturation | None = None


def make_plant_kinematics(scenario, nominal):
    """The simulated arm's ArmKinematics: ``plant_model``, ``plant_link_lengths`` or the nominal.

    Raises:
        RrArmError: the simulated arm's joints are not the nominal arm's.
    """
    config = simulated_arm_config(
        scenario.arm,
        plant_model=scenario.plant_model,
        plant_link_lengths=scenario.plant_link_lengths,
    )
    if config is scenario.arm:
        return nominal
    plant = make_arm_kinematics(config)
    if plant.joint_names != nominal.joint_names:
        raise RrArmError(
            f"plant_model: must have the joints of arm.model {list(nominal.joint_names)}, "
            f"got {list(plant.joint_names)}"
        )
    return plant


def initial_joint_positions(scenario, kinematics):
    """The home pose plus ``initial_joint_offset`` (rad or m)."""
    offset = scenario.initial_joint_offset
    return kinematics.home_joint_positions + (0.0 if offset is None else np.asarray(offset))


def MakeClosedLoop(scenario):
    """Builds the scenario's closed-loop diagram and returns it with its handles.

    The controller designs with ``arm``; the simulated arm and its measured
    tip use ``plant_model`` or ``plant_link_lengths`` where given. The
    commanded joint velocities go to an Integrator that starts at the home
    pose plus ``initial_joint_offset``. On the kinematic plant its output is
    the arm's θ; on the dynamic plant it is θ_d, and [θ_d, u] is the desired
    state of Drake's InverseDynamicsController, which drives a MultibodyPlant
    with torques (see rr_arm.dynamic_arm), through a Saturation at
    ``dynamics.torque_limits`` when set. Either way the tip is computed from
    the arm's own joint positions and fed back to the controller, through
    the Sensor (rr_arm.sensor) when a sampled controller's measurement is
    delayed or noisy.

    The scenario must be checked (load_scenario does it); this trusts it.
    """
    nominal = make_arm_kinematics(scenario.arm)
    plant_kinematics = make_plant_kinematics(scenario, nominal)
    path = make_path(scenario.trajectory, start=nominal.forward(nominal.home_joint_positions))
    joint_path = make_joint_path(scenario.arm, scenario.trajectory)
    initial = initial_joint_positions(scenario, plant_kinematics)
    n = nominal.num_joints

    builder = DiagramBuilder()
    start = time.perf_counter()
    controller = builder.AddNamedSystem(
        "tvlqr_controller",
        TvlqrController(
            config=scenario.controller,
            kinematics=nominal,
            path=path,
            joint_path=joint_path,
            knot_period=scenario.trajectory.knot_period,
        ),
    )
    synthesis_wall_time = time.perf_counter() - start
    integrator = builder.AddNamedSystem("joint_integrator", Integrator(n))
    integrator.set_default_integral_value(initial)
    ee_kinematics = builder.AddNamedSystem(
        "arm_kinematics", EndEffectorPosition(kinematics=plant_kinematics)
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
                arm_config=simulated_arm_config(
                    scenario.arm,
                    plant_model=scenario.plant_model,
                    plant_link_lengths=scenario.plant_link_lengths,
                ),
                gravity_in_plane=scenario.dynamics.gravity_in_plane,
                initial_joint_positions=initial,
            ),
        )
        inverse_dynamics = builder.AddNamedSystem(
            "inverse_dynamics_controller",
            make_inverse_dynamics_controller(arm_config=scenario.arm, config=scenario.dynamics),
        )
        torques = inverse_dynamics.get_output_port_control()
        limits = torque_limits(scenario.dynamics, plant)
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
    period = scenario.controller.control_period
    if period is not None and has_effect(scenario.sensor):
        sensor = builder.AddNamedSystem(
            "sensor",
            Sensor(
                config=scenario.sensor, control_period=period, size=nominal.num_task_coordinates
            ),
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
    # A diagram's continuous state is its subsystems' states in order; the
    # joint positions are the integrator's state, or the plant's first n.
    owner = integrator if plant is None else plant
    offset = 0
    for system in diagram.GetSystems():
        if system is owner:
            break
        offset += system.num_continuous_states()
    return ClosedLoop(
        diagram=diagram,
        controller=controller,
        integrator=integrator,
        ee_kinematics=ee_kinematics,
        signals=signals,
        joint_position_indices=offset + np.arange(n),
        nominal_kinematics=nominal,
        plant_kinematics=plant_kinematics,
        initial_ee_position=plant_kinematics.forward(initial),
        path=path,
        joint_path=joint_path,
        synthesis_wall_time=synthesis_wall_time,
        plant=plant,
        inverse_dynamics=inverse_dynamics,
        sensor=sensor,
        torque_limit=torque_limit,
    )
