"""Which ArmModel an ArmConfig names, and the nominal geometry of an arm along its path.

``make_arm_model`` is the one place that tells the shipped 2R
(rr_arm.planar_2r.Planar2R, which knows its inverse in closed form) from any
other model file (rr_arm.arm.ArmModel). ``nominal_geometry`` makes an arm's
model, its path and its nominal joint path, and keeps them per process by
content (the model file's hash and the config values): solving and
checking the joint path every millisecond takes a tenth of a second to
half a second on a 3- to 7-joint arm.
"""

import dataclasses

from pydrake.trajectories import PiecewisePolynomial

from rr_arm.arm import RR_ARM_MODEL, ArmModel, check_arm_config
from rr_arm.caches import Cache
from rr_arm.planar_2r import Planar2R
from rr_arm.trajectory import check_trajectory_config, make_task_path

_geometries = Cache("nominal_geometry", size=32)


def arm_model_class(config):
    """The class of ArmModel that ``config`` names, without reading its model."""
    return Planar2R if config.model == RR_ARM_MODEL else ArmModel


def make_arm_model(config):
    """The ArmModel of an ArmConfig: the shipped 2R's Planar2R, or any model file's ArmModel.

    Raises:
        RrArmError: a field of ``config`` out of range, or a model file that
            cannot be found or read.
    """
    model_class = arm_model_class(config)
    # Any arm's ranges first, then what the arm's model takes of them.
    check_arm_config(config)
    model_class.check_config(config)
    return model_class(config)


@dataclasses.dataclass(frozen=True)
class NominalGeometry:
    """An arm along its path: what a law is designed from, made once per content.

    Attributes:
        arm: the arm's ArmModel.
        path: the tool's reference signal (rr_arm.task.TaskSpace), a
            PiecewisePolynomial from the home pose's: p(t) (m) for a
            position task, with the quaternion for a pose task.
        design_path: ξ(t), m×1, whose rate is the task velocity (the path
            itself for a position task; rr_arm.trajectory.make_task_path).
        joint_path: the nominal joint path θ̄(t) along it.
        key: what it is kept by: the model's hash and the configs' values.
    """

    arm: ArmModel
    path: PiecewisePolynomial
    design_path: PiecewisePolynomial
    joint_path: object
    key: tuple


def nominal_geometry(arm_config, trajectory):
    """An arm's NominalGeometry along a TrajectoryConfig's path, kept per process.

    Raises:
        RrArmError: a field of the configs out of range, a model that does
            not load, or a path the arm cannot follow (see
            ArmModel.solve_joint_path).
    """
    arm = make_arm_model(arm_config)
    # A model's content and the configs' values identify what follows from them.
    key = (arm.source.digest, repr(arm_config), repr(trajectory))

    def make():
        kinematics = arm.kinematics()
        check_trajectory_config(trajectory, task=kinematics.task)
        path, design_path = make_task_path(
            trajectory,
            task=kinematics.task,
            start=kinematics.forward(kinematics.home_joint_positions),
        )
        joint_path = arm.solve_joint_path(path=path, trajectory=trajectory, design_path=design_path)
        return NominalGeometry(arm, path, design_path, joint_path, key)

    return _geometries.get(key, make)
