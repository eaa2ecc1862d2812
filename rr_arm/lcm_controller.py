"""The TVLQR block as the controller's side of the LCM link: joint status in, joint positions out.

AddLcmController adds what ``rr-arm control`` runs (rr_arm.lcm_runs) against
whatever driver publishes the status of rr_arm.lcm_link's contract
(``rr-arm driver``, or Drake's iiwa driver for a 7-joint arm): the
controller's behaviour (rr_arm.remote_controller) between LCM's status
input and command output,

    [LCM status input] → RemoteController → [LCM command output]

It hears its own command channel too, behind a CheckedChannel of its own
whose messages go nowhere: a second controller's commands there, or a
second driver's statuses on the status channel, end the run as the next
command goes out (OneSenderWatch), since the loop would close through
whichever it heard.

``run_control`` waits for the first status and plans from the joints it
measures: the path starts at the tool's pose there, wherever the arm is (a
controller started away from home, or restarted mid-run, goes from where
the arm is to the goal). The controller stops commanding and ends the run
when the newest status has not changed for ``lcm.status_timeout``
(LinkLost).
"""

import dataclasses

from rr_arm.lcm_link import (
    AddLcmCommandOutput,
    AddLcmStatusInput,
    CheckedChannel,
    checked_commands,
    checked_status,
)
from rr_arm.link import OneSenderWatch
from rr_arm.remote_controller import AddRemoteController, RemoteController


@dataclasses.dataclass
class LcmController:
    """The handles of AddLcmController's systems."""

    remote: RemoteController
    status: CheckedChannel
    commands: CheckedChannel
    watch: OneSenderWatch


def AddLcmController(
    *, builder, design, lcm, lcm_config, initial_joint_positions, status=None, commands=None
):
    """Adds the controller's side of the contract to ``builder``, on ``lcm`` (module docstring).

    Args:
        builder: a DiagramBuilder, to which the caller adds a
            PythonLcmInterface for ``lcm`` (its subscribers are Python).
        design: the Design to run, planned from ``initial_joint_positions``;
            its controller must have a control period.
        lcm: a DrakeLcmInterface.
        lcm_config: the LcmConfig.
        initial_joint_positions: the measured joints the run starts from.
        status: the status channel behind its check
            (rr_arm.lcm_link.checked_status), made before the first status
            arrived so that the run starts with it; None makes one.
        commands: the command channel behind its check
            (rr_arm.lcm_link.checked_commands), heard for a second
            controller; None makes one.

    Returns:
        An LcmController.
    """
    period = design.controller.control_period
    n = design.kinematics.num_joints
    status = status or checked_status(lcm, lcm_config, num_joints=n)
    commands = commands or checked_commands(lcm, lcm_config, num_joints=n, control_period=period)
    watch = builder.AddNamedSystem(
        "sender_watchdog", OneSenderWatch([status, commands], period=period)
    )
    received = AddLcmStatusInput(builder=builder, status=status)
    remote = AddRemoteController(
        builder=builder,
        design=design,
        initial_joint_positions=initial_joint_positions,
        status_timeout=lcm_config.status_timeout,
        status_time=received.time,
        joint_position_measured=received.joint_positions,
    )
    AddLcmCommandOutput(
        builder=builder, command=remote, lcm=lcm, lcm_config=lcm_config, period=period
    )
    return LcmController(remote, status, commands, watch)
