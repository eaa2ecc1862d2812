"""The arm with mass: a MultibodyPlant with dynamics, tracked by Drake's InverseDynamicsController.

The TVLQR block commands joint velocities u. Here they are integrated into a
desired joint state [θ_d, θ̇_d] = [∫u, u], which Drake's
InverseDynamicsController tracks with joint torques on a continuous-time
MultibodyPlant of the arm's model (its links' inertias from the model file).
The block's ``ee_position`` input comes from the plant's own joint positions.

The plant is continuous (time_step = 0): the arm has no contact, so a discrete
plant's strengths do not apply, and a continuous one is integrated by the same
error-controlled RK3 as the rest of the loop, with no extra sampling delay in
the inner loop.

This module must not use ``from __future__ import annotations``: the scenario
loader reads DynamicsConfig's field types at run time.
"""

import dataclasses
import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import InverseDynamicsController

from rr_arm.arm import AddArm, check_arm_plant
from rr_arm.errors import RrArmError
from rr_arm.limits import shown

# Gravity along world −z: for the planar arms, which move in the x–y plane,
# it lies along the joint axes and makes no torque. In their plane of motion
# it acts along −y (m/s²).
GRAVITY_ORTHOGONAL = (0.0, 0.0, -9.81)
GRAVITY_IN_PLANE = (0.0, -9.81, 0.0)


@dataclasses.dataclass
class DynamicsConfig:
    # Whether gravity acts along world −y, in the plane of motion of the
    # planar arms; false puts it along world −z (a horizontal planar arm,
    # where it makes no torque; a spatial arm's usual gravity).
    gravity_in_plane: bool = False
    # ω (rad/s) of each joint's error under inverse dynamics: kp = ω², well
    # above the TVLQR loop's 2–12 /s so the joints follow θ_d closely.
    # Allowed range (0, 1000].
    natural_frequency: float = 20.0
    # ζ of each joint's error: kd = 2 ζ ω; 1 is critically damped. Allowed
    # range (0, 10].
    damping_ratio: float = 1.0
    # The largest torque |τ_i| (N·m, or N for a prismatic joint) the plant
    # receives, one per joint, applied by a Drake Saturation on the
    # inverse-dynamics torques; "urdf" takes the model's effort limits.
    # null means none beyond the model's own (Drake's plant clamps its
    # actuation to the model's effort limits in any case).
    torque_limits: list[float] | str | None = None


def check_dynamics_config(config, *, plant_name, num_joints=None):
    """Raises RrArmError naming the dynamics field that is out of range.

    ``plant_name`` is the scenario's plant (torque limits need the dynamic
    one) and ``num_joints`` the arm's number of joints (None: the arm's model
    is not read, and the torque limits' count is not checked).
    """
    for field_name, value, top in (
        ("dynamics.natural_frequency", config.natural_frequency, 1000.0),
        ("dynamics.damping_ratio", config.damping_ratio, 10.0),
    ):
        if not 0.0 < value <= top:
            raise RrArmError(f"{field_name}: must be positive and at most {top:g}, got {value}")
    limits = config.torque_limits
    if limits is None:
        return
    if plant_name != "dynamic":
        raise RrArmError(
            f"dynamics.torque_limits: need plant: dynamic (the kinematic plant has no "
            f"torques), got plant: {plant_name}"
        )
    if isinstance(limits, str):
        if limits != "urdf":
            raise RrArmError(
                f'dynamics.torque_limits: must be null, "urdf" or one limit per joint (N·m), '
                f"got {shown(limits)}"
            )
        return
    if num_joints is not None and len(limits) != num_joints:
        raise RrArmError(
            f"dynamics.torque_limits: must hold one limit per joint ({num_joints}), "
            f"got {len(limits)}"
        )
    for i, value in enumerate(limits):
        if not 0.0 < value < math.inf:
            raise RrArmError(
                f"dynamics.torque_limits[{i}]: must be positive and finite (N·m), got {value}"
            )


