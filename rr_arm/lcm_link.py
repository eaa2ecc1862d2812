"""The link over LCM: its config, the URL's check, the bus, the messages and their systems.

The driver (rr_arm.driver) publishes the arm's joint status as Drake's
``lcmt_iiwa_status`` every ``status_period`` and follows the joint positions
of ``lcmt_iiwa_command``; the controller (rr_arm.lcm_controller) reads the
status and sends the commands. Both messages carry any ``num_joints``, and
both sides reach them through Drake's own systems: LcmInterfaceSystem,
LcmSubscriberSystem and LcmPublisherSystem, and pydrake.manipulation's
IiwaStatusSender / IiwaStatusReceiver and IiwaCommandReceiver /
IiwaCommandSender, so that the controller can face Drake's iiwa driver as
well. Each message's ``utime`` is the wall clock (µs since the Unix epoch)
when it was made: one clock for both processes on one machine.

Everything LCM is here: the rest of the link (rr_arm.link, the driver's
RemoteArm, the controller's RemoteController) speaks in ports named after
the messages' fields, which the four Add…Input / Add…Output builders join
to the wire. Another transport is a module like this one.
"""

import dataclasses
import math
import re
import socket
import struct
import time
import typing

import numpy as np
from pydrake.systems.framework import LeafSystem, OutputPort

from rr_arm.errors import RrArmError
from rr_arm.limits import check_range, shown
from rr_arm.link import POLL_PERIOD, PUBLISH_OFFSET, LinkLost, OneSender

# Drake's own default LCM URL (DrakeLcm with no URL): UDP multicast, TTL 0,
# so no packet leaves the machine.
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
# The bounds of the contract's periods and timeouts (s).
MIN_STATUS_PERIOD = 1e-3
MAX_TIMEOUT = 60.0
# The kernel receive buffer a udpm:// link asks for (bytes; Linux doubles
# it, up to net.core.rmem_max). Below 256 KiB, LCM prints a warning of
# seven lines when a message larger than the buffer arrives.
RECEIVE_BUFFER_BYTES = 262144


@dataclasses.dataclass
class LcmConfig:
    # The LCM URL both sides use; null means Drake's default,
    # udpm://239.255.76.67:7667?ttl=0 (multicast that stays on the machine).
    # memq:// is a bus within one process.
    url: str | None = None
    # The channel of the driver's lcmt_iiwa_status messages.
    status_channel: str = "IIWA_STATUS"
    # The channel of the controller's lcmt_iiwa_command messages.
    command_channel: str = "IIWA_COMMAND"
    # How often the driver publishes the status (s); Drake's iiwa driver
    # publishes every 5 ms. Allowed range [0.001, 1].
    status_period: float = 0.005
    # The driver holds the arm still when no new command has arrived for
    # this long (s). Allowed range (0, 60], more than the control period.
    # A machine busy with other work delayed a controller's commands by up
    # to 0.15 s (docs/lcm.md): this is three times that, so that such a
    # delay does not hold the arm mid-run.
    command_timeout: float = 0.5
    # The controller stops commanding and exits when no new status (a new
    # utime) has come for this long (s). Allowed range (0, 60], more than
    # status_period. Kept short: until then it commands on the last status.
    status_timeout: float = 0.2
    # How long the controller waits for the driver's first status when it
    # starts (s): a driver started at the same time takes a few seconds to
    # load its arm. Allowed range (0, 60].
    startup_timeout: float = 10.0


def check_lcm_config(config):
    """Raises RrArmError naming the lcm field that is out of range."""
    if config.url is not None:
        _check_url(config.url)
    for name in ("status_channel", "command_channel"):
        channel = getattr(config, name)
        if not isinstance(channel, str) or not re.fullmatch(r"[A-Za-z0-9_./-]{1,63}", channel):
            raise RrArmError(
                f"lcm.{name}: must be 1 to 63 letters, digits or _ . - /, got {shown(channel)}"
            )
    if config.status_channel == config.command_channel:
        raise RrArmError(
            f"lcm.command_channel: must differ from lcm.status_channel, both are "
            f"{shown(config.status_channel)}"
        )
    check_range("lcm.status_period", config.status_period, MIN_STATUS_PERIOD, 1.0, unit="s")
    for name in ("command_timeout", "status_timeout", "startup_timeout"):
        check_range(f"lcm.{name}", getattr(config, name), 0.0, MAX_TIMEOUT, unit="s", low_open=True)


