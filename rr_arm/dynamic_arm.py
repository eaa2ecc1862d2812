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
"""

import dataclasses
import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.primitives import Demultiplexer, Saturation

from rr_arm.errors import RrArmError
from rr_arm.kinematics import moving_joints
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


def gravity(config):
    """The gravity vector (m/s²) a DynamicsConfig puts the dynamic arm under."""
    return GRAVITY_IN_PLANE if config.gravity_in_plane else GRAVITY_ORTHOGONAL


def inverse_dynamics_gains(*, natural_frequency, damping_ratio, num_joints):
    """kp, ki, kd per joint for a joint error that obeys ë + 2ζω ė + ω² e = 0.

    Computed torque cancels the arm's own dynamics, so each joint error is a
    second-order system; ω (rad/s) sets how fast the joints follow θ_d.
    """
    kp = np.full(num_joints, natural_frequency**2)
    kd = np.full(num_joints, 2.0 * damping_ratio * natural_frequency)
    return kp, np.zeros(num_joints), kd


def make_inverse_dynamics_controller(*, arm, config):
    """Drake's InverseDynamicsController on a model of the arm (the controller's belief).

    Its inputs are ``estimated_state`` and ``desired_state`` ([θ, θ̇], 2n
    each); its output ``generalized_force`` goes to the plant's actuation
    input.

    Args:
        arm: the nominal arm's ArmModel: the controller computes with a
            dynamic plant of it (ArmModel.dynamic_plant), which is in no
            diagram.
        config: the DynamicsConfig.
    """
    kp, ki, kd = inverse_dynamics_gains(
        natural_frequency=config.natural_frequency,
        damping_ratio=config.damping_ratio,
        num_joints=arm.kinematics().num_joints,
    )
    model = arm.dynamic_plant(gravity=gravity(config))
    return InverseDynamicsController(model, kp, ki, kd, has_reference_acceleration=False)


@dataclasses.dataclass
class DynamicArm:
    """The handles AddDynamicArm returns.

    Attributes:
        plant: the simulated arm's MultibodyPlant.
        inverse_dynamics: the InverseDynamicsController, or None when the
            law commands the torques itself (AddTorqueDrivenArm).
        torque_limit: the Saturation of the torques, or None.
        torque_limits: its limits (one per joint), or None.
        joint_positions: the output port of the arm's θ.
        joint_velocities: the output port of the arm's θ̇.
        torques: the output port of the torques the plant receives.
    """

    plant: MultibodyPlant
    inverse_dynamics: InverseDynamicsController | None
    torque_limit: Saturation | None
    torque_limits: np.ndarray | None
    joint_positions: object
    joint_velocities: object
    torques: object

    def stiffest_damping(self):
        """(rate, joint name, damping, inertia) of the joint whose damping is fastest, or None.

        A joint's viscous damping b (N·m·s/rad) on the inertia it moves, the
        diagonal of the mass matrix at the plant's default positions, decays
        at b / M_ii (1/s): on a light distal link of a real arm (an xArm's
        wrist, say) a mode fast enough that an explicit integrator cannot
        step over it. None without damping.
        """
        plant = self.plant
        context = plant.CreateDefaultContext()
        inertia = np.diag(plant.CalcMassMatrix(context))
        damping = np.zeros(plant.num_velocities())
        for joint in moving_joints(plant):
            start = joint.velocity_start()
            damping[start : start + joint.num_velocities()] = joint.default_damping_vector()
        if not damping.any():
            return None
        rates = damping / inertia
        i = int(np.argmax(rates))
        name = next(
            joint.name()
            for joint in moving_joints(plant)
            if joint.velocity_start() <= i < joint.velocity_start() + joint.num_velocities()
        )
        return float(rates[i]), name, float(damping[i]), float(inertia[i])

    def torque_bounds(self):
        """The largest |τ_i| each joint receives (N·m, or N for a prismatic joint).

        The smaller of ``torque_limits`` and the model's effort limit, which
        Drake's plant clamps its actuation to in any case; inf where neither
        is set.
        """
        return torque_bounds(self.plant, self.torque_limits)


def torque_bounds(plant, limits):
    """The smaller of ``limits`` (one per joint, or None) and ``plant``'s effort limits."""
    bounds = np.asarray(plant.GetEffortUpperLimits(), dtype=float)
    return bounds if limits is None else np.minimum(bounds, limits)


