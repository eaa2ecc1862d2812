"""The systems that evaluate a tracking law: a Python LeafSystem, or Drake's C++ systems.

Both evaluate the same rr_arm.laws.TrackingLaw,
u = u0(t) − K(t) e(x, x0(t)) − k0(t):

- ``TvlqrLaw`` (``implementation: leaf_system``): a custom LeafSystem whose
  output callback runs at every derivative evaluation, its held parts
  switched as discrete events at the knots;
- ``AddCompiledLaw`` (``implementation: compiled``): the same trajectories in
  Drake's C++ systems (TrajectoryAffineSystem gains, TrajectorySources, an
  Adder, and for a pose task the error e as a SymbolicVectorSystem),
  evaluated by time: the held parts switch SWITCH_DELAY/2 after each
  knot, and periodic events end integrator steps at t_k and t_k +
  SWITCH_DELAY, so the integration sees what the LeafSystem's discrete state
  gives (the step [t_k, t_k + δ] between is too short to matter: δ |Δu| ~
  1e-9 rad).

rr_arm.controller.TvlqrController wraps either into the block.
"""

import dataclasses
import math

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, Variable
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import (
    Adder,
    Multiplexer,
    SymbolicVectorSystem,
    TrajectoryAffineSystem,
    TrajectorySource,
)

from rr_arm.errors import SimulationError
from rr_arm.law_parts import constant, held, held_values, is_held, is_zero, scaled
from rr_arm.laws import SWITCH_DELAY


def _finite(x):
    """Whether every entry of a vector is finite (fast for the few entries of a point)."""
    # A sum of finite entries of a point in space cannot overflow.
    return math.isfinite(sum(x.tolist()))


class TvlqrLaw(LeafSystem):
    """The TVLQR block: a TrackingLaw evaluated in Python, u = u0(t) − K(t) e(x, x0(t)) − k0(t).

    .. pydrake_system::

        name: TvlqrLaw
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference

    The gains are the law's: Drake's ``LinearQuadraticRegulator`` at every
    knot, or Drake's finite-horizon LQR (rr_arm.laws). With a switch period
    the index of the knot interval is discrete state: a periodic discrete
    update at the knot times (and an initialization event from the start
    time) switches it, so a switch lands on an integrator step boundary
    rather than inside a step, and the law's held parts take that interval's
    value. As with any Drake discrete update, a logger that publishes at t_k
    itself sees the value held just before the switch. Every other part is
    evaluated at the context's time.

    - ``ee_position``: the tool's measured signal x (rr_arm.task.TaskSpace:
      the tracked positions in m, then a pose task's quaternion).
    - ``joint_velocity_command``: u (rad/s or m/s, one per joint); direct
      feedthrough of ``ee_position``.
    - ``reference``: x0(t), the signal the law drives x towards; not direct
      feedthrough.

    A law on the arm's dynamics (rr_arm.torque_law) names its ports after
    what they carry instead: ``joint_state`` [θ, θ̇] in, and
    ``joint_torque_command`` τ (N·m, or N) out (TrackingLaw.signal_name and
    command_name); the getters return them all the same.

    Args:
        law: the TrackingLaw.
    """

    def __init__(self, *, law):
        super().__init__()
        self.law = law
        m, n = law.task.signal_size, law.num_joints
        self._error = law.task.error_function()
        self._ee_position_input_port = self.DeclareVectorInputPort(law.signal_name, m)
        self._switch_period = law.switch_period
        if self._switch_period is not None:
            self._interval = self.DeclareDiscreteState([0.0])
            self._count = len(law.schedule.times) - 1
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._switch_period, offset_sec=0.0, update=self._Switch
            )
            self.DeclareInitializationDiscreteUpdateEvent(update=self._Switch)
        # Each part as a function of (knot interval, time), or None for zero.
        self._x0, self._u0, self._K, self._k0 = (self._evaluator(part) for _, part in law.parts())
        self._joint_velocity_command_output_port = self.DeclareVectorOutputPort(
            law.command_name,
            n,
            self._CalcJointVelocityCommand,
            prerequisites_of_calc={
                self.input_port_ticket(self._ee_position_input_port.get_index()),
                self.xd_ticket(),
                self.time_ticket(),
            },
        )
        self._reference_output_port = self.DeclareVectorOutputPort(
            "reference",
            m,
            self._CalcReference,
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()},
        )

    def _evaluator(self, part):
        if is_zero(part):
            return None
        if self._switch_period is not None and is_held(part):
            # Ready for the command's arithmetic, one value per knot interval.
            values = [
                np.ascontiguousarray(v[:, 0] if v.shape[1] == 1 else v) for v in held_values(part)
            ]
            return lambda interval, time: values[interval]
        if part.cols() == 1:
            return lambda interval, time: part.value(time)[:, 0]
        return lambda interval, time: part.value(time)

    def get_ee_position_input_port(self):
        return self._ee_position_input_port

    def get_joint_velocity_command_output_port(self):
        return self._joint_velocity_command_output_port

    def get_reference_output_port(self):
        return self._reference_output_port

    def knot_interval(self, context):
        """The index k of the knot interval [t_k, t_{k+1}) held in ``context``, or None."""
        if self._switch_period is None:
            return None
        return int(context.get_discrete_state(self._interval).GetAtIndex(0))

    def _Switch(self, context, discrete_state):
        # The tolerance keeps an event at k·h, which may round to just below
        # k·h / h = k, on interval k.
        k = math.floor(context.get_time() / self._switch_period + 1e-6)
        discrete_state.set_value(self._interval, [float(min(max(k, 0), self._count - 1))])

    def _CalcJointVelocityCommand(self, context, output):
        # Called at every derivative evaluation: kept to the arithmetic.
        x = self._ee_position_input_port.Eval(context)
        if not _finite(x):
            # Drake's error control would shrink its step forever on NaN.
            raise SimulationError(
                f"simulation failed at t = {context.get_time():.6g} s: the "
                f"{self.law.signal_name} input is not finite ({x})"
            )
        k, t = self.knot_interval(context), context.get_time()
        u = -self._K(k, t).dot(self._error(x, self._x0(k, t)))
        if self._u0 is not None:
            u = u + self._u0(k, t)
        if self._k0 is not None:
            u = u - self._k0(k, t)
        output.SetFromVector(u)

    def _CalcReference(self, context, output):
        output.SetFromVector(self._x0(self.knot_interval(context), context.get_time()))


