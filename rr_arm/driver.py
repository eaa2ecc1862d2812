"""The simulated arm as a driver: joint position commands in, joint status out.

``rr-arm driver`` runs the scenario's simulated arm (kinematic or dynamic)
in real time and speaks the contract of rr_arm.lcm_link, as a
position-controlled arm's driver does. Its behaviour, AddRemoteArm, knows
no transport: its input is the newest command's time and joint positions,
its output the status's fields, and AddArmDriver puts it between LCM's
command input and status output (rr_arm.lcm_link):

    [LCM command input] → [faults] → CommandHold → the simulated arm
        → [faults] → [LCM status output]

The arm is rr_arm.simulated_arm's, driven to the held command θ_c and its
rate from Drake's StateInterpolatorWithDiscreteDerivative: the kinematic
arm is an ideal position servo, its joints at θ_c; the dynamic arm's
InverseDynamicsController tracks [θ_c, θ̇_c].

The command input passes on only commands for the arm's joints, finite,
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
"""

import dataclasses
import math
import typing

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, OutputPort

from rr_arm.errors import RrArmError
from rr_arm.lcm_link import (
    AddLcmCommandInput,
    AddLcmStatusOutput,
    CheckedChannel,
    checked_commands,
    lcm_url,
)
from rr_arm.limits import MAX_DRIVER_SECONDS, shown
from rr_arm.link import POLL_PERIOD, WallClock
from rr_arm.simulated_arm import AddSimulatedArm, SimulatedArm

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

    ``random`` is the state of its random generator (a PCG64's, as
    ``numpy.random.default_rng`` makes it), drawn from as messages come.

    Immutable, tuples throughout: Drake copies abstract state at every
    update, and an immutable value is its own copy.
    """

    stamp: float
    in_flight: tuple  # ((delivery time, message), ...)
    delivered: tuple
    random: dict
    taken: int = 0
    dropped: int = 0

    def __deepcopy__(self, memo):
        return self


class FaultyLink(LeafSystem):
    """Passes a stream of stamped messages (vectors) on, dropping, delaying and freezing some.

    .. pydrake_system::

        name: FaultyLink
        input_ports:
        - message
        output_ports:
        - message

    Every ``period`` it looks at its ``message`` input: one whose stamp
    (entry 0) differs from the last is new. A new message is dropped with
    probability ``faults.drop``, else delivered ``faults.latency`` plus
    U(0, ``faults.jitter``) later, at the first look after that (so the
    delay is rounded up to whole periods). Its ``message`` output is the
    newest message delivered so far (by stamp), starting with the input at
    initialization as it is; from ``faults.freeze_at`` for
    ``faults.freeze_duration`` (when ``freezes``) nothing new is delivered.
    Its abstract state holds the messages in flight and its random
    generator's state, seeded at every initialization.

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
        self._input = self.DeclareVectorInputPort("message", size)
        self._link = self.DeclareAbstractState(
            AbstractValue.Make(_Link(math.nan, (), (0.0,) * size, _seeded(seed)))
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
        message = tuple(self._input.Eval(context).tolist())
        state.get_mutable_abstract_state(0).set_value(
            _Link(message[0], (), message, _seeded(self._seed))
        )

    def _update(self, context, state):
        link = context.get_abstract_state(0).get_value()
        stamp, in_flight, delivered, random, taken, dropped = link
        now = context.get_time()
        message = tuple(self._input.Eval(context).tolist())
        if message[0] != stamp:
            stamp, taken = message[0], taken + 1
            generator = np.random.Generator(np.random.PCG64())
            generator.bit_generator.state = random
            if generator.random() < self._faults.drop:
                dropped += 1
            else:
                delay = self._faults.latency + generator.uniform(0.0, self._faults.jitter)
                in_flight = (*in_flight, (now + delay, message))
            random = generator.bit_generator.state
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
            _Link(stamp, in_flight, delivered, random, taken, dropped)
        )

    def counts(self, context):
        """(messages taken in, dropped)."""
        link = context.get_abstract_state(0).get_value()
        return link.taken, link.dropped


def _seeded(seed):
    """The state of ``numpy.random.default_rng(seed)``'s generator."""
    return np.random.default_rng(seed).bit_generator.state


