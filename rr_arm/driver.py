"""The simulated arm as a driver process: joint status out, joint position commands in, over LCM.

``rr-arm driver`` runs the scenario's simulated arm (kinematic or dynamic)
in real time and speaks the contract of rr_arm.lcm_link, as a
position-controlled arm's driver does:

    [CheckedChannel] → LcmSubscriberSystem(command) → IiwaCommandReceiver → [faults] → CommandHold
        → the arm → [faults] → IiwaStatusSender → LcmPublisherSystem(status)

The kinematic arm is an ideal position servo: its joints are at the last
commanded position θ_c, and their rates come from Drake's
StateInterpolatorWithDiscreteDerivative of θ_c. The dynamic arm is the
MultibodyPlant with mass of rr_arm.dynamic_arm, whose
InverseDynamicsController tracks that interpolated state [θ_c, θ̇_c].

The CheckedChannel passes on only commands for the arm's joints, finite,
within its joint limits and from one controller (OneSender); what it
refuses never reaches the arm, so that the arm's status stays finite.
CommandHold holds the arm still (at its position then) when no new command
has arrived for ``lcm.command_timeout``, or at once when a second
controller is on the command channel, and says so; the arm follows the
commands again when they resume (from one controller, once the channel has
been quiet for ``lcm.command_timeout``). Until the first command it holds
the arm where it starts: its home pose plus ``initial_joint_offset``.

Faults, on purpose (FaultConfig, seeded; without any, the FaultyLinks are
left out): a fraction of the commands the driver receives and of the
statuses it sends are dropped, each delivered
after a latency plus a uniform jitter, and the status can freeze for a
while. A dropped or late status is not sent anew: the publisher, which
publishes every status period, sends the last delivered message again,
with its old utime, which a receiver sees as no news (Drake's
IiwaStatusReceiver and rr_arm's controller read only what changed).

This module must not use ``from __future__ import annotations``: the scenario
loader reads FaultConfig's field types at run time.
"""

import dataclasses
import math
import typing

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from rr_arm.errors import RrArmError
from rr_arm.lcm_link import (
    POLL_PERIOD,
    CheckedChannel,
    WallClock,
    checked_commands,
    lcm_url,
    make_publisher,
)
from rr_arm.limits import MAX_DRIVER_SECONDS, shown

# The bounds of the faults' times (s).
MAX_FAULT_SECONDS = 10.0


@dataclasses.dataclass
class FaultConfig:
    # The fraction of messages dropped, each independently: of the commands
    # the driver receives and of the statuses it sends. Allowed range [0, 1).
    drop: float = 0.0
    # Added to every message's delivery (s), commands and statuses alike.
    # Allowed range [0, 10].
    latency: float = 0.0
    # A uniform random delay in [0, jitter] (s) on top of the latency, drawn
    # per message. Allowed range [0, 10].
    jitter: float = 0.0
    # The driver's time (s) at which its status freezes: it sends nothing
    # new for freeze_duration. null means never. Allowed range [0, 86400].
    freeze_at: float | None = None
    # How long the status stays frozen (s). Allowed range (0, 10].
    freeze_duration: float = 1.0
    # The seed of the drops and the jitter, a non-negative integer.
    seed: int = 0


