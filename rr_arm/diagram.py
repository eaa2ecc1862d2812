"""The closed-loop Drake diagram: TVLQR block → Integrator (θ) → arm → tip kinematics → back."""

import dataclasses
import time

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import (
    Demultiplexer,
    Integrator,
    LogVectorOutput,
    Multiplexer,
    Saturation,
    TrajectorySource,
    VectorLogSink,
)

from rr_arm.controller import AddTvlqrController, TvlqrController
from rr_arm.dynamic_arm import make_arm_plant, make_inverse_dynamics_controller
from rr_arm.kinematics import ArmKinematics, EndEffectorPosition
from rr_arm.scenario import make_kinematics, make_path

# The signals logged by build_closed_loop, in the order SimulationResult holds them.
LOGGED_SIGNALS = (
    "ee_position",
    "fixed_point",
    "path",
    "joint_positions",
    "joint_velocity_command",
)


@dataclasses.dataclass
class ClosedLoop:
    """The built diagram and handles to its subsystems.

    Attributes:
        diagram: the closed-loop Diagram.
        controller: the TVLQR block.
        integrator: the Integrator of the commanded joint velocities (rad): the
            arm's joint angles on the kinematic plant, the desired θ_d on the
            dynamic one. It starts at the home pose plus ``initial_joint_offset``.
        saturation: the Saturation limiting |u_i| to ``max_joint_speed``, or
            None when unlimited.
        ee_kinematics: the simulated arm's tip kinematics (plant link lengths).
        path_source: the TrajectorySource of p(t), held at the goal after the end.
        loggers: a VectorLogSink per name in LOGGED_SIGNALS; the command
            logged is the one the arm receives (after saturation), the joint
            positions are the arm's own. They publish only when forced, so
            that simulate() can sample each one after the events at the
            sample time (see rr_arm.simulation).
        nominal_kinematics: the controller's model of the arm.
        plant_kinematics: the simulated arm's kinematics.
        path: the PiecewisePolynomial p(t).
        synthesis_wall_time: the seconds the controller took to build (its gains).
        plant: the dynamic arm's MultibodyPlant, or None on the kinematic plant.
        inverse_dynamics: the InverseDynamicsController, or None.
    """

    diagram: Diagram
    controller: TvlqrController
    integrator: Integrator
    saturation: Saturation | None
    ee_kinematics: EndEffectorPosition
    path_source: TrajectorySource
    loggers: dict[str, VectorLogSink]
    nominal_kinematics: ArmKinematics
    plant_kinematics: ArmKinematics
    path: object
    synthesis_wall_time: float
    plant: MultibodyPlant | None = None
    inverse_dynamics: InverseDynamicsController | None = None


