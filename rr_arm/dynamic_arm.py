"""The arm with mass: a MultibodyPlant with dynamics, tracked by Drake's InverseDynamicsController.

The TVLQR block commands joint velocities u. Here they are integrated into a
desired joint state [θ_d, θ̇_d] = [∫u, u], which Drake's
InverseDynamicsController tracks with joint torques on a continuous-time
MultibodyPlant of the same URDF (1 kg uniform-rod links). The block's
``ee_position`` input comes from the plant's own joint angles.

The plant is continuous (time_step = 0): the arm has no contact, so a discrete
plant's strengths do not apply, and a continuous one is integrated by the same
error-controlled RK3 as the rest of the loop, with no extra sampling delay in
the inner loop.
"""

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import InverseDynamicsController

from rr_arm.arm import AddArm

# Gravity when the arm lies in a horizontal plane (along −z, the joint axes):
# it makes no torque. In the plane of motion it acts along −y (m/s²).
GRAVITY_ORTHOGONAL = (0.0, 0.0, -9.81)
GRAVITY_IN_PLANE = (0.0, -9.81, 0.0)


def make_arm_plant(*, link_lengths, gravity_in_plane, initial_joint_positions=None):
    """A finalized continuous-time MultibodyPlant of the arm, with dynamics and actuators.

    Args:
        link_lengths: [L1, L2] (m).
        gravity_in_plane: whether gravity acts in the x–y plane (along −y).
        initial_joint_positions: the plant's default θ (rad), if given.
    """
    plant = MultibodyPlant(time_step=0.0)
    AddArm(plant=plant, link_lengths=link_lengths)
    plant.mutable_gravity_field().set_gravity_vector(
        GRAVITY_IN_PLANE if gravity_in_plane else GRAVITY_ORTHOGONAL
    )
    plant.Finalize()
    if initial_joint_positions is not None:
        plant.SetDefaultPositions(np.asarray(initial_joint_positions, dtype=float))
    return plant


def inverse_dynamics_gains(*, natural_frequency, damping_ratio):
    """kp, ki, kd per joint for a joint error that obeys ë + 2ζω ė + ω² e = 0.

    Computed torque cancels the arm's own dynamics, so each joint error is a
    second-order system; ω (rad/s) sets how fast the joints follow θ_d.
    """
    kp = np.full(2, natural_frequency**2)
    kd = np.full(2, 2.0 * damping_ratio * natural_frequency)
    return kp, np.zeros(2), kd


def make_inverse_dynamics_controller(
    *, model_link_lengths, gravity_in_plane, natural_frequency, damping_ratio
):
    """Drake's InverseDynamicsController on a model of the arm (the controller's belief).

    Its inputs are ``estimated_state`` and ``desired_state`` ([θ, θ̇], 4 each);
    its output ``generalized_force`` goes to the plant's actuation input.
    """
    model = make_arm_plant(link_lengths=model_link_lengths, gravity_in_plane=gravity_in_plane)
    kp, ki, kd = inverse_dynamics_gains(
        natural_frequency=natural_frequency, damping_ratio=damping_ratio
    )
    return InverseDynamicsController(model, kp, ki, kd, has_reference_acceleration=False)
