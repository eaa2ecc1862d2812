"""The contract between the arm's driver and the controller: LCM channels, messages and clocks.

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

This module must not use ``from __future__ import annotations``: the scenario
loader reads LcmConfig's field types at run time.
"""

import dataclasses
import math
import re
import socket
import time

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from rr_arm.errors import RrArmError
from rr_arm.limits import shown

# Drake's own default LCM URL (DrakeLcm with no URL): UDP multicast, TTL 0,
# so no packet leaves the machine.
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
# The simulators of both processes step at least this often (s), so that
# LcmInterfaceSystem hands a message on within this long of its arrival,
# and the watchdogs look at the clock this often.
POLL_PERIOD = 1e-3
# Each side publishes this long (s) after it samples (the driver its arm, the
# controller its law): a publish event at the sample time itself would send
# what the sample's update has not yet taken.
PUBLISH_OFFSET = 1e-4
# The bounds of the contract's periods and timeouts (s).
MIN_STATUS_PERIOD = 1e-3
MAX_TIMEOUT = 60.0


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
    # this long (s). Allowed range (0, 60].
    command_timeout: float = 0.2
    # The controller stops commanding and exits when no new status (a new
    # utime) has come for this long (s). Allowed range (0, 60], more than
    # status_period.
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
    if not MIN_STATUS_PERIOD <= config.status_period <= 1.0:
        raise RrArmError(
            f"lcm.status_period: must lie in [{MIN_STATUS_PERIOD:g}, 1] s, "
            f"got {config.status_period!r}"
        )
    for name in ("command_timeout", "status_timeout", "startup_timeout"):
        value = getattr(config, name)
        if not 0.0 < value <= MAX_TIMEOUT:
            raise RrArmError(f"lcm.{name}: must lie in (0, {MAX_TIMEOUT:g}] s, got {value!r}")


def _check_url(url):
    """Raises RrArmError unless ``url`` is memq:// or udpm://GROUP:PORT[?ttl=N], GROUP multicast."""
    bad = (
        f"lcm.url: must be null, memq:// or udpm://GROUP:PORT?ttl=N with GROUP a multicast "
        f"address (224.0.0.0 to 239.255.255.255), PORT in [1, 65535] and N in [0, 255], "
        f"got {shown(url)}"
    )
    if not isinstance(url, str):
        raise RrArmError(bad)
    if url == "memq://":
        return
    match = re.fullmatch(r"udpm://(\d+)\.(\d+)\.(\d+)\.(\d+):(\d+)(?:\?ttl=(\d+))?", url)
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


# What to check when messages over UDP multicast do not arrive.
ROUTE_HINT = (
    "is there a multicast route (ip route get 239.255.76.67; on the loopback: "
    "ip route add 224.0.0.0/4 dev lo)"
)


def lcm_url(config):
    """The URL ``config`` names, or Drake's default."""
    return config.url or DEFAULT_LCM_URL


def make_lcm(config):
    """A DrakeLcm on ``config``'s URL.

    Raises:
        RrArmError: LCM cannot open it (a malformed URL, or no route for
            its multicast group).
    """
    from pydrake.lcm import DrakeLcm

    _check_route(lcm_url(config))
    try:
        return DrakeLcm(lcm_url(config))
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


def wall_clock():
    """The wall clock (s since the Unix epoch), as every message's utime reads it."""
    return time.time()


def to_utime(seconds):
    return int(round(seconds * 1e6))


class WallClock(LeafSystem):
    """Outputs its side's clock on the wall (s since the Unix epoch) on its ``time`` port.

    The simulator's time, anchored to the wall clock when the simulation
    starts: paced in real time, it runs with the wall; when the simulator
    falls behind, the stamps it makes show it. Messages made every period
    are stamped a period apart, so a missing one is a gap.
    """

    def __init__(self):
        super().__init__()
        self._anchor = self.DeclareDiscreteState(1)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclareVectorOutputPort("time", 1, self._calc)

    def _initialize(self, context, state):
        state.set_value(self._anchor, [wall_clock() - context.get_time()])

    def _calc(self, context, output):
        anchor = context.get_discrete_state(self._anchor).value()[0]
        output.SetAtIndex(0, anchor + context.get_time())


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


