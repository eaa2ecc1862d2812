"""The design of a scenario: its arms, path, nominal joint path and law, made once.

``make_design`` is the one step between a loaded scenario and a diagram. It
reads the arm's model, checks what depends on it (the shapes that follow the
number of joints, the home pose, the simulated arm's joints), builds the path
and solves its nominal joint path (raising the geometric errors: a goal out
of reach, a path near a singularity or past a joint limit), and synthesizes
the law, checking its gains. The closed loop, ``margins``, ``compare``,
``animate``, ``sweep`` and ``bench`` all take the Design it returns.

Two things are kept per process, keyed by the content they are made from
(the model file's hash and the config values, never an object's id): the
nominal geometry (rr_arm.arm_models.nominal_geometry: the arm's model, path
and joint path; solved and checked every millisecond, a tenth of a second
to half a second on a 3- to 7-joint arm) and the law (51 LQRs, or a Riccati ODE, for each set of
weights); sweeps and comparisons that vary only the simulated arm, the
sensor or the simulation reuse both. The dynamic arm's plants are parts of
the diagram and are made with it (rr_arm.closed_loop).
"""

import dataclasses

import numpy as np

from rr_arm.arm import ArmModel
from rr_arm.arm_models import NominalGeometry, make_arm_model, nominal_geometry
from rr_arm.caches import Cache
from rr_arm.controller import (
    DEFAULT_IMPLEMENTATION,
    check_controller_config,
    check_max_joint_speed,
    resolved_implementation,
)
from rr_arm.dynamic_arm import gravity, torque_bounds
from rr_arm.errors import RrArmError
from rr_arm.laws import TrackingLaw, synthesize
from rr_arm.limits import shown
from rr_arm.retiming import Retiming, retime
from rr_arm.scenario import Scenario, check_scenario, is_checked


@dataclasses.dataclass(frozen=True)
class Design:
    """Everything a scenario's diagram is built from, made once by make_design.

    Attributes:
        scenario: the Scenario it was made from, checked; with a retimed
            path's durations when ``retiming`` slowed it.
        controller: ``scenario.controller`` with its implementation resolved
            (rr_arm.controller.resolved_implementation).
        geometry: the NominalGeometry (rr_arm.arm_models): the nominal arm,
            its path and its nominal joint path, which design the law.
        simulated_arm: the simulated arm's ArmModel (``plant_model`` or
            ``plant_link_lengths``; the nominal arm itself without them).
        law: the TrackingLaw.
        synthesis_wall_time: the seconds the law's synthesis took (when it
            was first made in this process).
        retiming: how ``trajectory.retime`` timed the path (rr_arm.retiming),
            or None; ``scenario`` then holds the retimed durations.
    """

    scenario: object
    controller: object
    geometry: NominalGeometry
    simulated_arm: ArmModel
    law: TrackingLaw
    synthesis_wall_time: float = 0.0
    retiming: Retiming | None = None

    @property
    def arm(self):
        """The nominal arm's ArmModel."""
        return self.geometry.arm

    @property
    def kinematics(self):
        """The nominal arm's ArmKinematics."""
        return self.geometry.arm.kinematics()

    @property
    def path(self):
        """The tool's reference signal: p(t) (m), with a pose task's quaternion."""
        return self.geometry.path

    @property
    def design_path(self):
        """ξ(t), whose rate is the task velocity (the path itself for a position task)."""
        return self.geometry.design_path

    @property
    def joint_path(self):
        """The nominal joint path θ̄(t) along the path."""
        return self.geometry.joint_path

    @property
    def task(self):
        """The TaskSpace."""
        return self.kinematics.task

    @property
    def simulated_kinematics(self):
        """The simulated arm's ArmKinematics."""
        return self.simulated_arm.kinematics()

    @property
    def initial_joint_positions(self):
        """Where the simulated arm starts: its home pose plus ``initial_joint_offset``."""
        offset = self.scenario.initial_joint_offset
        home = self.simulated_kinematics.home_joint_positions
        return home if offset is None else home + np.asarray(offset, dtype=float)

    @property
    def initial_ee_position(self):
        """x(0): the simulated arm's tracked point at the start (m)."""
        return self.simulated_kinematics.forward(self.initial_joint_positions)


# The laws, by content (the nominal geometry's key and the law's config).
_laws = Cache("laws", size=64)