def _check_url(url):
    """Raises RrArmError unless ``url`` is memq:// or udpm://GROUP:PORT[?ttl=N], GROUP multicast.

    Only plain decimal numbers: LCM reads the group with inet_aton and the
    port and TTL with strtol, which take a leading 0 for octal and 0x for
    hex, so that 0224.255.76.67 is the unicast address 148.255.76.67.
    """
    bad = (
        f"lcm.url: must be null, memq:// or udpm://GROUP:PORT?ttl=N with GROUP a multicast "
        f"address (224.0.0.0 to 239.255.255.255) in four decimal parts, PORT in [1, 65535] "
        f"and N in [0, 255], without leading zeros, got {shown(url)}"
    )
    if not isinstance(url, str):
        raise RrArmError(bad)
    if url == "memq://":
        return
    number = r"(0|[1-9]\d{0,4})"
    match = re.fullmatch(
        rf"udpm://{number}\.{number}\.{number}\.{number}:{number}(?:\?ttl={number})?", url
    )
    if match is None:
        raise RrArmError(bad)
    *octets, port, ttl = match.groups()
    if not (
        224 <= int(octets[0]) <= 239
        and all(int(o) <= 255 for o in octets)
        and 1 <= int(port) <= 65535
        and (ttl is None or int(ttl) <= 255)
    ):
        raise RrArmError(bad)


def lcm_url(config):
    """The URL ``config`` names, or Drake's default."""
    return config.url or DEFAULT_LCM_URL


def make_lcm(config):
    """A DrakeLcm on ``config``'s URL.

    Raises:
        RrArmError: LCM cannot open it (a malformed URL, or no route for
            its multicast group).
    """
    from pydrake.lcm import DrakeLcm, DrakeLcmParams

    url = lcm_url(config)
    _check_route(url)
    if url.startswith("udpm://"):
        url += f"{'&' if '?' in url else '?'}recv_buf_size={RECEIVE_BUFFER_BYTES}"
    try:
        return DrakeLcm(DrakeLcmParams(lcm_url=url))
    except RuntimeError as e:
        raise RrArmError(
            f"lcm.url: LCM cannot open {shown(lcm_url(config))} ({' '.join(str(e).split())}); "
            f"a udpm:// URL needs a multicast route, e.g. on the loopback: "
            f"ip route add 224.0.0.0/4 dev lo"
        ) from None


def _check_route(url):
    """Raises RrArmError when the kernel has no route for a udpm:// URL's multicast group.

    Without one LCM opens the URL anyway, prints a warning, and no other
    process hears what this one sends. Connecting a UDP socket looks the
    route up and sends nothing.
    """
    match = re.fullmatch(r"udpm://([\d.]+):(\d+)(?:\?.*)?", url)
    if match is None:
        return
    group, port = match.group(1), int(match.group(2))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect((group, port))
        except OSError as e:
            raise RrArmError(
                f"lcm.url: no route to the multicast group {group} ({e.strerror}), so the "
                f"driver and the controller would not hear each other; route multicast on the "
                f"loopback: sudo ip link set lo multicast on && sudo ip route add 224.0.0.0/4 "
                f"dev lo"
            ) from None