def check_fault_config(config):
    """Raises RrArmError naming the faults field that is out of range."""
    if not 0.0 <= config.drop < 1.0:
        raise RrArmError(f"faults.drop: must lie in [0, 1), got {config.drop!r}")
    for name in ("latency", "jitter"):
        value = getattr(config, name)
        if not 0.0 <= value <= MAX_FAULT_SECONDS:
            raise RrArmError(
                f"faults.{name}: must lie in [0, {MAX_FAULT_SECONDS:g}] s, got {value!r}"
            )
    if config.freeze_at is not None and not 0.0 <= config.freeze_at <= MAX_DRIVER_SECONDS:
        raise RrArmError(
            f"faults.freeze_at: must be null or lie in [0, {MAX_DRIVER_SECONDS:g}] s, "
            f"got {config.freeze_at!r}"
        )
    if not 0.0 < config.freeze_duration <= MAX_FAULT_SECONDS:
        raise RrArmError(
            f"faults.freeze_duration: must lie in (0, {MAX_FAULT_SECONDS:g}] s, "
            f"got {config.freeze_duration!r}"
        )
    if (
        isinstance(config.seed, bool)
        or not isinstance(config.seed, int)
        or not 0 <= config.seed < 2**32
    ):
        raise RrArmError(f"faults.seed: must be an integer in [0, 2^32), got {shown(config.seed)}")


def has_faults(config):
    return (
        config.drop > 0.0
        or config.latency > 0.0
        or config.jitter > 0.0
        or config.freeze_at is not None
    )


class _Link(typing.NamedTuple):
    """A FaultyLink's state: the last stamp taken in, the messages in flight, the one delivered.

    Immutable, tuples throughout: Drake copies abstract state at every
    update, and an immutable value is its own copy.
    """

    stamp: float
    in_flight: tuple  # ((delivery time, message), ...)
    delivered: tuple
    taken: int = 0
    dropped: int = 0

    def __deepcopy__(self, memo):
        return self