class JointErrorIntegral(LeafSystem):
    """z = ∫(θ − θ̄(t)) dt beside the joint state: a torque law's integral action.

    .. pydrake_system::

        name: JointErrorIntegral
        input_ports:
        - joint_state
        - joint_torque_command
        - joint_torque_applied
        output_ports:
        - joint_state_and_integral

    - ``joint_state``: [θ, θ̇] (2n), the plant's.
    - ``joint_torque_command``: τ, the command the plant is sent (n).
    - ``joint_torque_applied``: the torque the plant received (n): the
      command within the torque limits (the plant's net actuation).
    - ``joint_state_and_integral``: [θ, θ̇, z] (3n), the law's measured
      signal; direct feedthrough of ``joint_state`` only.

    ż = θ − θ̄(t), from z(0) = 0, except while a torque limit binds (the
    applied torque differs from the command): then ż = 0, so that the
    integral does not wind up against a limit it cannot push through. With
    a ``time_period`` T (a sampled controller's, as Drake's LinearSystem
    takes one) z is discrete state instead, the sum z_{n+1} = z_n +
    T (θ(t_n) − θ̄(t_n)) at each t_n = n T, skipped likewise. Its ports are
    reached by name (GetInputPort, GetOutputPort).

    Args:
        joint_path: θ̄(t), n×1, the first n rows of the law's x0.
        time_period: T (s), or None for a continuous integral.
    """

    def __init__(self, *, joint_path, time_period=None):
        super().__init__()
        n = joint_path.rows()
        self._joint_path = joint_path
        self._n = n
        self._joint_state = self.DeclareVectorInputPort("joint_state", 2 * n)
        self._command = self.DeclareVectorInputPort("joint_torque_command", n)
        self._applied = self.DeclareVectorInputPort("joint_torque_applied", n)
        self._time_period = time_period
        if time_period is None:
            self.DeclareContinuousState(n)
            state_ticket = self.xc_ticket()
        else:
            self._sum = self.DeclareDiscreteState(n)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=time_period, offset_sec=0.0, update=self._Add
            )
            state_ticket = self.xd_ticket()
        self.DeclareVectorOutputPort(
            "joint_state_and_integral",
            3 * n,
            self._CalcOutput,
            prerequisites_of_calc={
                self.input_port_ticket(self._joint_state.get_index()),
                state_ticket,
            },
        )

    def _integral(self, context):
        if self._time_period is None:
            return context.get_continuous_state_vector().CopyToVector()
        return context.get_discrete_state(self._sum).CopyToVector()

    def _CalcOutput(self, context, output):
        state = self._joint_state.Eval(context)
        output.SetFromVector(np.concatenate([state, self._integral(context)]))

    def _error(self, context):
        """θ − θ̄(t) now, or zero while the applied torque is not the command."""
        command, applied = self._command.Eval(context), self._applied.Eval(context)
        if np.any(np.abs(command - applied) > 1e-9 * (1.0 + np.abs(command))):
            return np.zeros(self._n)
        positions = self._joint_state.Eval(context)[: self._n]
        return positions - self._joint_path.value(context.get_time())[:, 0]

    def DoCalcTimeDerivatives(self, context, derivatives):
        if self._time_period is None:
            derivatives.get_mutable_vector().SetFromVector(self._error(context))

    def _Add(self, context, discrete_state):
        total = self._integral(context) + self._time_period * self._error(context)
        discrete_state.set_value(self._sum, total)