class PythonLcmInterface(LeafSystem):
    """Hands the messages on ``lcm`` to its Python subscribers every POLL_PERIOD.

    Drake's LcmInterfaceSystem handles a bus's subscriptions inside
    ``Simulator.AdvanceTo``, which pydrake runs with the GIL released: a
    subscriber written in Python (``DrakeLcm.Subscribe``, as CheckedChannel
    and the event log are) is then called without it, which Python 3.12 and
    newer do not survive (a segmentation fault at the first message). This
    system handles them from a Python event, holding the GIL. What a
    CheckedChannel passes on to its own bus in that event reaches that
    bus's LcmInterfaceSystem in the same step.
    """

    def __init__(self, lcm):
        super().__init__()
        self._lcm = lcm
        self.DeclarePeriodicPublishEvent(POLL_PERIOD, 0.0, self._handle)

    def _handle(self, context):
        self._lcm.HandleSubscriptions(0)


def status_message(joint_positions, *, utime):
    """An lcmt_iiwa_status of an arm still at ``joint_positions``, made at ``utime`` (µs)."""
    from drake import lcmt_iiwa_status

    n = len(joint_positions)
    message = lcmt_iiwa_status()
    message.utime, message.num_joints = int(utime), n
    for field in (field for field in message.__slots__ if field.startswith("joint_")):
        setattr(message, field, [0.0] * n)
    message.joint_position_measured = [float(q) for q in joint_positions]
    message.joint_position_commanded = list(message.joint_position_measured)
    return message


def make_publisher(channel, message_type, lcm, *, period):
    """Drake's LcmPublisherSystem of ``channel``: C++ messages every ``period``, offset."""
    from pydrake.systems.lcm import LcmPublisherSystem

    return LcmPublisherSystem.Make(
        channel,
        message_type,
        lcm,
        publish_period=period,
        publish_offset=PUBLISH_OFFSET,
        use_cpp_serializer=True,
    )


def command_message(joint_positions, *, utime):
    """An lcmt_iiwa_command to ``joint_positions``, without torques, made at ``utime`` (µs)."""
    from drake import lcmt_iiwa_command

    message = lcmt_iiwa_command()
    message.utime, message.num_joints = int(utime), len(joint_positions)
    message.joint_position = [float(q) for q in joint_positions]
    message.num_torques, message.joint_torque = 0, []
    return message


class CheckedChannel:
    """One channel's messages, passed on only when they fit the arm and come from one sender.

    Drake's IiwaStatusReceiver and IiwaCommandReceiver abort the process on
    a message for another number of joints, and the arm's plant on a
    command that is not finite. This relay hears ``channel`` on ``lcm`` and
    publishes a message on a bus of its own (``self.lcm``, memq://), where
    the receivers' LcmSubscriberSystem (``subscriber()``) listens, only if
    it is a ``message_type`` of the length one for ``num_joints`` joints
    has (checked before it is decoded), every value in it is finite, its
    positions lie within ``limits`` (if any) and its stamp is its sender's
    (OneSender, if any). Any other message is refused, counted and named in
    ``refusal`` (and to ``say``: the first, and every thousandth, but for
    those refused while a second sender is on the channel, which its owner
    says: ``conflict``); ``on_message`` hears each message passed on,
    decoded (one decode for both). Its relay is Python: hand ``lcm``'s
    messages on with a PythonLcmInterface, and ``self.lcm``'s with Drake's
    LcmInterfaceSystem.

    Args:
        limits: (lower, upper) bounds of a command's joint positions, or None.
        sender: the OneSender of the channel's stamps, or None.
    """

    def __init__(
        self,
        lcm,
        channel,
        message_type,
        *,
        num_joints,
        limits=None,
        sender=None,
        say=None,
        on_message=None,
    ):
        from pydrake.lcm import DrakeLcm

        self.lcm = DrakeLcm("memq://")
        self.channel, self.num_joints = channel, num_joints
        self._type, self._say, self._on_message = message_type, say, on_message
        self._limits, self._sender = limits, sender
        self._sizes = _encoded_sizes(message_type, num_joints)
        self.refused, self.refusal = 0, None
        self._last = None
        lcm.Subscribe(channel, self._relay)

    @property
    def conflict(self):
        """What told a second sender on the channel apart, while it is there; or None."""
        return None if self._sender is None else self._sender.conflict

    @property
    def second(self):
        """Who a second sender would be, as ``conflict`` begins ("another driver is on …")."""
        return None if self._sender is None else self._sender.second

    def subscriber(self):
        """Drake's LcmSubscriberSystem of the checked messages (C++ messages, for the receivers)."""
        from pydrake.systems.lcm import LcmSubscriberSystem

        return LcmSubscriberSystem.Make(self.channel, self._type, self.lcm, use_cpp_serializer=True)

    def _relay(self, data):
        # Called from LCM's C code: it must not raise.
        message, why = self._check(data)
        if why is not None:
            return self._refuse(why, said=self.conflict is None)
        self._last = data
        self.lcm.Publish(self.channel, data)
        if self._on_message is not None:
            self._on_message(message)

    def _check(self, data):
        """(the message, None) if ``data`` is passed on, else (None, why not)."""
        message, why = _fitted(data, self._type, self.num_joints, self._sizes)
        if why is not None:
            return None, why
        if self._limits is not None:
            lower, upper = self._limits
            for i, q in enumerate(message.joint_position):
                if not lower[i] <= q <= upper[i]:
                    return None, (
                        f"a command of joint_position[{i}] = {q:.6g}, outside its limits "
                        f"[{lower[i]:.6g}, {upper[i]:.6g}]"
                    )
        if self._sender is not None and not self._sender.hear(message.utime, time.monotonic()):
            return None, f"one while {self._sender.second}"
        return message, None

    def pass_on_last(self):
        """Passes the last message passed on once more, for subscribers made since (if any)."""
        if self._last is not None:
            self.lcm.Publish(self.channel, self._last)

    def _refuse(self, what, *, said):
        self.refused += 1
        self.refusal = f"{self.channel}: refused {self.refused} message(s), the last {what}"
        # The first, then every thousandth, said at once.
        if said and self._say is not None and self.refused % 1000 == 1:
            self._say(self.refusal)