def make_design(scenario, *, where="single run"):
    """Makes a scenario's Design: the one place its arms, path, joint path and law are made.

    Each config is checked as it is used (its module's ``check_…``), along
    with what needs the model: the shapes that follow the arm's joints and
    the path's geometry.

    Args:
        scenario: a Scenario (rr_arm.load_scenario).
        where: "single run" or "sweep": what ``controller.implementation:
            null`` means (rr_arm.controller.DEFAULT_IMPLEMENTATION).

    Raises:
        RrArmError: naming the field at fault: anything load_scenario
            refuses, a model that does not load or does not fit the other
            fields, a goal or path the arm cannot follow, gains that
            cannot be used, or, for ``plant: dynamic``, an inertia Drake
            finds not physically valid; or ``where`` neither "single run"
            nor "sweep". Drake's warnings about the models are printed once
            the design is made (ArmModel.show_warnings).
        TypeError: ``scenario`` is not a Scenario.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(
            f"make_design: scenario must be a Scenario (from load_scenario), "
            f"got {type(scenario).__name__}"
        )
    if where not in tuple(DEFAULT_IMPLEMENTATION):
        raise RrArmError(
            f"make_design: where must be one of {', '.join(map(repr, DEFAULT_IMPLEMENTATION))}, "
            f"got {shown(where)}"
        )
    trajectory = scenario.trajectory
    # What needs no model first, each config by its own module; the rest as
    # each part is made from it.
    # A Scenario made by hand, or changed after load_scenario, is checked as
    # a loaded one is (types, shapes and ranges); the design checks the rest.
    if not is_checked(scenario):
        check_scenario(scenario)
    controller = dataclasses.replace(
        scenario.controller,
        implementation=resolved_implementation(scenario.controller, where=where),
    )
    check_controller_config(controller, knot_period=trajectory.knot_period)
    geometry = nominal_geometry(scenario.arm, trajectory)
    arm = geometry.arm
    simulated_arm = arm.simulated(
        plant_model=scenario.plant_model, plant_link_lengths=scenario.plant_link_lengths
    )
    n = arm.kinematics().num_joints
    offset = scenario.initial_joint_offset
    if offset is not None and len(offset) != n:
        raise RrArmError(
            f"initial_joint_offset: must hold one offset per joint ({n}), got {len(offset)}"
        )
    controller = dataclasses.replace(
        controller, max_joint_speed=_speed_limit(controller.max_joint_speed, arm.kinematics())
    )
    if controller.command == "joint_torque":
        _check_torque_law(scenario, controller)
    # The nominal arm's dynamic plant, for what is timed or designed on it.
    dynamic_plant = None
    if scenario.plant == "dynamic" and (trajectory.retime or controller.command == "joint_torque"):
        dynamic_plant = arm.dynamic_plant(gravity=gravity(scenario.dynamics))
    retiming = None
    if trajectory.retime:
        torque = None
        if dynamic_plant is not None:
            limits = arm.torque_limits(scenario.dynamics.torque_limits, dynamic_plant)
            torque = (dynamic_plant, torque_bounds(dynamic_plant, limits))
        retiming = retime(
            geometry=geometry,
            duration=trajectory.duration,
            knot_period=trajectory.knot_period,
            speed_limits=controller.max_joint_speed,
            torque=torque,
        )
        if retiming.delay > 0.0:
            scenario = _retimed(scenario, retiming)
            trajectory = scenario.trajectory
            geometry = nominal_geometry(scenario.arm, trajectory)
    key = (geometry.key, _law_key(controller))
    if controller.command == "joint_torque":
        # The law follows from the nominal arm's dynamics too.
        key += (gravity(scenario.dynamics),)
    law = _laws.get(
        key,
        lambda: synthesize(
            controller,
            path=geometry.path,
            kinematics=arm.kinematics(),
            joint_path=geometry.joint_path,
            knot_period=trajectory.knot_period,
            design_path=geometry.design_path,
            dynamic_plant=dynamic_plant,
        ),
    )
    # Last, so that a refused design is one line with no warning before it.
    for model in (arm, simulated_arm):
        model.show_warnings(needs_inertias=scenario.plant == "dynamic")
    return Design(scenario, controller, geometry, simulated_arm, law, _laws.made_in(key), retiming)


def _check_torque_law(scenario, controller):
    """Raises unless a law on the arm's dynamics (command: joint_torque) fits the scenario."""
    for field_name, wrong, why in (
        (
            "controller.command",
            scenario.plant != "dynamic",
            f"joint_torque needs plant: dynamic (a law on the arm's dynamics drives its "
            f"torques), got plant: {scenario.plant}",
        ),
        (
            "controller.max_joint_speed",
            controller.max_joint_speed is not None,
            "must be null with command: joint_torque, which commands no joint velocity "
            "(dynamics.torque_limits bounds its torques)",
        ),
    ):
        if wrong:
            raise RrArmError(f"{field_name}: {why}", field=field_name)


def _retimed(scenario, retiming):
    """The scenario with its path retimed, and its simulation lengthened by the same time."""
    simulation = scenario.simulation
    return dataclasses.replace(
        scenario,
        trajectory=dataclasses.replace(scenario.trajectory, duration=retiming.retimed_duration),
        simulation=dataclasses.replace(
            simulation, duration=round(simulation.duration + retiming.delay, 12)
        ),
    )


def _speed_limit(limit, kinematics):
    """controller.max_joint_speed with urdf resolved to the model's limits, checked per joint."""
    n = kinematics.num_joints
    check_max_joint_speed(limit, num_joints=n)
    if limit != "urdf":
        return limit
    named = list(zip(kinematics.joint_names, kinematics.velocity_limits, strict=True))
    for wanted, bad, what in (
        ("a velocity limit", [name for name, v in named if not v < np.inf], "have none"),
        (
            "a positive velocity limit",
            [f"{name} ({v:g})" for name, v in named if not v > 0.0],
            "would never move",
        ),
    ):
        if bad:
            raise RrArmError(
                f"controller.max_joint_speed: urdf needs {wanted} on every joint of the "
                f"model; {', '.join(bad)} {what}"
            )
    return [float(v) for _, v in named]


def _law_key(controller):
    """What of a ControllerConfig the law depends on: all but how and how often it runs."""
    return repr(
        dataclasses.replace(
            controller, implementation=None, control_period=None, max_joint_speed=None
        )
    )


def make_arm_kinematics(config):
    """The ArmKinematics of an ArmConfig alone, with its home pose checked.

    Raises:
        RrArmError: naming the arm field at fault (see ArmModel.kinematics).
    """
    return make_arm_model(config).kinematics()


def make_joint_path(arm_config, trajectory_config):
    """The nominal joint path of an arm along a TrajectoryConfig's path, checked (kept per process).

    Raises:
        RrArmError: the path is out of reach, or leaves the joint limits or
            the singularity margin.
    """
    return nominal_geometry(arm_config, trajectory_config).joint_path