def AddDynamicArm(*, builder, arm, simulated_arm, config, initial_joint_positions, desired):
    """Adds the arm with mass, torque-controlled to follow a desired joint state, to ``builder``.

    Drake's InverseDynamicsController on the nominal ``arm``'s model drives
    a MultibodyPlant of ``simulated_arm`` with torques, through a Saturation
    at ``config.torque_limits`` when set.

    Args:
        builder: a DiagramBuilder.
        arm: the nominal arm's ArmModel.
        simulated_arm: the simulated arm's ArmModel.
        config: the DynamicsConfig.
        initial_joint_positions: where the plant starts (rad or m).
        desired: the output port of the desired state [θ_d, θ̇_d] (2n).

    Returns:
        A DynamicArm.

    Raises:
        RrArmError: a model without the actuators or the inertias the plant
            needs, or torque limits that do not fit it.
    """
    inverse_dynamics = builder.AddNamedSystem(
        "inverse_dynamics_controller", make_inverse_dynamics_controller(arm=arm, config=config)
    )
    driven = AddTorqueDrivenArm(
        builder=builder,
        simulated_arm=simulated_arm,
        config=config,
        initial_joint_positions=initial_joint_positions,
        torques=inverse_dynamics.get_output_port_control(),
    )
    builder.Connect(desired, inverse_dynamics.get_input_port_desired_state())
    builder.Connect(
        driven.plant.get_state_output_port(), inverse_dynamics.get_input_port_estimated_state()
    )
    return dataclasses.replace(driven, inverse_dynamics=inverse_dynamics)


def AddTorqueDrivenArm(*, builder, simulated_arm, config, initial_joint_positions, torques):
    """Adds the arm with mass to ``builder``, its actuation the output port ``torques``.

    For a law that commands the joint torques itself (rr_arm.torque_law): a
    MultibodyPlant of ``simulated_arm``, through a Saturation at
    ``config.torque_limits`` when set, with no inverse-dynamics servo.

    Returns:
        A DynamicArm whose ``inverse_dynamics`` is None.
    """
    plant = builder.AddNamedSystem(
        "arm_plant",
        simulated_arm.dynamic_plant(
            gravity=gravity(config), initial_joint_positions=initial_joint_positions
        ),
    )
    limits = simulated_arm.torque_limits(config.torque_limits, plant)
    n = plant.num_velocities()
    torque_limit = None
    if limits is not None:
        torque_limit = builder.AddNamedSystem("torque_limit", Saturation(-limits, limits))
        builder.Connect(torques, torque_limit.get_input_port())
        torques = torque_limit.get_output_port()
    plant_state = builder.AddNamedSystem("arm_state_split", Demultiplexer([n, n]))
    builder.Connect(torques, plant.get_actuation_input_port())
    builder.Connect(plant.get_state_output_port(), plant_state.get_input_port())
    return DynamicArm(
        plant=plant,
        inverse_dynamics=None,
        torque_limit=torque_limit,
        torque_limits=limits,
        joint_positions=plant_state.get_output_port(0),
        joint_velocities=plant_state.get_output_port(1),
        torques=torques,
    )


def inverse_dynamics_torques(inverse_dynamics, *, estimated, desired, limits=None):
    """The torques Drake's InverseDynamicsController gives for each row of its inputs.

    Evaluated on its own, with its inputs fixed: ``estimated`` the plant's
    states [θ, θ̇] (N×2n) and ``desired`` the desired states [θ_d, θ̇_d]
    (N×2n); clipped to ``limits`` when given. For a run's samples.
    """
    context = inverse_dynamics.CreateDefaultContext()
    estimated_input = inverse_dynamics.get_input_port_estimated_state().FixValue(
        context, estimated[0]
    )
    desired_input = inverse_dynamics.get_input_port_desired_state().FixValue(context, desired[0])
    output = inverse_dynamics.get_output_port_control()
    torques = np.empty((len(estimated), output.size()))
    for i in range(len(estimated)):
        estimated_input.GetMutableData().get_mutable_value().SetFromVector(estimated[i])
        desired_input.GetMutableData().get_mutable_value().SetFromVector(desired[i])
        torques[i] = output.Eval(context)
    return torques if limits is None else np.clip(torques, -limits, limits)