def _gain(D, y0=None):
    """The arguments of Drake's TrajectoryAffineSystem with no state: y = D(t) u + y0(t), in C++."""
    rows, cols = D.rows(), D.cols()
    return (
        constant(np.zeros((0, 0))),
        constant(np.zeros((0, cols))),
        constant(np.zeros((0, 1))),
        constant(np.zeros((rows, 0))),
        D,
        constant(np.zeros((rows, 1))) if y0 is None else y0,
    )


def _held_product(K, x0):
    """K(t) x0(t) for two held trajectories on the same breaks, held; None if they differ."""
    if list(K.get_segment_times()) != list(x0.get_segment_times()):
        return None
    values = held_values(K) @ held_values(x0)
    return held(K.get_segment_times(), [*values, values[-1]])


@dataclasses.dataclass(frozen=True)
class _CompiledTerms:
    """A law's trajectories as its C++ systems take them: u = D(t) x + Σ D_i(t) s_i(t) + Σ c_j(t).

    Attributes:
        feedback: the TrajectoryAffineSystem arguments of D(t) = −K(t), n×m,
            whose offset is the first of the c_j.
        signals: (s_i(t), the TrajectoryAffineSystem arguments of D_i(t))
            pairs: x0(t) and K(t), unless both are held.
        offsets: the other c_j(t) (K(t) x0(t) held, u0(t), −k0(t), those that
            are not zero), each a TrajectorySource.
    """

    feedback: tuple
    signals: list
    offsets: list


def _compiled_terms(law):
    offsets, signals = [], []
    if not law.task.tracks_point_only:
        # The gain acts on the error system's e; x0 is that system's input.
        pass
    elif is_held(law.K) and is_held(law.x0) and _held_product(law.K, law.x0) is not None:
        offsets.append(_held_product(law.K, law.x0))
    else:
        signals.append((law.x0, _gain(law.K)))
    if not is_zero(law.u0):
        offsets.append(law.u0)
    if not is_zero(law.k0):
        offsets.append(scaled(law.k0, -1.0))
    feedback = _gain(scaled(law.K, -1.0), offsets.pop(0) if offsets else None)
    return _CompiledTerms(feedback=feedback, signals=signals, offsets=offsets)