class CommandHold(LeafSystem):
    """The arm's joint position target: the commanded position, or held while commands are stale.

    .. pydrake_system::

        name: CommandHold
        input_ports:
        - position_commanded
        - stamp
        - position_measured
        output_ports:
        - position_target

    Inputs ``position_commanded`` (n) and ``stamp`` (the command's time, 1;
    0 before any command), ``position_measured`` (n). Output
    ``position_target`` (n). Every POLL_PERIOD: a new stamp makes it follow
    the command; no new stamp for ``timeout`` holds the target at the
    measured position then, and so does, at once, a second controller on
    ``commands``, whose conflict lasts until the channel goes quiet. It
    starts held, at ``initial_positions``. ``say(text)`` hears of each
    change; a hold for want of commands names what ``commands`` refused, if
    anything. Its discrete state counts those holds (``holds``).

    Args:
        commands: what hears the command channel, with a ``conflict`` (None
            while one controller is on it) and a ``refusal`` (what it
            refused last, or None), as rr_arm.lcm_link.CheckedChannel has;
            or None.
    """

    def __init__(self, *, num_joints, timeout, initial_positions, say, commands=None):
        super().__init__()
        self._n, self._timeout, self._say = num_joints, timeout, say
        self._commands = commands
        self._commanded = self.DeclareVectorInputPort("position_commanded", num_joints)
        self._stamp = self.DeclareVectorInputPort("stamp", 1)
        self._measured = self.DeclareVectorInputPort("position_measured", num_joints)
        # [last stamp, context time it changed, held (0/1), held for a second
        # controller (0/1), holds for want of commands, held position (n)]
        initial = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, initial_positions]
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

    def get_position_commanded_input_port(self):
        return self._commanded

    def get_stamp_input_port(self):
        return self._stamp

    def get_position_measured_input_port(self):
        return self._measured

    def _output(self, context, output):
        state = context.get_discrete_state(self._state).value()
        if state[2]:
            output.SetFromVector(state[5:])
        else:
            output.SetFromVector(self._commanded.Eval(context))

    def _update(self, context, discrete_state):
        state = context.get_discrete_state(self._state).value().copy()
        stamp, now = self._stamp.Eval(context)[0], context.get_time()
        conflict = None if self._commands is None else self._commands.conflict
        if conflict is not None:
            if not state[3]:
                state[2:4] = 1.0
                state[5:] = self._measured.Eval(context)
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
                state[4] += 1.0
                state[5:] = self._measured.Eval(context)
                refusal = None if self._commands is None else self._commands.refusal
                self._say(
                    f"t = {now:.3f} s: no command for {now - state[1]:.3f} s "
                    f"(lcm.command_timeout {self._timeout:g} s); holding the arm"
                    + (f"; {refusal}" if refusal else "")
                )
        discrete_state.set_value(self._state, state)

    def is_held(self, context):
        return bool(context.get_discrete_state(self._state).value()[2])

    def holds(self, context):
        """How many times it has held the arm for want of commands."""
        return int(context.get_discrete_state(self._state).value()[4])


@dataclasses.dataclass
class RemoteArm:
    """The handles of AddRemoteArm's systems: its parts, and its status's ports.

    Attributes:
        hold: the CommandHold.
        command_link: the FaultyLink of the commands, or None without faults.
        status_link: the FaultyLink of the status, or None without faults.
        arm: the SimulatedArm.
        status_time, joint_position_commanded, joint_position_measured,
        joint_velocity_estimated, joint_torque: the output ports of the
            status as it is sent, one per field of a status message: its
            time (s, the driver's clock on the wall), the command it
            follows, the arm's θ and θ̇, the torques the arm receives (zero
            on the kinematic plant).
    """

    hold: CommandHold
    command_link: FaultyLink | None
    status_link: FaultyLink | None
    arm: SimulatedArm
    status_time: OutputPort
    joint_position_commanded: OutputPort
    joint_position_measured: OutputPort
    joint_velocity_estimated: OutputPort
    joint_torque: OutputPort