class FaultyLink(LeafSystem):
    """Passes a stream of stamped messages (vectors) on, dropping, delaying and freezing some.

    Every ``period`` it looks at its ``message`` input: one whose stamp
    (entry 0) differs from the last is new. A new message is dropped with
    probability ``faults.drop``, else delivered ``faults.latency`` plus
    U(0, ``faults.jitter``) later, at the first look after that (so the
    delay is rounded up to whole periods). Its ``message`` output is the
    newest message delivered so far (by stamp), starting with the input at
    initialization as it is; from ``faults.freeze_at`` for
    ``faults.freeze_duration`` (when ``freezes``) nothing new is delivered.

    Args:
        size: the message's size, its stamp included.
        period: how often it looks (s).
        faults: the FaultConfig.
        seed: its random generator's seed.
        freezes: whether ``faults.freeze_at`` applies to this link.
    """

    def __init__(self, *, size, period, faults, seed, freezes=False):
        super().__init__()
        self._faults, self._freezes, self._seed = faults, freezes, seed
        self._random = np.random.default_rng(seed)
        self._input = self.DeclareVectorInputPort("message", size)
        self._link = self.DeclareAbstractState(
            AbstractValue.Make(_Link(math.nan, (), (0.0,) * size))
        )
        self.DeclareVectorOutputPort(
            "message",
            size,
            self._output,
            prerequisites_of_calc={self.abstract_state_ticket(self._link)},
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    def _output(self, context, output):
        output.SetFromVector(context.get_abstract_state(0).get_value().delivered)

    def _initialize(self, context, state):
        # The same seed, the same faults: from every initialization on.
        self._random = np.random.default_rng(self._seed)
        message = tuple(self._input.Eval(context).tolist())
        state.get_mutable_abstract_state(0).set_value(_Link(message[0], (), message))

    def _update(self, context, state):
        link = context.get_abstract_state(0).get_value()
        stamp, in_flight, delivered, taken, dropped = link
        now = context.get_time()
        message = tuple(self._input.Eval(context).tolist())
        if message[0] != stamp:
            stamp, taken = message[0], taken + 1
            if self._random.random() < self._faults.drop:
                dropped += 1
            else:
                delay = self._faults.latency + self._random.uniform(0.0, self._faults.jitter)
                in_flight = (*in_flight, (now + delay, message))
        faults = self._faults
        frozen = (
            self._freezes
            and faults.freeze_at is not None
            and faults.freeze_at <= now < faults.freeze_at + faults.freeze_duration
        )
        if not frozen and in_flight:
            for due, sent in in_flight:
                if due <= now + 1e-9 and sent[0] > delivered[0]:
                    delivered = sent
            in_flight = tuple((due, sent) for due, sent in in_flight if due > now + 1e-9)
        state.get_mutable_abstract_state(0).set_value(
            _Link(stamp, in_flight, delivered, taken, dropped)
        )

    def counts(self, context):
        """(messages taken in, dropped)."""
        link = context.get_abstract_state(0).get_value()
        return link.taken, link.dropped


class CommandHold(LeafSystem):
    """The arm's joint position target: the commanded position, or held while commands are stale.

    Inputs ``position_commanded`` (n) and ``stamp`` (the command's time, 1;
    0 before any command), ``position_measured`` (n). Output
    ``position_target`` (n). Every POLL_PERIOD: a new stamp makes it follow
    the command; no new stamp for ``timeout`` holds the target at the
    measured position then, and so does, at once, a second controller on
    ``commands`` (a CheckedChannel, whose conflict lasts until the channel
    goes quiet). It starts held, at ``initial_positions``. ``say(text)``
    hears of each change; a hold for want of commands names what
    ``commands`` refused, if anything.
    """

    def __init__(self, *, num_joints, timeout, initial_positions, say, commands=None):
        super().__init__()
        self._n, self._timeout, self._say = num_joints, timeout, say
        self._commands = commands
        self._commanded = self.DeclareVectorInputPort("position_commanded", num_joints)
        self._stamp = self.DeclareVectorInputPort("stamp", 1)
        self._measured = self.DeclareVectorInputPort("position_measured", num_joints)
        # [last stamp, context time it changed, held (0/1), held for a second
        # controller (0/1), held position (n)]
        initial = np.r_[0.0, 0.0, 1.0, 0.0, initial_positions]
        self._state = self.DeclareDiscreteState(initial)
        # The target follows the command at once, the measured position only
        # at an update: no feedthrough from the arm, which it drives.
        self.DeclareVectorOutputPort(
            "position_target",
            num_joints,
            self._output,
            prerequisites_of_calc={
                self.xd_ticket(),
                self.input_port_ticket(self._commanded.get_index()),
            },
        )
        self.DeclarePeriodicDiscreteUpdateEvent(POLL_PERIOD, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.holds = 0

    def get_position_measured_input_port(self):
        return self._measured

    def _initialize(self, context, discrete_state):
        self.holds = 0
        discrete_state.set_value(self._state, context.get_discrete_state(self._state).value())

    def _output(self, context, output):
        state = context.get_discrete_state(self._state).value()
        if state[2]:
            output.SetFromVector(state[4:])
        else:
            output.SetFromVector(self._commanded.Eval(context))

    def _update(self, context, discrete_state):
        state = context.get_discrete_state(self._state).value().copy()
        stamp, now = self._stamp.Eval(context)[0], context.get_time()
        conflict = None if self._commands is None else self._commands.conflict
        if conflict is not None:
            if not state[3]:
                state[2:4] = 1.0
                state[4:] = self._measured.Eval(context)
                self._say(
                    f"t = {now:.3f} s: {conflict}; holding the arm and refusing commands until "
                    f"none has come for {self._timeout:g} s"
                )
        elif stamp != state[0] and stamp > 0.0:
            if state[2]:
                self._say(f"t = {now:.3f} s: commands arriving; following them")
            state[:4] = [stamp, now, 0.0, 0.0]
        else:
            state[3] = 0.0
            if not state[2] and now - state[1] > self._timeout:
                state[2] = 1.0
                state[4:] = self._measured.Eval(context)
                self.holds += 1
                refusal = None if self._commands is None else self._commands.refusal
                self._say(
                    f"t = {now:.3f} s: no command for {now - state[1]:.3f} s "
                    f"(lcm.command_timeout {self._timeout:g} s); holding the arm"
                    + (f"; {refusal}" if refusal else "")
                )
        discrete_state.set_value(self._state, state)

    def is_held(self, context):
        return bool(context.get_discrete_state(self._state).value()[2])


@dataclasses.dataclass
class ArmDriver:
    """The handles of AddArmDriver's systems."""

    hold: CommandHold
    commands: CheckedChannel
    command_link: FaultyLink | None
    status_link: FaultyLink | None
    joint_positions: object
    plant: object = None


def AddArmDriver(*, builder, design, lcm, lcm_config, faults, say=print):
    """Adds the simulated arm's driver to ``builder``, on ``lcm`` (see the module docstring).

    Args:
        builder: a DiagramBuilder, to which the caller adds a
            PythonLcmInterface for ``lcm`` (its subscribers are Python).
        design: the scenario's Design: its simulated arm, plant and start.
        lcm: a DrakeLcmInterface.
        lcm_config: the LcmConfig: channels, status period, command timeout.
        faults: the FaultConfig.
        say: called with each line the driver has to say.

    Returns:
        An ArmDriver.
    """
    from drake import lcmt_iiwa_status
    from pydrake.manipulation import IiwaCommandReceiver, IiwaControlMode, IiwaStatusSender
    from pydrake.systems.lcm import LcmInterfaceSystem
    from pydrake.systems.primitives import (
        ConstantVectorSource,
        Demultiplexer,
        Multiplexer,
        StateInterpolatorWithDiscreteDerivative,
    )

    from rr_arm.dynamic_arm import AddDynamicArm, check_dynamics_config

    scenario = design.scenario
    n = design.simulated_kinematics.num_joints
    start = design.initial_joint_positions
    period = lcm_config.status_period
    command_period = design.controller.control_period or period
    arm = design.simulated_kinematics
    commands = checked_commands(
        lcm,
        lcm_config,
        num_joints=n,
        control_period=design.controller.control_period,
        limits=(arm.lower_limits, arm.upper_limits),
        say=say,
    )
    builder.AddNamedSystem("checked_command_lcm", LcmInterfaceSystem(commands.lcm))
    subscriber = builder.AddNamedSystem("command_subscriber", commands.subscriber())
    receiver = builder.AddNamedSystem(
        "command_receiver", IiwaCommandReceiver(n, IiwaControlMode.kPositionOnly)
    )
    builder.Connect(subscriber.get_output_port(), receiver.get_message_input_port())
    received = builder.AddNamedSystem("received_command", Multiplexer([1, n]))
    builder.Connect(receiver.get_time_output_port(), received.get_input_port(0))
    builder.Connect(receiver.get_commanded_position_output_port(), received.get_input_port(1))
    command_link, delivered = _through_faults(
        builder, "command_link", received.get_output_port(), POLL_PERIOD, faults, faults.seed
    )
    command = builder.AddNamedSystem("command", Demultiplexer([1, n]))
    builder.Connect(delivered, command.get_input_port())
    hold = builder.AddNamedSystem(
        "command_hold",
        CommandHold(
            num_joints=n,
            timeout=lcm_config.command_timeout,
            initial_positions=start,
            say=say,
            commands=commands,
        ),
    )
    builder.Connect(command.get_output_port(0), hold.GetInputPort("stamp"))
    builder.Connect(command.get_output_port(1), hold.GetInputPort("position_commanded"))
    interpolator = builder.AddNamedSystem(
        "commanded_state",
        StateInterpolatorWithDiscreteDerivative(n, command_period, suppress_initial_transient=True),
    )
    builder.Connect(hold.get_output_port(), interpolator.get_input_port())
    desired = builder.AddNamedSystem("commanded_state_split", Demultiplexer([n, n]))
    builder.Connect(interpolator.get_output_port(), desired.get_input_port())

    check_dynamics_config(scenario.dynamics, plant_name=scenario.plant)
    zeros = builder.AddNamedSystem("no_torque", ConstantVectorSource(np.zeros(n)))
    torques = zeros.get_output_port()
    plant = None
    if scenario.plant == "kinematic":
        joint_positions, joint_velocities = hold.get_output_port(), desired.get_output_port(1)
    else:
        dynamic = AddDynamicArm(
            builder=builder,
            arm=design.arm,
            simulated_arm=design.simulated_arm,
            config=scenario.dynamics,
            initial_joint_positions=start,
            desired=interpolator.get_output_port(),
        )
        plant = dynamic.plant
        state = builder.AddNamedSystem("arm_state", Demultiplexer([n, n]))
        builder.Connect(dynamic.plant.get_state_output_port(), state.get_input_port())
        joint_positions, joint_velocities = dynamic.joint_positions, state.get_output_port(1)
        torques = dynamic.torques
    builder.Connect(joint_positions, hold.get_position_measured_input_port())

    clock = builder.AddNamedSystem("status_clock", WallClock())
    status = builder.AddNamedSystem("status", Multiplexer([1, n, n, n, n]))
    for index, port in enumerate(
        (
            clock.get_output_port(),
            hold.get_output_port(),
            joint_positions,
            joint_velocities,
            torques,
        )
    ):
        builder.Connect(port, status.get_input_port(index))
    status_link, delivered = _through_faults(
        builder, "status_link", status.get_output_port(), period, faults, faults.seed + 1, True
    )
    sent = builder.AddNamedSystem("sent_status", Demultiplexer([1, n, n, n, n]))
    builder.Connect(delivered, sent.get_input_port())
    sender = builder.AddNamedSystem("status_sender", IiwaStatusSender(n))
    builder.Connect(sent.get_output_port(0), sender.get_time_measured_input_port())
    builder.Connect(sent.get_output_port(1), sender.get_position_commanded_input_port())
    builder.Connect(sent.get_output_port(2), sender.get_position_measured_input_port())
    builder.Connect(sent.get_output_port(3), sender.get_velocity_estimated_input_port())
    builder.Connect(sent.get_output_port(4), sender.get_torque_commanded_input_port())
    builder.Connect(sent.get_output_port(4), sender.get_torque_measured_input_port())
    builder.Connect(zeros.get_output_port(), sender.get_torque_external_input_port())
    publisher = builder.AddNamedSystem(
        "status_publisher",
        make_publisher(lcm_config.status_channel, lcmt_iiwa_status, lcm, period=period),
    )
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    return ArmDriver(hold, commands, command_link, status_link, joint_positions, plant)


def _through_faults(builder, name, port, period, faults, seed, freezes=False):
    """``port``'s messages through a FaultyLink named ``name``; none without faults.

    Returns:
        (the FaultyLink or None, the output port of what is delivered).
    """
    if not has_faults(faults):
        return None, port
    link = builder.AddNamedSystem(
        name,
        FaultyLink(size=port.size(), period=period, faults=faults, seed=seed, freezes=freezes),
    )
    builder.Connect(port, link.get_input_port())
    return link, link.get_output_port()


def describe(design, lcm_config, faults):
    """The driver's first line: what it simulates, and where it talks."""
    scenario = design.scenario
    text = (
        f"driver: the {scenario.plant} arm ({len(design.simulated_kinematics.joint_names)} joints) "
        f"at {lcm_url(lcm_config)}: status on {lcm_config.status_channel} every "
        f"{1e3 * lcm_config.status_period:g} ms, commands on {lcm_config.command_channel}"
    )
    if has_faults(faults):
        parts = [
            f"drop {faults.drop:g}" if faults.drop else "",
            f"latency {1e3 * faults.latency:g} ms" if faults.latency else "",
            f"jitter {1e3 * faults.jitter:g} ms" if faults.jitter else "",
            f"status frozen at {faults.freeze_at:g} s for {faults.freeze_duration:g} s"
            if faults.freeze_at is not None
            else "",
        ]
        text += f"; faults: {', '.join(p for p in parts if p)}"
    return text