def AddCompiledLaw(*, builder, law, name="law", sampled=False):
    """Adds a TrackingLaw as Drake's C++ systems to ``builder``, evaluated by time.

    u = −K(t) x + K(t) x0(t) + u0(t) − k0(t) for a task that tracks the
    point only (TaskSpace.tracks_point_only), whose error subtracts: −K(t) is a
    time-varying gain (a TrajectoryAffineSystem with no state) on the
    measured x whose offset is the first of the other terms; K(t) x0(t) is
    one held trajectory where both are held on the same knots, else a gain
    on a TrajectorySource of x0; the rest are TrajectorySources, all summed
    by an Adder. For any other task, −K(t) acts
    on e(x, x0(t)) from the TaskError system instead, fed by the measured x
    and a TrajectorySource of x0. They go
    straight into ``builder``, not into a diagram of their own: Drake spends
    time on every system and every level of nesting at every derivative
    evaluation. The law's held parts switch SWITCH_DELAY/2 after each knot,
    and periodic events end integrator steps at t_k and t_k + SWITCH_DELAY;
    or, when ``sampled``, SWITCH_DELAY/2 before each knot
    (TrackingLaw.sampled), for a ZeroOrderHold after it to sample. The
    trajectories are made once per law (TrackingLaw.derived).

    Args:
        builder: a DiagramBuilder.
        law: the TrackingLaw.
        name: the prefix of the systems' names.
        sampled: whether the law's output is sampled (a ZeroOrderHold
            follows it).

    Returns:
        (ee_position input port, command output port, reference output port).
    """
    if law.switch_period is not None and not sampled:
        builder.AddNamedSystem(f"{name}_switch_steps", _SwitchSteps(period=law.switch_period))
    if sampled:
        law = law.sampled()
    elif law.switch_period is not None:
        # Between the step landings at t_k and t_k + SWITCH_DELAY.
        law = law.with_held_parts_moved(0.5 * SWITCH_DELAY)
    terms = law.derived("compiled", _compiled_terms)
    feedback_gain = builder.AddNamedSystem(
        f"{name}_feedback_gain", TrajectoryAffineSystem(*terms.feedback)
    )
    summands = [feedback_gain.get_output_port()]
    for i, (signal, gain_arguments) in enumerate(terms.signals):
        source = builder.AddNamedSystem(f"{name}_signal_{i}", TrajectorySource(signal))
        gain = builder.AddNamedSystem(
            f"{name}_signal_{i}_gain", TrajectoryAffineSystem(*gain_arguments)
        )
        builder.Connect(source.get_output_port(), gain.get_input_port())
        summands.append(gain.get_output_port())
    for j, offset in enumerate(terms.offsets):
        source = builder.AddNamedSystem(f"{name}_offset_{j}", TrajectorySource(offset))
        summands.append(source.get_output_port())
    command = summands[0]
    if len(summands) > 1:
        adder = builder.AddNamedSystem(f"{name}_sum", Adder(len(summands), law.num_joints))
        for i, port in enumerate(summands):
            builder.Connect(port, adder.get_input_port(i))
        command = adder.get_output_port()
    reference = builder.AddNamedSystem(f"{name}_reference", TrajectorySource(law.x0))
    if law.task.tracks_point_only:
        return feedback_gain.get_input_port(), command, reference.get_output_port()
    size = law.task.signal_size
    inputs = builder.AddNamedSystem(f"{name}_error_inputs", Multiplexer([size, size]))
    error = builder.AddNamedSystem(f"{name}_error", TaskError(task=law.task))
    builder.Connect(reference.get_output_port(), inputs.get_input_port(1))
    builder.Connect(inputs.get_output_port(), error.get_input_port())
    builder.Connect(error.get_output_port(), feedback_gain.get_input_port())
    return inputs.get_input_port(0), command, reference.get_output_port()


def TaskError(*, task):
    """A task's error e(x, x0) (rr_arm.task.TaskSpace.error) as a SymbolicVectorSystem, in C++.

    Its input is [x; x0], two signals; its output e, m task coordinates:
    TaskSpace.error_expressions, the same arithmetic as TaskSpace.error (for
    a pose task the positions' differences, then the tracked components of
    the rotation vector of q ⊗ q0*, the log map). It carries one
    continuous state with zero dynamics: Drake 1.51 aborts on a stateless
    SymbolicVectorSystem in a continuous-time diagram.
    """
    x, x0 = MakeVectorVariable(task.signal_size, "x"), MakeVectorVariable(task.signal_size, "x0")
    output = task.error_expressions(x, x0)
    return SymbolicVectorSystem(
        state=[Variable("zero_dynamics")],
        input=np.concatenate([x, x0]),
        dynamics=[Expression(0.0)],
        output=output,
    )


class _SwitchSteps(LeafSystem):
    """Nothing but periodic events at t_k and t_k + SWITCH_DELAY, so that steps end there.

    The events do nothing (a Python call at each, twice per knot); the
    system has no ports and is never evaluated otherwise.
    """

    def __init__(self, *, period):
        super().__init__()
        for offset in (0.0, SWITCH_DELAY):
            self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=offset, publish=_no_op)


def _no_op(context):
    pass