def AddRemoteArm(
    *,
    builder,
    design,
    command_time,
    joint_position_commanded,
    command_timeout,
    status_period,
    faults,
    say,
    commands=None,
):
    """Adds the simulated arm as a driver runs it to ``builder``: commands in, status out.

    Whatever carries the messages, the commands (their time and joint
    positions) go through the command faults to a CommandHold, whose target
    drives the design's simulated arm (AddSimulatedArm) through Drake's
    StateInterpolatorWithDiscreteDerivative, and the arm's status, stamped
    with a WallClock, goes out through the status faults (module docstring).

    Args:
        builder: a DiagramBuilder.
        design: the scenario's Design: its simulated arm, plant and start.
        command_time: the output port of the newest command's time (s; 0
            before any).
        joint_position_commanded: the output port of its joint positions (n).
        command_timeout: how long without a new command holds the arm (s).
        status_period: how often the status goes out (s).
        faults: the FaultConfig.
        say: called with each line the driver has to say.
        commands: what hears the command channel, for CommandHold, or None.

    Returns:
        A RemoteArm.
    """
    from pydrake.systems.primitives import (
        ConstantVectorSource,
        Demultiplexer,
        Multiplexer,
        StateInterpolatorWithDiscreteDerivative,
    )

    n = design.simulated_kinematics.num_joints
    command_period = design.controller.control_period or status_period
    received = builder.AddNamedSystem("received_command", Multiplexer([1, n]))
    builder.Connect(command_time, received.get_input_port(0))
    builder.Connect(joint_position_commanded, received.get_input_port(1))
    command_link, delivered = _through_faults(
        builder, "command_link", received.get_output_port(), POLL_PERIOD, faults, faults.seed
    )
    command = builder.AddNamedSystem("command", Demultiplexer([1, n]))
    builder.Connect(delivered, command.get_input_port())
    hold = builder.AddNamedSystem(
        "command_hold",
        CommandHold(
            num_joints=n,
            timeout=command_timeout,
            initial_positions=design.initial_joint_positions,
            say=say,
            commands=commands,
        ),
    )
    builder.Connect(command.get_output_port(0), hold.get_stamp_input_port())
    builder.Connect(command.get_output_port(1), hold.get_position_commanded_input_port())
    interpolator = builder.AddNamedSystem(
        "commanded_state",
        StateInterpolatorWithDiscreteDerivative(n, command_period, suppress_initial_transient=True),
    )
    builder.Connect(hold.get_output_port(), interpolator.get_input_port())
    desired = builder.AddNamedSystem("commanded_state_split", Demultiplexer([n, n]))
    builder.Connect(interpolator.get_output_port(), desired.get_input_port())
    arm = AddSimulatedArm(
        builder=builder,
        design=design,
        joint_positions_desired=hold.get_output_port(),
        joint_velocities_desired=desired.get_output_port(1),
    )
    torques = arm.joint_torques
    if torques is None:
        torques = builder.AddNamedSystem("no_torque", ConstantVectorSource(np.zeros(n)))
        torques = torques.get_output_port()
    builder.Connect(arm.joint_positions, hold.get_position_measured_input_port())

    clock = builder.AddNamedSystem("status_clock", WallClock())
    fields = (clock.get_output_port(), hold.get_output_port(), arm.joint_positions)
    fields += (arm.joint_velocities, torques)
    status = builder.AddNamedSystem("status", Multiplexer([1, n, n, n, n]))
    for index, port in enumerate(fields):
        builder.Connect(port, status.get_input_port(index))
    status_link, delivered = _through_faults(
        builder,
        "status_link",
        status.get_output_port(),
        status_period,
        faults,
        faults.seed + 1,
        True,
    )
    sent = builder.AddNamedSystem("sent_status", Demultiplexer([1, n, n, n, n]))
    builder.Connect(delivered, sent.get_input_port())
    return RemoteArm(hold, command_link, status_link, arm, *map(sent.get_output_port, range(5)))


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


@dataclasses.dataclass
class ArmDriver:
    """The handles of AddArmDriver's systems: the RemoteArm and the command channel's check."""

    remote: RemoteArm
    commands: CheckedChannel


def AddArmDriver(*, builder, design, lcm, lcm_config, faults, say=print):
    """Adds the simulated arm's driver to ``builder``, on ``lcm`` (see the module docstring).

    The RemoteArm (AddRemoteArm) between LCM's command input and status
    output (rr_arm.lcm_link).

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
    arm = design.simulated_kinematics
    commands = checked_commands(
        lcm,
        lcm_config,
        num_joints=arm.num_joints,
        control_period=design.controller.control_period,
        limits=(arm.lower_limits, arm.upper_limits),
        say=say,
    )
    command = AddLcmCommandInput(builder=builder, commands=commands)
    remote = AddRemoteArm(
        builder=builder,
        design=design,
        command_time=command.time,
        joint_position_commanded=command.joint_positions,
        command_timeout=lcm_config.command_timeout,
        status_period=lcm_config.status_period,
        faults=faults,
        say=say,
        commands=commands,
    )
    AddLcmStatusOutput(builder=builder, status=remote, lcm=lcm, lcm_config=lcm_config)
    return ArmDriver(remote, commands)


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
