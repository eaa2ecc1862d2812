"""The simulated arm, kinematic or dynamic, behind one set of ports.

The closed loop (rr_arm.closed_loop) and the driver (rr_arm.remote_arm)
both drive it with a desired joint state [θ_d, θ̇_d]: on the kinematic
plant the arm is an ideal servo, its joints at θ_d and moving at θ̇_d; on
the dynamic plant Drake's InverseDynamicsController tracks [θ_d, θ̇_d] with
torques on a MultibodyPlant with mass (rr_arm.dynamic_arm).
"""

import dataclasses

from pydrake.systems.framework import OutputPort
from pydrake.systems.primitives import Multiplexer

from rr_arm.dynamic_arm import AddDynamicArm, DynamicArm, check_dynamics_config


@dataclasses.dataclass
class SimulatedArm:
    """The handles AddSimulatedArm returns.

    Attributes:
        joint_positions: the output port of the arm's θ (rad or m).
        joint_velocities: the output port of its θ̇.
        joint_torques: the output port of the torques the plant receives,
            or None on the kinematic plant, which has none.
        dynamic: the dynamic arm's handles, or None on the kinematic plant.
    """

    joint_positions: OutputPort
    joint_velocities: OutputPort
    joint_torques: OutputPort | None = None
    dynamic: DynamicArm | None = None


def AddSimulatedArm(*, builder, design, joint_positions_desired, joint_velocities_desired):
    """Adds the design's simulated arm (its ``plant``) to ``builder``, driven to [θ_d, θ̇_d].

    Args:
        builder: a DiagramBuilder.
        design: the Design: its plant, its nominal and simulated arms, the
            dynamics and the initial joint positions.
        joint_positions_desired: the output port of θ_d (n).
        joint_velocities_desired: the output port of θ̇_d (n).

    Returns:
        A SimulatedArm.
    """
    scenario = design.scenario
    check_dynamics_config(scenario.dynamics, plant_name=scenario.plant)
    if scenario.plant == "kinematic":
        return SimulatedArm(joint_positions_desired, joint_velocities_desired)
    n = design.simulated_kinematics.num_joints
    desired = builder.AddNamedSystem("desired_joint_state", Multiplexer([n, n]))
    builder.Connect(joint_positions_desired, desired.get_input_port(0))
    builder.Connect(joint_velocities_desired, desired.get_input_port(1))
    dynamic = AddDynamicArm(
        builder=builder,
        arm=design.arm,
        simulated_arm=design.simulated_arm,
        config=scenario.dynamics,
        initial_joint_positions=design.initial_joint_positions,
        desired=desired.get_output_port(),
    )
    return SimulatedArm(
        joint_positions=dynamic.joint_positions,
        joint_velocities=dynamic.joint_velocities,
        joint_torques=dynamic.torques,
        dynamic=dynamic,
    )