def build_closed_loop(scenario):
    """Builds the scenario's closed-loop diagram and returns it with its handles.

    The controller designs with ``arm.link_lengths``; the simulated arm and its
    measured tip use ``plant_link_lengths``. The commanded joint velocities go
    (through a Saturation with ``controller.max_joint_speed``) to an
    Integrator that starts at the home pose θ1 = θ2 = δθ plus
    ``initial_joint_offset``. On the kinematic plant its output is the arm's θ;
    on the dynamic plant it is θ_d, and [θ_d, u] is the desired state of Drake's
    InverseDynamicsController, which drives a MultibodyPlant with torques
    (see rr_arm.dynamic_arm). Either way the tip is computed from the arm's
    own joint angles and fed back to the controller.
    """
    nominal, plant_kinematics = make_kinematics(scenario)
    path = make_path(scenario, nominal)
    config = scenario.controller
    initial_joint_positions = plant_kinematics.home_joint_positions + np.asarray(
        scenario.initial_joint_offset, dtype=float
    )

    builder = DiagramBuilder()
    start = time.perf_counter()
    controller = AddTvlqrController(
        builder=builder,
        path=path,
        kinematics=nominal,
        Q=config.Q,
        R=config.R,
        knot_period=scenario.trajectory.knot_period,
        design_model=config.design_model,
        reference=config.reference,
        feedforward=config.feedforward,
        synthesis=config.synthesis,
        Qf=config.Qf,
    )
    synthesis_wall_time = time.perf_counter() - start
    integrator = builder.AddNamedSystem("joint_integrator", Integrator(2))
    integrator.set_default_integral_value(initial_joint_positions)
    ee_kinematics = builder.AddNamedSystem(
        "arm_kinematics", EndEffectorPosition(kinematics=plant_kinematics)
    )
    path_source = builder.AddNamedSystem("path_source", TrajectorySource(path))

    command = controller.get_joint_velocity_command_output_port()
    saturation = None
    if config.max_joint_speed is not None:
        limit = np.full(2, config.max_joint_speed)
        saturation = builder.AddNamedSystem("joint_speed_limit", Saturation(-limit, limit))
        builder.Connect(command, saturation.get_input_port())
        command = saturation.get_output_port()
    builder.Connect(command, integrator.get_input_port())

    plant = inverse_dynamics = None
    if scenario.plant == "kinematic":
        joint_positions = integrator.get_output_port()
    else:
        dynamics = scenario.dynamics
        plant = builder.AddNamedSystem(
            "arm_plant",
            make_arm_plant(
                link_lengths=plant_kinematics.link_lengths,
                gravity_in_plane=dynamics.gravity_in_plane,
                initial_joint_positions=initial_joint_positions,
            ),
        )
        inverse_dynamics = builder.AddNamedSystem(
            "inverse_dynamics_controller",
            make_inverse_dynamics_controller(
                model_link_lengths=nominal.link_lengths,
                gravity_in_plane=dynamics.gravity_in_plane,
                natural_frequency=dynamics.natural_frequency,
                damping_ratio=dynamics.damping_ratio,
            ),
        )
        desired_state = builder.AddNamedSystem("desired_joint_state", Multiplexer([2, 2]))
        plant_state = builder.AddNamedSystem("arm_state_split", Demultiplexer([2, 2]))
        builder.Connect(integrator.get_output_port(), desired_state.get_input_port(0))
        builder.Connect(command, desired_state.get_input_port(1))
        builder.Connect(
            desired_state.get_output_port(), inverse_dynamics.get_input_port_desired_state()
        )
        builder.Connect(
            plant.get_state_output_port(), inverse_dynamics.get_input_port_estimated_state()
        )
        builder.Connect(
            inverse_dynamics.get_output_port_control(), plant.get_actuation_input_port()
        )
        builder.Connect(plant.get_state_output_port(), plant_state.get_input_port())
        joint_positions = plant_state.get_output_port(0)
    builder.Connect(joint_positions, ee_kinematics.get_joint_positions_input_port())
    builder.Connect(
        ee_kinematics.get_ee_position_output_port(), controller.get_ee_position_input_port()
    )

    sources = {
        "ee_position": ee_kinematics.get_ee_position_output_port(),
        "fixed_point": controller.get_fixed_point_output_port(),
        "path": path_source.get_output_port(),
        "joint_positions": joint_positions,
        "joint_velocity_command": command,
    }
    loggers = {}
    for name in LOGGED_SIGNALS:
        logger = LogVectorOutput(sources[name], builder, {TriggerType.kForced})
        logger.set_name(f"{name}_logger")
        loggers[name] = logger

    diagram = builder.Build()
    diagram.set_name(f"rr_arm_{scenario.plant}_closed_loop")
    return ClosedLoop(
        diagram=diagram,
        controller=controller,
        integrator=integrator,
        saturation=saturation,
        ee_kinematics=ee_kinematics,
        path_source=path_source,
        loggers=loggers,
        nominal_kinematics=nominal,
        plant_kinematics=plant_kinematics,
        path=path,
        synthesis_wall_time=synthesis_wall_time,
        plant=plant,
        inverse_dynamics=inverse_dynamics,
    )