class StaleLink(LeafSystem):
    """Ends the simulation when a message's time stamp has not changed for ``timeout``.

    Every POLL_PERIOD it compares the stamp on its ``stamp`` input (a
    receiver's time output, in s) with the last it saw; its state holds that
    stamp and the context time it last changed. An update that finds no
    change for longer than ``timeout`` ends the simulation
    (EventStatus.ReachedTermination); ``last_change(context)`` then says
    when the stamp last changed.
    """

    def __init__(self, *, timeout):
        super().__init__()
        self._timeout = timeout
        self._stamp = self.DeclareVectorInputPort("stamp", 1)
        # [last stamp seen, context time it changed]
        self._state = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(POLL_PERIOD, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)

    def get_stamp_input_port(self):
        return self._stamp

    def _initialize(self, context, state):
        state.set_value(self._state, [self._stamp.Eval(context)[0], context.get_time()])

    def _update(self, context, state):
        last, changed = context.get_discrete_state(self._state).value()
        stamp, now = self._stamp.Eval(context)[0], context.get_time()
        if stamp != last:
            state.set_value(self._state, [stamp, now])
        elif now - changed > self._timeout:
            return EventStatus.ReachedTermination(self, "the stamp went stale")
        return EventStatus.Succeeded()

    def last_change(self, context):
        """The context time at which the stamp last changed (s)."""
        return float(context.get_discrete_state(self._state).value()[1])


def status_message(joint_positions, *, utime):
    """An lcmt_iiwa_status of an arm still at ``joint_positions``, made at ``utime`` (µs)."""
    from drake import lcmt_iiwa_status

    n = len(joint_positions)
    message = lcmt_iiwa_status()
    message.utime, message.num_joints = int(utime), n
    message.joint_position_measured = [float(q) for q in joint_positions]
    message.joint_position_commanded = list(message.joint_position_measured)
    for field in (
        "joint_velocity_estimated",
        "joint_position_ipo",
        "joint_torque_measured",
        "joint_torque_commanded",
        "joint_torque_external",
    ):
        setattr(message, field, [0.0] * n)
    return message


def make_subscriber(channel, message_type, lcm):
    """Drake's LcmSubscriberSystem of ``channel``, of C++ messages (for pydrake.manipulation)."""
    from pydrake.systems.lcm import LcmSubscriberSystem

    return LcmSubscriberSystem.Make(channel, message_type, lcm, use_cpp_serializer=True)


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


class CheckedChannel:
    """One channel's messages, passed on only when they fit the arm: its own bus behind a check.

    Drake's IiwaStatusReceiver and IiwaCommandReceiver abort the process on
    a message for another number of joints. This relay hears ``channel`` on
    ``lcm`` and publishes each message that decodes as ``message_type`` and
    is for ``num_joints`` joints on a bus of its own (``self.lcm``, memq://),
    where the receivers' LcmSubscriberSystem (``subscriber()``) listens;
    any other message is refused, counted and named in ``refusal`` (and to
    ``say``: the first, and every thousandth); ``on_message`` hears each
    message passed on, decoded (one decode for both). Its relay is Python:
    hand ``lcm``'s messages on with a PythonLcmInterface, and ``self.lcm``'s
    with Drake's LcmInterfaceSystem.
    """

    def __init__(self, lcm, channel, message_type, *, num_joints, say=None, on_message=None):
        from pydrake.lcm import DrakeLcm

        self.lcm = DrakeLcm("memq://")
        self.channel, self.num_joints = channel, num_joints
        self._type, self._say, self._on_message = message_type, say, on_message
        self.refused, self.refusal = 0, None
        self._last = None
        lcm.Subscribe(channel, self._relay)

    def subscriber(self):
        """The LcmSubscriberSystem of the checked messages (C++ messages)."""
        return make_subscriber(self.channel, self._type, self.lcm)

    def _relay(self, data):
        # Called from LCM's C code: it must not raise.
        try:
            message = self._type.decode(data)
        except Exception:
            return self._refuse(f"a message that is not an {self._type.__name__}")
        n = self.num_joints
        lengths = {len(getattr(message, name)) for name in _JOINT_FIELDS[self._type.__name__]}
        torques = getattr(message, "num_torques", 0)
        if message.num_joints != n or lengths != {n} or torques not in (0, n):
            return self._refuse(f"a message for {message.num_joints} joints; the arm has {n}")
        self._last = data
        self.lcm.Publish(self.channel, data)
        if self._on_message is not None:
            self._on_message(message)

    def pass_on_last(self):
        """Passes the last message passed on once more, for subscribers made since (if any)."""
        if self._last is not None:
            self.lcm.Publish(self.channel, self._last)

    def _refuse(self, what):
        self.refused += 1
        self.refusal = f"{self.channel}: refused {self.refused} message(s), the last {what}"
        # The first, then every thousandth, said at once.
        if self._say is not None and self.refused % 1000 == 1:
            self._say(self.refusal)