def _fitted(data, message_type, num_joints, sizes):
    """(the message, None) if ``data`` is a ``message_type`` for the arm, else (None, why not).

    The length is checked against ``sizes`` (_encoded_sizes) before anything
    is decoded, and every value of the message decoded must be finite.
    """
    name, n = message_type.__name__, num_joints
    if data[:8] != message_type._get_packed_fingerprint():
        return None, f"a message that is not an {name}"
    joints = struct.unpack_from(">i", data, 16)[0] if len(data) >= 20 else 0
    if joints != n:
        return None, f"a message for {joints} joints; the arm has {n}"
    if len(data) not in sizes:
        shown_sizes = " or ".join(str(size) for size in sorted(sizes))
        return None, f"a message of {len(data)} bytes; one for {n} joints has {shown_sizes}"
    try:
        message = message_type.decode(data)
    except Exception:
        return None, f"a message that is not an {name}"
    if getattr(message, "num_torques", 0) not in (0, n):
        return None, f"a message for {message.num_torques} torques; the arm has {n} joints"
    for field in message.__slots__:
        values = getattr(message, field)
        if isinstance(values, (list, tuple)) and not all(math.isfinite(v) for v in values):
            return None, f"a message whose {field} is not finite"
    return message, None


def _encoded_sizes(message_type, num_joints):
    """The lengths (bytes) an encoded ``message_type`` for ``num_joints`` joints can have."""
    zeros = [0.0] * num_joints
    if message_type.__name__ == "lcmt_iiwa_status":
        return {len(status_message(zeros, utime=0).encode())}
    with_torques = command_message(zeros, utime=0)
    with_torques.num_torques, with_torques.joint_torque = num_joints, zeros
    return {len(command_message(zeros, utime=0).encode()), len(with_torques.encode())}


def checked_status(lcm, config, *, num_joints, say=None, on_message=None):
    """The status channel behind its check (CheckedChannel), for IiwaStatusReceiver."""
    from drake import lcmt_iiwa_status

    sender = OneSender(
        channel=config.status_channel,
        sender="driver",
        message="status",
        period=config.status_period,
        period_name="lcm.status_period",
        quiet=config.status_timeout,
    )
    return CheckedChannel(
        lcm,
        config.status_channel,
        lcmt_iiwa_status,
        num_joints=num_joints,
        sender=sender,
        say=say,
        on_message=on_message,
    )


