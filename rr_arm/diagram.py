"""The closed-loop Drake diagram: TVLQR block → Integrator (θ) → tip kinematics → back."""

import dataclasses
import time

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, TriggerType
from pydrake.systems.primitives import (
    Integrator,
    LogVectorOutput,
    Saturation,
    TrajectorySource,
    VectorLogSink,
)

from rr_arm.controller import TvlqrController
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
        integrator: the Integrator whose state is θ (rad), from the home pose
            plus ``initial_joint_offset``.
        saturation: the Saturation limiting |u_i| to ``max_joint_speed``, or
            None when unlimited.
        ee_kinematics: the simulated arm's tip kinematics (plant link lengths).
        path_source: the TrajectorySource of p(t), held at the goal after the end.
        loggers: a VectorLogSink per name in LOGGED_SIGNALS; the command
            logged is the one the integrator receives (after saturation).
            They publish only
            when forced, so that simulate() can sample each one after the
            events at the sample time (see rr_arm.simulation).
        nominal_kinematics: the controller's model of the arm.
        plant_kinematics: the simulated arm.
        path: the PiecewisePolynomial p(t).
        synthesis_wall_time: the seconds the controller took to build (its gains).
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


def build_closed_loop(scenario):
    """Builds the scenario's closed-loop diagram and returns it with its handles.

    The controller designs with ``arm.link_lengths``; the integrated arm and its
    measured tip use ``plant_link_lengths``. θ starts at the home pose
    θ1 = θ2 = δθ plus ``initial_joint_offset`` (the Integrator's default
    integral value). With ``controller.max_joint_speed`` a Saturation sits
    between the controller and the integrator.
    """
    nominal, plant = make_kinematics(scenario)
    path = make_path(scenario, nominal)
    config = scenario.controller

    builder = DiagramBuilder()
    start = time.perf_counter()
    tvlqr = TvlqrController(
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
    controller = builder.AddNamedSystem("tvlqr_controller", tvlqr)
    integrator = builder.AddNamedSystem("joint_integrator", Integrator(2))
    integrator.set_default_integral_value(
        plant.home_joint_positions + np.asarray(scenario.initial_joint_offset, dtype=float)
    )
    ee_kinematics = builder.AddNamedSystem("arm_kinematics", EndEffectorPosition(kinematics=plant))
    path_source = builder.AddNamedSystem("path_source", TrajectorySource(path))

    command = controller.get_joint_velocity_command_output_port()
    saturation = None
    if config.max_joint_speed is not None:
        limit = np.full(2, config.max_joint_speed)
        saturation = builder.AddNamedSystem("joint_speed_limit", Saturation(-limit, limit))
        builder.Connect(command, saturation.get_input_port())
        command = saturation.get_output_port()
    builder.Connect(command, integrator.get_input_port())
    builder.Connect(integrator.get_output_port(), ee_kinematics.get_joint_positions_input_port())
    builder.Connect(
        ee_kinematics.get_ee_position_output_port(), controller.get_ee_position_input_port()
    )

    sources = {
        "ee_position": ee_kinematics.get_ee_position_output_port(),
        "fixed_point": controller.get_fixed_point_output_port(),
        "path": path_source.get_output_port(),
        "joint_positions": integrator.get_output_port(),
        "joint_velocity_command": command,
    }
    loggers = {}
    for name in LOGGED_SIGNALS:
        logger = LogVectorOutput(sources[name], builder, {TriggerType.kForced})
        logger.set_name(f"{name}_logger")
        loggers[name] = logger

    diagram = builder.Build()
    diagram.set_name("rr_arm_closed_loop")
    return ClosedLoop(
        diagram=diagram,
        controller=controller,
        integrator=integrator,
        saturation=saturation,
        ee_kinematics=ee_kinematics,
        path_source=path_source,
        loggers=loggers,
        nominal_kinematics=nominal,
        plant_kinematics=plant,
        path=path,
        synthesis_wall_time=synthesis_wall_time,
    )