# The per-joint fields of each message, which must all hold num_joints values.
_JOINT_FIELDS = {
    "lcmt_iiwa_status": (
        "joint_position_measured",
        "joint_velocity_estimated",
        "joint_position_commanded",
        "joint_position_ipo",
        "joint_torque_measured",
        "joint_torque_commanded",
        "joint_torque_external",
    ),
    "lcmt_iiwa_command": ("joint_position",),
}


def checked_status(lcm, config, *, num_joints, say=None, on_message=None):
    """The status channel behind its check (CheckedChannel), for IiwaStatusReceiver."""
    from drake import lcmt_iiwa_status

    return CheckedChannel(
        lcm,
        config.status_channel,
        lcmt_iiwa_status,
        num_joints=num_joints,
        say=say,
        on_message=on_message,
    )


def check_num_joints(message, num_joints, *, channel):
    """Raises RrArmError when a status message's joint count is not the arm's."""
    if message.num_joints != num_joints or len(message.joint_position_measured) != num_joints:
        raise RrArmError(
            f"lcm.status_channel: {channel} carries {message.num_joints} joints, "
            f"the scenario's arm has {num_joints}"
        )


def wait_for_status(lcm, config, *, num_joints):
    """Waits up to ``config.startup_timeout`` for a status; returns its measured joints.

    Messages that are not statuses are skipped.

    Raises:
        LinkLost: none arrived.
        RrArmError: it is for another number of joints.
    """
    from drake import lcmt_iiwa_status

    received = []

    def on_status(data):
        # Called from LCM's C code: it must not raise. pydrake's subscriptions
        # last as long as the DrakeLcm: take the first only.
        if not received:
            try:
                received.append(lcmt_iiwa_status.decode(data))
            except Exception:
                pass

    lcm.Subscribe(config.status_channel, on_status)
    deadline = time.monotonic() + config.startup_timeout
    while not received and time.monotonic() < deadline:
        lcm.HandleSubscriptions(max(1, min(100, int(1e3 * (deadline - time.monotonic())))))
    if not received:
        raise LinkLost(
            f"no status on {config.status_channel} at {lcm_url(config)} within "
            f"lcm.startup_timeout = {config.startup_timeout:g} s: is the driver running"
            + (f", and {ROUTE_HINT}?" if lcm_url(config).startswith("udpm://") else "?")
        )
    message = received[-1]
    check_num_joints(message, num_joints, channel=config.status_channel)
    return np.array(message.joint_position_measured, dtype=float)


class LinkLost(RrArmError):
    """The other side of the link went quiet: no status within its timeout."""


def quantile_ms(values, q):
    """The q-quantile of ``values`` (s) in ms, or nan for none."""
    values = np.asarray(values, dtype=float)
    return float(1e3 * np.quantile(values, q)) if len(values) else math.nan