def checked_commands(lcm, config, *, num_joints, control_period, limits=None, say=None):
    """The command channel behind its check (CheckedChannel), for IiwaCommandReceiver.

    ``control_period``: the controller's (s), or None where it is not known.
    """
    from drake import lcmt_iiwa_command

    sender = OneSender(
        channel=config.command_channel,
        sender="controller",
        message="command",
        period=control_period,
        period_name="controller.control_period",
        quiet=config.command_timeout,
    )
    return CheckedChannel(
        lcm,
        config.command_channel,
        lcmt_iiwa_command,
        num_joints=num_joints,
        limits=limits,
        sender=sender,
        say=say,
    )


class Received(typing.NamedTuple):
    """The output ports of the newest message that an Add…Input received."""

    # Its utime (s).
    time: OutputPort
    # Its joint positions (n): a command's joint_position, a status's
    # joint_position_measured.
    joint_positions: OutputPort


def AddLcmCommandInput(*, builder, commands):
    """Adds the driver's command input: ``commands`` (checked_commands) through IiwaCommandReceiver.

    Returns:
        The Received command.
    """
    from pydrake.manipulation import IiwaCommandReceiver, IiwaControlMode
    from pydrake.systems.lcm import LcmInterfaceSystem

    builder.AddNamedSystem("checked_command_lcm", LcmInterfaceSystem(commands.lcm))
    subscriber = builder.AddNamedSystem("command_subscriber", commands.subscriber())
    receiver = builder.AddNamedSystem(
        "command_receiver", IiwaCommandReceiver(commands.num_joints, IiwaControlMode.kPositionOnly)
    )
    builder.Connect(subscriber.get_output_port(), receiver.get_message_input_port())
    return Received(receiver.get_time_output_port(), receiver.get_commanded_position_output_port())


def AddLcmStatusOutput(*, builder, status, lcm, lcm_config):
    """Adds the driver's status output: IiwaStatusSender, published every status period.

    ``status`` has an output port per field, as rr_arm.driver.RemoteArm names them.
    """
    from drake import lcmt_iiwa_status
    from pydrake.manipulation import IiwaStatusSender
    from pydrake.systems.primitives import ConstantVectorSource

    n = status.joint_position_measured.size()
    sender = builder.AddNamedSystem("status_sender", IiwaStatusSender(n))
    builder.Connect(status.status_time, sender.get_time_measured_input_port())
    builder.Connect(status.joint_position_commanded, sender.get_position_commanded_input_port())
    builder.Connect(status.joint_position_measured, sender.get_position_measured_input_port())
    builder.Connect(status.joint_velocity_estimated, sender.get_velocity_estimated_input_port())
    builder.Connect(status.joint_torque, sender.get_torque_commanded_input_port())
    builder.Connect(status.joint_torque, sender.get_torque_measured_input_port())
    external = builder.AddNamedSystem("no_external_torque", ConstantVectorSource(np.zeros(n)))
    builder.Connect(external.get_output_port(), sender.get_torque_external_input_port())
    period = lcm_config.status_period
    publisher = builder.AddNamedSystem(
        "status_publisher",
        make_publisher(lcm_config.status_channel, lcmt_iiwa_status, lcm, period=period),
    )
    builder.Connect(sender.get_output_port(), publisher.get_input_port())


def AddLcmStatusInput(*, builder, status):
    """Adds the controller's status input: ``status`` (checked_status) through IiwaStatusReceiver.

    Returns:
        The Received status.
    """
    from pydrake.manipulation import IiwaStatusReceiver
    from pydrake.systems.lcm import LcmInterfaceSystem

    builder.AddNamedSystem("checked_status_lcm", LcmInterfaceSystem(status.lcm))
    subscriber = builder.AddNamedSystem("status_subscriber", status.subscriber())
    receiver = builder.AddNamedSystem("status_receiver", IiwaStatusReceiver(status.num_joints))
    builder.Connect(subscriber.get_output_port(), receiver.get_input_port())
    return Received(
        receiver.get_time_measured_output_port(), receiver.get_position_measured_output_port()
    )


