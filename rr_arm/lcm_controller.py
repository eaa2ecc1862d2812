"""The TVLQR block as the controller's side of the LCM link: joint status in, joint positions out.

AddLcmController adds what ``rr-arm control`` runs (rr_arm.lcm_runs) against
whatever driver publishes the status of rr_arm.lcm_link's contract
(``rr-arm driver``, or Drake's iiwa driver for a 7-joint arm):

    [CheckedChannel] → LcmSubscriberSystem(status) → IiwaStatusReceiver → the tool's kinematics
        → the law (sampled every control period) → u → Integrator
        → PeriodEnd → IiwaCommandSender → LcmPublisherSystem(command)

It hears its own command channel too, behind a CheckedChannel of its own
whose messages go nowhere: a second controller's commands there, or a
second driver's statuses on the status channel, end the run as the next
command goes out (OneSenderWatch), since the loop would close through
whichever it heard.

``run_control`` waits for the first status and plans from the joints it
measures: the path starts at the tool's pose there, wherever the arm is (a controller
started away from home, or restarted mid-run, goes from where the arm is to
the goal). Each command is a joint position: the integral of the law's
velocity command up to the next sample, ∫₀^{t_{n+1}} u = θ_c(t_n) + u_n·T,
where the block's command takes the arm by then; it is sent just after
each sample t_n. The controller stops commanding and ends the run when the
newest status has not changed for ``lcm.status_timeout`` (LinkLost).

The run is recorded as ``simulate`` records one (rr_arm.results), one row
per control sample, with the measured tool signal, and beside it when the
status it used was made and received and when the command went out.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from rr_arm.lcm_link import (
    PUBLISH_OFFSET,
    CheckedChannel,
    OneSenderWatch,
    StaleLink,
    WallClock,
    checked_commands,
    checked_status,
    make_publisher,
    wall_clock,
)


class PeriodEnd(LeafSystem):
    """θ_c + u·(t_{n+1} − t): where the held command u takes the joints by the next sample.

    Inputs ``joint_positions`` (the integral of u) and
    ``joint_velocity_command`` (u, held over [t_n, t_{n+1})); output
    ``position`` (n).
    """

    def __init__(self, *, num_joints, period):
        super().__init__()
        self._period = period
        self._q = self.DeclareVectorInputPort("joint_positions", num_joints)
        self._u = self.DeclareVectorInputPort("joint_velocity_command", num_joints)
        self.DeclareVectorOutputPort("position", num_joints, self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        remaining = (math.floor(t / self._period + 1e-9) + 1) * self._period - t
        output.SetFromVector(self._q.Eval(context) + remaining * self._u.Eval(context))


class LinkRecorder(LeafSystem):
    """Records each control sample: what was measured and commanded, and when (wall clock).

    Just after each sample t_n it reads the stamp and joints of the status
    the sample used, the measured tool signal y_n, the reference, the
    command u_n and the joint position sent, and the wall clock; ``rows``
    holds them, from the simulation's initialization on.
    """

    def __init__(self, *, period, num_joints, signal_size):
        super().__init__()
        self.rows = []
        ports = {
            "status_time": 1,
            "measurement": signal_size,
            "reference": signal_size,
            "joint_positions": num_joints,
            "joint_velocity_command": num_joints,
            "position_sent": num_joints,
        }
        self._ports = {
            name: self.DeclareVectorInputPort(name, size) for name, size in ports.items()
        }
        self.DeclarePeriodicPublishEvent(period, PUBLISH_OFFSET, self._record)
        self.DeclareInitializationPublishEvent(lambda context: self.rows.clear())

    def _record(self, context):
        row = {name: np.array(port.Eval(context)) for name, port in self._ports.items()}
        row["time"] = context.get_time() - PUBLISH_OFFSET
        row["send_time"] = wall_clock()
        self.rows.append(row)


@dataclasses.dataclass
class LcmController:
    """The handles of AddLcmController's systems."""

    law: object
    recorder: LinkRecorder
    stale: StaleLink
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
    from drake import lcmt_iiwa_command
    from pydrake.manipulation import IiwaCommandSender, IiwaControlMode, IiwaStatusReceiver
    from pydrake.systems.lcm import LcmInterfaceSystem
    from pydrake.systems.primitives import Demultiplexer, Integrator, Multiplexer, ZeroOrderHold

    from rr_arm.controller import AddTrackingLaw
    from rr_arm.kinematics import AddEndEffectorPosition

    period = design.controller.control_period
    n = design.kinematics.num_joints
    status = status or checked_status(lcm, lcm_config, num_joints=n)
    commands = commands or checked_commands(lcm, lcm_config, num_joints=n, control_period=period)
    watch = builder.AddNamedSystem(
        "sender_watchdog", OneSenderWatch([status, commands], period=period)
    )
    builder.AddNamedSystem("checked_status_lcm", LcmInterfaceSystem(status.lcm))
    subscriber = builder.AddNamedSystem("status_subscriber", status.subscriber())
    receiver = builder.AddNamedSystem("status_receiver", IiwaStatusReceiver(n))
    builder.Connect(subscriber.get_output_port(), receiver.get_input_port())
    measured = receiver.get_position_measured_output_port()
    tool = AddEndEffectorPosition(
        builder=builder, kinematics=design.kinematics, name="arm_kinematics"
    )
    builder.Connect(measured, tool.get_input_port())
    law = AddTrackingLaw(
        builder=builder, law=design.law, config=design.controller, name="tvlqr_controller"
    )
    for port in law.ee_position:
        builder.Connect(tool.get_output_port(), port)
    integrator = builder.AddNamedSystem("command_integrator", Integrator(n))
    integrator.set_default_integral_value(initial_joint_positions)
    builder.Connect(law.joint_velocity_command, integrator.get_input_port())
    ahead = builder.AddNamedSystem("command_position", PeriodEnd(num_joints=n, period=period))
    builder.Connect(integrator.get_output_port(), ahead.GetInputPort("joint_positions"))
    builder.Connect(law.joint_velocity_command, ahead.GetInputPort("joint_velocity_command"))
    clock = builder.AddNamedSystem("command_clock", WallClock())
    sender = builder.AddNamedSystem(
        "command_sender", IiwaCommandSender(n, IiwaControlMode.kPositionOnly)
    )
    builder.Connect(ahead.get_output_port(), sender.get_position_input_port())
    builder.Connect(clock.get_output_port(), sender.get_time_input_port())
    publisher = builder.AddNamedSystem(
        "command_publisher",
        make_publisher(lcm_config.command_channel, lcmt_iiwa_command, lcm, period=period),
    )
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    stale = builder.AddNamedSystem("status_watchdog", StaleLink(timeout=lcm_config.status_timeout))
    builder.Connect(receiver.get_time_measured_output_port(), stale.get_stamp_input_port())
    recorder = builder.AddNamedSystem(
        "recorder",
        LinkRecorder(period=period, num_joints=n, signal_size=design.task.signal_size),
    )
    # The status's stamp and joints as the law's sample took them at t_n
    # (its measurement hold): a status handed on after the sample is the next row's.
    sampled = builder.AddNamedSystem("sampled_status", Multiplexer([1, n]))
    builder.Connect(receiver.get_time_measured_output_port(), sampled.get_input_port(0))
    builder.Connect(measured, sampled.get_input_port(1))
    held = builder.AddNamedSystem("sampled_status_hold", ZeroOrderHold(period, 1 + n))
    builder.Connect(sampled.get_output_port(), held.get_input_port())
    split = builder.AddNamedSystem("sampled_status_split", Demultiplexer([1, n]))
    builder.Connect(held.get_output_port(), split.get_input_port())
    for name, port in (
        ("status_time", split.get_output_port(0)),
        ("measurement", law.measurement),
        ("reference", law.reference),
        ("joint_positions", split.get_output_port(1)),
        ("joint_velocity_command", law.joint_velocity_command),
        ("position_sent", ahead.get_output_port()),
    ):
        builder.Connect(port, recorder.GetInputPort(name))
    return LcmController(law, recorder, stale, status, commands, watch)
