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
nominal geometry (the arm's model, path and joint path: Drake's
InverseKinematics at every millisecond takes seconds on a 3-joint arm) and
the law (51 LQRs, or a Riccati ODE, for each set of weights); sweeps and
comparisons that vary only the simulated arm, the sensor or the simulation
reuse both.
"""

import dataclasses
import time

import numpy as np

from rr_arm.arm import ArmModel, check_arm_config, simulated_arm_config
from rr_arm.caches import Cache
from rr_arm.controller import check_controller_config, resolved_implementation
from rr_arm.dynamic_arm import check_dynamics_config, make_arm_plant, torque_limits
from rr_arm.errors import RrArmError
from rr_arm.kinematics import ArmKinematics
from rr_arm.laws import TrackingLaw, synthesize
from rr_arm.planar_2r import make_arm_model
from rr_arm.scenario import check_scenario
from rr_arm.task import TaskSpace
from rr_arm.trajectory import make_path


@dataclasses.dataclass(frozen=True)
class Design:
    """Everything a scenario's diagram is built from, made once by make_design.

    Attributes:
        scenario: the Scenario it was made from, checked.
        controller: ``scenario.controller`` with its implementation resolved
            (rr_arm.controller.resolved_implementation).
        arm: the nominal arm's ArmModel, whose kinematics design the law.
        kinematics: its ArmKinematics.
        simulated_arm: the simulated arm's ArmModel (``plant_model`` or
            ``plant_link_lengths``; ``arm`` itself without them).
        simulated_kinematics: its ArmKinematics.
        task: the TaskSpace.
        path: p(t), the m×1 PiecewisePolynomial (m).
        joint_path: the nominal joint path θ̄(t) along it.
        law: the TrackingLaw.
        initial_joint_positions: where the simulated arm starts: the home
            pose plus ``initial_joint_offset`` (rad or m).
        dynamic_model: for ``plant: dynamic``, the nominal arm's dynamic
            MultibodyPlant that Drake's InverseDynamicsController computes
            with (in no diagram); None on the kinematic plant.
        torque_limits: the dynamic arm's torque limits (one per joint), or None.
        synthesis_wall_time: the seconds the law's synthesis took (when it
            was first made in this process).
    """

    scenario: object
    controller: object
    arm: ArmModel
    kinematics: ArmKinematics
    simulated_arm: ArmModel
    simulated_kinematics: ArmKinematics
    task: TaskSpace
    path: object
    joint_path: object
    law: TrackingLaw
    initial_joint_positions: np.ndarray
    dynamic_model: object = None
    torque_limits: np.ndarray | None = None
    synthesis_wall_time: float = 0.0

    @property
    def initial_ee_position(self):
        """x(0): the simulated arm's tracked point at the start (m)."""
        return self.simulated_kinematics.forward(self.initial_joint_positions)


# The nominal geometry (ArmModel, path, joint path) and the laws, by content.
_geometries = Cache("nominal_geometry", size=32)
_laws = Cache("laws", size=64)