def AddLcmCommandOutput(*, builder, command, lcm, lcm_config, period):
    """Adds the controller's command output: IiwaCommandSender, published every ``period``.

    ``command`` has an output port per field, as
    rr_arm.remote_controller.RemoteController names them.
    """
    from drake import lcmt_iiwa_command
    from pydrake.manipulation import IiwaCommandSender, IiwaControlMode

    n = command.joint_position_commanded.size()
    sender = builder.AddNamedSystem(
        "command_sender", IiwaCommandSender(n, IiwaControlMode.kPositionOnly)
    )
    builder.Connect(command.joint_position_commanded, sender.get_position_input_port())
    builder.Connect(command.command_time, sender.get_time_input_port())
    publisher = builder.AddNamedSystem(
        "command_publisher",
        make_publisher(lcm_config.command_channel, lcmt_iiwa_command, lcm, period=period),
    )
    builder.Connect(sender.get_output_port(), publisher.get_input_port())


def wait_for_status(lcm, config, *, kinematics):
    """Waits up to ``config.startup_timeout`` for a status; returns its measured joints.

    Messages that are not statuses are skipped. The status is checked as
    the run will read it: for the arm's joints, every value finite, every
    joint within its limits.

    Args:
        kinematics: the scenario's ArmKinematics: its joints and their limits.

    Raises:
        LinkLost: none arrived.
        RrArmError: it does not fit the scenario's arm.
    """
    from drake import lcmt_iiwa_status

    received = []
    fingerprint = lcmt_iiwa_status._get_packed_fingerprint()

    def on_status(data):
        # Called from LCM's C code: it must not raise. pydrake's subscriptions
        # last as long as the DrakeLcm: take the first only.
        if not received and data[:8] == fingerprint:
            received.append(data)

    lcm.Subscribe(config.status_channel, on_status)
    deadline = time.monotonic() + config.startup_timeout
    while not received and time.monotonic() < deadline:
        lcm.HandleSubscriptions(max(1, min(100, int(1e3 * (deadline - time.monotonic())))))
    if not received:
        raise LinkLost(
            f"no status on {config.status_channel} at {lcm_url(config)} within "
            f"lcm.startup_timeout = {config.startup_timeout:g} s: is the driver running"
            + (
                ", and is there a multicast route (ip route get 239.255.76.67; on the "
                "loopback: ip route add 224.0.0.0/4 dev lo)?"
                if lcm_url(config).startswith("udpm://")
                else "?"
            )
        )
    return _first_joint_positions(received[0], kinematics, channel=config.status_channel)


def _first_joint_positions(data, kinematics, *, channel):
    """The measured joints of the first status, ``data``; raises RrArmError unless they fit."""
    from drake import lcmt_iiwa_status

    first = f"lcm.status_channel: the driver's first status on {channel}"
    sizes = _encoded_sizes(lcmt_iiwa_status, kinematics.num_joints)
    message, why = _fitted(data, lcmt_iiwa_status, kinematics.num_joints, sizes)
    if why is not None:
        raise RrArmError(f"{first} is {why}")
    positions = np.array(message.joint_position_measured, dtype=float)
    joint = kinematics.limits_violation(positions)
    if joint is not None:
        raise RrArmError(
            f"{first} has {kinematics.joint_names[joint]} at {positions[joint]:.6g}, outside "
            f"its limits [{kinematics.lower_limits[joint]:.6g}, "
            f"{kinematics.upper_limits[joint]:.6g}]: is the driver's arm the scenario's?"
        )
    return positions


def quantile_ms(values, q):
    """The q-quantile of ``values`` (s) in ms, or nan for none."""
    values = np.asarray(values, dtype=float)
    return float(1e3 * np.quantile(values, q)) if len(values) else math.nan