def torque_limits(config, plant):
    """The torque limits (one per joint) of a checked DynamicsConfig for ``plant``, or None.

    Raises:
        RrArmError: "urdf" for a model whose joints give no effort limit.
    """
    if config.torque_limits is None:
        return None
    if config.torque_limits != "urdf":
        return np.array(config.torque_limits, dtype=float)
    limits = plant.GetEffortUpperLimits()
    if not np.isfinite(limits).all():
        missing = [i for i, value in enumerate(limits) if not math.isfinite(value)]
        raise RrArmError(
            f"dynamics.torque_limits: urdf needs an effort limit on every joint of the model; "
            f"joints {missing} have none"
        )
    return np.asarray(limits, dtype=float)


def make_arm_plant(*, arm, gravity_in_plane, initial_joint_positions=None):
    """A finalized continuous-time MultibodyPlant of the arm, with dynamics and actuators.

    A model without actuators gets one per joint; a model with some must
    actuate every joint, in the order of the joints.

    Args:
        arm: the arm's ArmModel (rr_arm.arm).
        gravity_in_plane: whether gravity acts along −y rather than −z.
        initial_joint_positions: the plant's default θ, if given.

    Raises:
        RrArmError: the model has a joint without an actuator, or a link
            without mass that leaves its mass matrix singular.
    """
    source = arm.source
    plant = MultibodyPlant(time_step=0.0)
    model = AddArm(plant=plant, source=source, base_frame=arm.config.base_frame)
    if plant.num_actuators() == 0:
        # Before Finalize a joint's place in the positions is unknown; the
        # joints' own order is the file's, which the actuators then follow.
        for index in plant.GetJointIndices(model):
            joint = plant.get_joint(index)
            if joint.num_positions():
                plant.AddJointActuator(f"{joint.name()}_actuator", joint)
    plant.mutable_gravity_field().set_gravity_vector(
        GRAVITY_IN_PLANE if gravity_in_plane else GRAVITY_ORTHOGONAL
    )
    plant.Finalize()
    check_arm_plant(plant, source=source)
    if plant.num_actuated_dofs() != plant.num_velocities() or not np.array_equal(
        plant.MakeActuationMatrix(), np.eye(plant.num_velocities())
    ):
        raise RrArmError(
            f"plant: dynamic needs one actuator per joint of {source.name}, in the joints' "
            f"order; it has {plant.num_actuated_dofs()} for {plant.num_velocities()} joints"
        )
    context = plant.CreateDefaultContext()
    if initial_joint_positions is not None:
        plant.SetDefaultPositions(np.asarray(initial_joint_positions, dtype=float))
        plant.SetPositions(context, np.asarray(initial_joint_positions, dtype=float))
    if np.linalg.eigvalsh(plant.CalcMassMatrix(context)).min() <= 1e-12:
        raise RrArmError(
            f"plant: dynamic needs inertias: the mass matrix of {source.name} is singular "
            f"(a moving link without mass or inertia)"
        )
    return plant


def inverse_dynamics_gains(*, natural_frequency, damping_ratio, num_joints):
    """kp, ki, kd per joint for a joint error that obeys ë + 2ζω ė + ω² e = 0.

    Computed torque cancels the arm's own dynamics, so each joint error is a
    second-order system; ω (rad/s) sets how fast the joints follow θ_d.
    """
    kp = np.full(num_joints, natural_frequency**2)
    kd = np.full(num_joints, 2.0 * damping_ratio * natural_frequency)
    return kp, np.zeros(num_joints), kd


def make_inverse_dynamics_controller(*, model, config):
    """Drake's InverseDynamicsController on a model of the arm (the controller's belief).

    Its inputs are ``estimated_state`` and ``desired_state`` ([θ, θ̇], 2n
    each); its output ``generalized_force`` goes to the plant's actuation
    input.

    Args:
        model: the nominal arm's dynamic MultibodyPlant (make_arm_plant); the
            controller computes with it, and it is in no diagram.
        config: the DynamicsConfig.
    """
    kp, ki, kd = inverse_dynamics_gains(
        natural_frequency=config.natural_frequency,
        damping_ratio=config.damping_ratio,
        num_joints=model.num_velocities(),
    )
    return InverseDynamicsController(model, kp, ki, kd, has_reference_acceleration=False)