def make_design(scenario, *, where="single run"):
    """Checks a scenario and makes its Design: the one place its arms, path and law are made.

    Args:
        scenario: a Scenario (rr_arm.load_scenario).
        where: "single run" or "sweep": what ``controller.implementation:
            null`` means (rr_arm.controller.DEFAULT_IMPLEMENTATION).

    Raises:
        RrArmError: naming the field at fault: anything load_scenario
            refuses, a model that does not load or does not fit the other
            fields, a goal or path the arm cannot follow, or gains that
            cannot be used.
    """
    check_scenario(scenario)
    trajectory = scenario.trajectory
    arm, path, joint_path, key = _nominal_geometry(scenario.arm, trajectory)
    kinematics = arm.kinematics()
    n = kinematics.num_joints
    check_controller_config(
        scenario.controller,
        num_task_coordinates=kinematics.num_task_coordinates,
        num_joints=n,
        knot_period=trajectory.knot_period,
    )
    check_dynamics_config(scenario.dynamics, plant_name=scenario.plant, num_joints=n)
    offset = scenario.initial_joint_offset
    if offset is not None and len(offset) != n:
        raise RrArmError(
            f"initial_joint_offset: must hold one offset per joint ({n}), got {len(offset)}"
        )
    simulated_arm = _simulated_arm(scenario, arm)
    simulated_kinematics = simulated_arm.kinematics()
    law, synthesis_wall_time = _laws.get(
        (key, _law_key(scenario.controller)),
        lambda: _timed_synthesis(
            scenario.controller,
            path=path,
            kinematics=kinematics,
            joint_path=joint_path,
            knot_period=trajectory.knot_period,
        ),
    )
    initial = simulated_kinematics.home_joint_positions + (
        0.0 if offset is None else np.asarray(offset, dtype=float)
    )
    dynamic_model = limits = None
    if scenario.plant == "dynamic":
        gravity_in_plane = scenario.dynamics.gravity_in_plane
        dynamic_model = make_arm_plant(arm=arm, gravity_in_plane=gravity_in_plane)
        simulated_plant = dynamic_model
        if simulated_arm is not arm:
            simulated_plant = make_arm_plant(arm=simulated_arm, gravity_in_plane=gravity_in_plane)
        limits = torque_limits(scenario.dynamics, simulated_plant)
    return Design(
        scenario=scenario,
        controller=dataclasses.replace(
            scenario.controller,
            implementation=resolved_implementation(scenario.controller, where=where),
        ),
        arm=arm,
        kinematics=kinematics,
        simulated_arm=simulated_arm,
        simulated_kinematics=simulated_kinematics,
        task=kinematics.task,
        path=path,
        joint_path=joint_path,
        law=law,
        initial_joint_positions=initial,
        dynamic_model=dynamic_model,
        torque_limits=limits,
        synthesis_wall_time=synthesis_wall_time,
    )


def _timed_synthesis(config, **nominal):
    start = time.perf_counter()
    law = synthesize(config, **nominal)
    return law, time.perf_counter() - start


def _nominal_geometry(arm_config, trajectory):
    """The nominal arm's ArmModel, its path and joint path, and the key they are kept by."""
    arm = make_arm_model(arm_config)
    key = (arm.source.digest, repr(arm_config), repr(trajectory))

    def make():
        kinematics = arm.kinematics()
        path = make_path(trajectory, start=kinematics.forward(kinematics.home_joint_positions))
        joint_path = arm.solve_joint_path(
            path=path, trajectory=trajectory, knot_period=trajectory.knot_period
        )
        return arm, path, joint_path

    return (*_geometries.get(key, make), key)


def _law_key(controller):
    """What of a ControllerConfig the law depends on: all but how and how often it runs."""
    return repr(
        dataclasses.replace(
            controller, implementation=None, control_period=None, max_joint_speed=None
        )
    )


def _simulated_arm(scenario, arm):
    """The simulated arm's ArmModel: ``arm`` itself, or another with the same joints."""
    config = simulated_arm_config(
        scenario.arm,
        plant_model=scenario.plant_model,
        plant_link_lengths=scenario.plant_link_lengths,
    )
    if config is scenario.arm:
        return arm
    simulated = make_arm_model(config)
    names = simulated.kinematics().joint_names
    if names != arm.kinematics().joint_names:
        field_name = "plant_model" if scenario.plant_model is not None else "plant_link_lengths"
        expected = list(arm.kinematics().joint_names)
        raise RrArmError(
            f"{field_name}: must have the joints of arm.model {expected}, got {list(names)}"
        )
    return simulated


def make_arm_kinematics(config):
    """The ArmKinematics of an ArmConfig alone, with its home pose checked.

    Raises:
        RrArmError: naming the arm field at fault (see ArmModel.kinematics).
    """
    check_arm_config(config)
    return make_arm_model(config).kinematics()


def make_joint_path(arm_config, trajectory_config):
    """The nominal joint path of an arm along a TrajectoryConfig's path, checked (kept per process).

    Raises:
        RrArmError: the path is out of reach, or leaves the joint limits or
            the singularity margin.
    """
    check_arm_config(arm_config)
    return _nominal_geometry(arm_config, trajectory_config)[2]
