"""The TVLQR controller: its config, one LeafSystem per control law, and the block around them.

The laws, each a small system built from gains made once (rr_arm.gains):

- ``HeldKnotLaw``, the report's: over [t_k, t_{k+1}) it holds the next knot's
  point x̄_{k+1} = p(t_{k+1}) and its LQR gain K_{k+1}, and commands
  u = −K_{k+1} (x − x̄_{k+1});
- ``PathLaw``: the same held gains, tracking the path itself,
  u = u_ff(t) − K_{k+1} (x − p(t)), with u_ff the nominal joint velocity or 0;
- ``FiniteHorizonLaw``: Drake's finite-horizon LQR,
  u = u0(t) − K(t) (x − x0(t)) − k0(t), x0 = p.

``LAWS`` says which law each valid (reference, feedforward, synthesis)
combination of ControllerConfig is, and is the one place that says so.
``TvlqrController`` is the Diagram a user adds: the law, and Drake's
Saturation when joint speeds are limited.

Naming, across rr_arm: ``Add…`` adds to a DiagramBuilder and returns what it
added; ``Make…`` returns a new system or diagram; plain snake_case names are
functions on data (gains, paths, results).

This module must not use ``from __future__ import annotations``: the scenario
loader reads ControllerConfig's field types at run time.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Adder,
    Saturation,
    TrajectoryAffineSystem,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.caches import Cache
from rr_arm.errors import RrArmError, SimulationError
from rr_arm.gains import (
    NominalJointVelocity,
    check_design,
    finite_horizon_lqr,
    held_trajectories,
    knot_lqr,
    make_finite_horizon_schedule,
    make_knot_schedule,
)
from rr_arm.limits import (
    MAX_CLOSED_LOOP_RATE,
    MAX_FINITE_HORIZON_RATE,
    MAX_WEIGHT,
    MIN_CLOSED_LOOP_RATE,
    MIN_CONTROL_PERIOD,
    MIN_WEIGHT,
    shown,
)

# What the law drives the tip towards: the held knot (the report), or p(t).
REFERENCES = ("knots", "continuous")
# How the gains are made: Drake's LQR per knot, or Drake's finite-horizon LQR.
SYNTHESES = ("knot_lqr", "finite_horizon")
# How the law is computed: its Python LeafSystem, or Drake's C++ systems
# built from the same gains (see the laws' compiled()).
IMPLEMENTATIONS = ("leaf_system", "compiled")


@dataclasses.dataclass
class ControllerConfig:
    # The m×m state weight (1/m²), m the number of task coordinates; symmetric
    # positive definite. null means I. The report does not give Q; I is our
    # choice.
    Q: list[list[float]] | None = None
    # The n×n command weight (s²/rad²), n the number of joints; symmetric
    # positive definite. null means I.
    R: list[list[float]] | None = None
    # The linear model the gains design for: report, kinematic or discrete
    # (see rr_arm.gains.knot_lqr).
    design_model: str = "report"
    # What the controller tracks: knots (hold the next knot, the report) or
    # continuous (the path p(t) itself).
    reference: str = "knots"
    # Add the nominal joint velocity u_ff(t) = J(θ̄(t))⁺ ṗ(t); needs
    # reference: continuous.
    feedforward: bool = False
    # How the gains are made: knot_lqr (Drake's LQR at every knot, held over
    # each knot interval) or finite_horizon (Drake's finite-horizon LQR along
    # p(t); needs reference: continuous).
    synthesis: str = "knot_lqr"
    # The finite-horizon final cost, m×m symmetric positive semidefinite
    # (1/m²); null means the goal's infinite-horizon cost-to-go.
    Qf: list[list[float]] | None = None
    # The largest joint speed |u_i| the arm accepts (rad/s or m/s), applied by
    # a Drake Saturation block; null means unlimited.
    max_joint_speed: float | None = None
    # How the law is computed: leaf_system (the law's Python LeafSystem) or
    # compiled (the same law from the same gains in Drake's C++ systems, with
    # Python only at knot switches). null means leaf_system for a single run
    # and compiled inside a sweep.
    implementation: str | None = None
    # The controller's sample period T (s): at each t_n = n·T it reads the
    # measurement and sets a command held until t_{n+1}; it must divide
    # trajectory.knot_period. null means the law acts continuously (the
    # report).
    control_period: float | None = None


def _check_matrix(name, matrix, size, what, *, definite):
    try:
        M = np.array(matrix, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise RrArmError(f"{name}: must be a {size}×{size} matrix of numbers") from None
    if M.shape != (size, size):
        raise RrArmError(f"{name}: must be {size}×{size} ({what}), got shape {M.shape}")
    if not np.isfinite(M).all():
        raise RrArmError(f"{name}: must be finite")
    if np.abs(M).max() > MAX_WEIGHT:
        raise RrArmError(
            f"{name}: every entry must lie within ±{MAX_WEIGHT:g}, got {float(np.abs(M).max())!r}"
        )
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(M).max())):
        raise RrArmError(f"{name}: must be symmetric, got {M.tolist()}")
    smallest = np.linalg.eigvalsh(M).min()
    if definite and smallest <= 0.0:
        raise RrArmError(
            f"{name}: must be positive definite (smallest eigenvalue > 0), "
            f"smallest eigenvalue is {smallest:.6g}"
        )
    if definite and smallest < MIN_WEIGHT:
        raise RrArmError(
            f"{name}: its smallest eigenvalue must be at least {MIN_WEIGHT:g} (Drake's Riccati "
            f"solvers give no usable gain below it), got {float(smallest)!r}"
        )
    if not definite and smallest < -1e-12 * max(1.0, np.abs(M).max()):
        raise RrArmError(
            f"{name}: must be positive semidefinite (eigenvalues ≥ 0), "
            f"smallest eigenvalue is {smallest:.6g}"
        )
    return M


def weights(config, *, num_task_coordinates, num_joints):
    """Q (m×m) and R (n×n) of a checked ControllerConfig, as arrays (I where null).

    Each is made symmetric to the last bit (the check allows rounding), as
    Drake's solvers check symmetry with an absolute tolerance.
    """
    Q = np.eye(num_task_coordinates) if config.Q is None else np.array(config.Q, dtype=float)
    R = np.eye(num_joints) if config.R is None else np.array(config.R, dtype=float)
    return 0.5 * (Q + Q.T), 0.5 * (R + R.T)


def check_controller_config(config, *, num_task_coordinates, num_joints, knot_period):
    """Raises RrArmError naming the first controller field that is out of range.

    Q and Qf must be m×m and R n×n for an arm with m task coordinates and n
    joints; the combination of reference, feedforward and synthesis must be
    one of LAWS; a control period must divide ``knot_period``.
    """
    m, n = num_task_coordinates, num_joints
    tracked = f"one row and column per task coordinate, {m} here"
    Q = np.eye(m)
    if config.Q is not None:
        Q = _check_matrix("controller.Q", config.Q, m, tracked, definite=False)
    if config.R is not None:
        _check_matrix(
            "controller.R", config.R, n, f"one row and column per joint, {n} here", definite=True
        )
    if config.Qf is not None:
        _check_matrix("controller.Qf", config.Qf, m, tracked, definite=False)
    check_design(Q=Q, design_model=config.design_model)
    check_combination(config)
    if config.implementation is not None and config.implementation not in IMPLEMENTATIONS:
        raise RrArmError(
            f"controller.implementation: must be null or one of {', '.join(IMPLEMENTATIONS)}, "
            f"got {shown(config.implementation)}"
        )
    if config.max_joint_speed is not None and not 0.0 < config.max_joint_speed < math.inf:
        raise RrArmError(
            f"controller.max_joint_speed: must be positive and finite, got {config.max_joint_speed}"
        )
    check_control_period(config.control_period, knot_period=knot_period)


def check_control_period(period, *, knot_period):
    """Raises unless ``period`` is None or at least MIN_CONTROL_PERIOD and divides ``knot_period``.

    Dividing the knot period puts a control sample on every knot, where the
    held gain changes.
    """
    if period is None:
        return
    if isinstance(period, bool) or not isinstance(period, (int, float)):
        raise RrArmError(
            f"controller.control_period: must be null or a number of seconds, got {shown(period)}"
        )
    if not (math.isfinite(period) and period > 0.0):
        raise RrArmError(
            f"controller.control_period: must be null or positive and finite (s), got {period}"
        )
    if period < MIN_CONTROL_PERIOD:
        raise RrArmError(
            f"controller.control_period: must be at least {MIN_CONTROL_PERIOD:g} s, "
            f"got {float(period)!r}"
        )
    count = knot_period / period
    if count < 1.0 - 1e-9 or abs(count - round(count)) > 1e-9 * count:
        raise RrArmError(
            f"controller.control_period: must divide trajectory.knot_period ({knot_period:g} s) "
            f"a whole number of times, got {float(period)!r} s ({count:.12g} per knot period)"
        )


def check_gains(config, *, kinematics, joint_path, duration, knot_period):
    """Raises unless the LQR at the first and last knots gives a usable closed loop.

    Weights far apart (a tiny R, a huge Q) make Drake's Riccati solvers
    return gains of zero, or so high that the integrator cannot follow; the
    closed loop's rates at the first held knot and at the goal must lie in
    [MIN_CLOSED_LOOP_RATE, MAX_CLOSED_LOOP_RATE].
    """
    m, n = kinematics.num_task_coordinates, kinematics.num_joints
    Q, R = weights(config, num_task_coordinates=m, num_joints=n)
    for label, time in (("the first knot", min(knot_period, duration)), ("the goal", duration)):
        J = kinematics.jacobian(joint_path.value(time))
        K, _ = knot_lqr(
            jacobian=J, Q=Q, R=R, design_model=config.design_model, knot_period=knot_period
        )
        rates = np.linalg.eigvals(J @ K).real
        if not np.isfinite(rates).all() or rates.min() < MIN_CLOSED_LOOP_RATE:
            raise RrArmError(
                f"controller.Q/controller.R: the gains at {label} come out degenerate (the "
                f"slowest closed-loop rate is {rates.min():.3g} /s, below "
                f"{MIN_CLOSED_LOOP_RATE:g}); bring Q and R closer in scale"
            )
        if rates.max() > MAX_CLOSED_LOOP_RATE:
            raise RrArmError(
                f"controller.Q/controller.R: the gains at {label} close the loop at "
                f"{rates.max():.3g} /s, faster than {MAX_CLOSED_LOOP_RATE:g} /s, which the "
                f"integrator's smallest step cannot follow; raise R or lower Q"
            )
        if config.synthesis == "finite_horizon" and rates.max() > MAX_FINITE_HORIZON_RATE:
            raise RrArmError(
                f"controller.Q/controller.R: the gains at {label} close the loop at "
                f"{rates.max():.3g} /s; the finite-horizon synthesis allows at most "
                f"{MAX_FINITE_HORIZON_RATE:g} /s (its Riccati equation is as stiff as the "
                f"loop); raise R or lower Q"
            )


def check_combination(config):
    """Raises unless reference, feedforward and synthesis name one of LAWS."""
    if config.reference not in REFERENCES:
        raise RrArmError(
            f"controller.reference: must be one of {', '.join(REFERENCES)}, "
            f"got {shown(config.reference)}"
        )
    if config.synthesis not in SYNTHESES:
        raise RrArmError(
            f"controller.synthesis: must be one of {', '.join(SYNTHESES)}, "
            f"got {shown(config.synthesis)}"
        )
    if not isinstance(config.feedforward, bool):
        raise RrArmError(
            f"controller.feedforward: must be true or false, got {shown(config.feedforward)}"
        )
    if (config.reference, config.feedforward, config.synthesis) in LAWS:
        return
    if config.feedforward:
        raise RrArmError(
            "controller.feedforward: true needs controller.reference: continuous "
            "(a held knot has no nominal velocity to feed forward), got reference: knots"
        )
    raise RrArmError(
        "controller.synthesis: finite_horizon tracks x0(t) = p(t) and needs "
        "controller.reference: continuous, got reference: knots"
    )


# The compiled held-knot laws switch their gains this long after each knot
# time t_k, between two integrator step boundaries at t_k and t_k + δ (s).
SWITCH_DELAY = 1e-9


_held_trajectories = Cache("held_knot_trajectories", size=256)


def _held_knot_trajectory(schedule, name, values, *, switch):
    """_held_knot_values for a schedule's ``values`` of one kind (``name``), kept per process."""
    # The schedule is kept with its entry, so its id cannot be reused.
    entry = _held_trajectories.get(
        (id(schedule), name, switch),
        lambda: (schedule, _held_knot_values(schedule, values, switch=switch)),
    )
    return entry[1]


def _held_knot_values(schedule, values, *, switch):
    """The next knot's ``values`` over each knot interval, switching ``switch`` after the knot.

    Over [t_k + switch, t_{k+1} + switch) it is values[k + 1] (the last
    after the last knot). For a law applied continuously, switch = δ/2
    (δ = SWITCH_DELAY): a step that ends at t_k sees the value before the
    switch and a step from t_k + δ the one after, as the LeafSystem's
    discrete state gives them; the step [t_k, t_k + δ] between is too short
    to matter (δ |Δu| ~ 1e-9 rad). For a sampled law, switch = −δ/2: a
    sample at t_k sees the new knot even if its time is an ulp early.
    """
    count = len(schedule.times)
    breaks = schedule.times + switch
    breaks[0] = schedule.times[0]
    values = np.asarray(values, dtype=float)
    if values.ndim == 2:
        # One vector per knot: columns.
        values = values[:, :, None]
    samples = [values[min(k + 1, count - 1)] for k in range(count)]
    return PiecewisePolynomial.ZeroOrderHold(breaks, samples)


def _switch(sampled):
    """Where the compiled held-knot laws switch, relative to the knot (see _held_knot_values)."""
    return -0.5 * SWITCH_DELAY if sampled else 0.5 * SWITCH_DELAY


def _constant(value):
    return PiecewisePolynomial(np.asarray(value, dtype=float))


def _gain(D, y0=None):
    """Drake's TrajectoryAffineSystem with no state: y = D(t) u + y0(t), in C++."""
    rows, cols = D.rows(), D.cols()
    return TrajectoryAffineSystem(
        _constant(np.zeros((0, 0))),
        _constant(np.zeros((0, cols))),
        _constant(np.zeros((0, 1))),
        _constant(np.zeros((rows, 0))),
        D,
        _constant(np.zeros((rows, 1))) if y0 is None else y0,
    )


@dataclasses.dataclass
class CompiledLaw:
    """A law in Drake's C++ systems: u = D(t) x + c_0(t) + Σ_i D_i(t) s_i(t) + Σ_j c_j(t).

    The laws' ``compiled()`` make it from their own gains; ``AddTo`` puts its
    systems into a builder: each D a time-varying gain (a
    TrajectoryAffineSystem with no state, the first with c_0 as its offset),
    each s_i and c_j a TrajectorySource, an Adder, and a TrajectorySource of
    the reference. They go straight into the TvlqrController, not into a
    diagram of their own: Drake spends time on every system and every level
    of nesting at every derivative evaluation. For the held-knot laws the
    gains switch just after each knot (see SWITCH_DELAY) and periodic events
    end integrator steps at t_k and t_k + δ, so the integration sees what the
    LeafSystem's discrete state gives.

    Attributes:
        feedback: D(t), n×m, on the measured x.
        feedback_offset: c_0(t), n×1, or None for 0.
        terms: a list of (D_i(t), s_i(t)) trajectories.
        offsets: a list of c_j(t) trajectories, n×1.
        reference: r(t), m×1, for the reference output.
        knot_period: the knots' spacing for the step landings, or None.
    """

    feedback: PiecewisePolynomial
    feedback_offset: PiecewisePolynomial | None
    terms: list
    offsets: list
    reference: PiecewisePolynomial
    knot_period: float | None

    def evaluate(self, times, x):
        """The command (N×n) for the measured x (N×m) at ``times``, vectorized.

        The same trajectories and arithmetic as the systems of ``AddTo``, for
        many times at once (the samples of a finished run).
        """
        u = _matrices_at(self.feedback, times) @ x[:, :, None]
        if self.feedback_offset is not None:
            u = u + self.feedback_offset.vector_values(times).T[:, :, None]
        for D, signal in self.terms:
            u = u + _matrices_at(D, times) @ signal.vector_values(times).T[:, :, None]
        for offset in self.offsets:
            u = u + offset.vector_values(times).T[:, :, None]
        return u[:, :, 0]

    def AddTo(self, builder):
        """Adds the law's systems to ``builder``; returns its (input, command, reference) ports."""
        n = self.feedback.rows()
        feedback_gain = builder.AddNamedSystem(
            "law_feedback_gain", _gain(self.feedback, self.feedback_offset)
        )
        summands = [feedback_gain.get_output_port()]
        for i, (D, signal) in enumerate(self.terms):
            source = builder.AddNamedSystem(f"law_signal_{i}", TrajectorySource(signal))
            gain = builder.AddNamedSystem(f"law_signal_{i}_gain", _gain(D))
            builder.Connect(source.get_output_port(), gain.get_input_port())
            summands.append(gain.get_output_port())
        for j, offset in enumerate(self.offsets):
            source = builder.AddNamedSystem(f"law_offset_{j}", TrajectorySource(offset))
            summands.append(source.get_output_port())
        command = summands[0]
        if len(summands) > 1:
            adder = builder.AddNamedSystem("law_sum", Adder(len(summands), n))
            for i, port in enumerate(summands):
                builder.Connect(port, adder.get_input_port(i))
            command = adder.get_output_port()
        reference = builder.AddNamedSystem("law_reference", TrajectorySource(self.reference))
        if self.knot_period is not None:
            builder.AddNamedSystem("law_switch_steps", _SwitchSteps(period=self.knot_period))
        return feedback_gain.get_input_port(), command, reference.get_output_port()


def _vector(trajectory):
    """An n×m matrix trajectory as the (n·m)×1 trajectory of its entries, column by column."""
    vector = trajectory.Clone()
    vector.Reshape(trajectory.rows() * trajectory.cols(), 1)
    return vector


def _matrices_at(trajectory, times):
    """A matrix trajectory's values at each of ``times``, N×rows×cols."""
    rows, cols = trajectory.rows(), trajectory.cols()
    entries = _vector(trajectory).vector_values(times)
    return entries.T.reshape(len(times), cols, rows).transpose(0, 2, 1)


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


def _finite(x):
    """Whether every entry of a vector is finite (fast for the few entries of a point)."""
    # A sum of finite entries of a point in space cannot overflow.
    return math.isfinite(sum(x.tolist()))


class _HeldGainLaw(LeafSystem):
    """What the per-knot laws share: the held knot as discrete state, switched at knot times.

    The held knot's index is discrete state. A periodic discrete update at
    the knot times (and an initialization event from the start time)
    switches it, so a switch lands exactly on a step boundary rather than
    inside an integrator step. As with any Drake discrete update, a logger
    that publishes at t_k itself sees the value held just before the switch.
    """

    def __init__(self, *, schedule):
        super().__init__()
        self.schedule = schedule
        m = schedule.points.shape[1]
        n = schedule.gains.shape[1]
        self._m, self._n = m, n
        # Per knot, ready for the command's arithmetic.
        self._points = [np.ascontiguousarray(point) for point in schedule.points]
        self._gains = [np.ascontiguousarray(K) for K in schedule.gains]
        self._ee_position_input_port = self.DeclareVectorInputPort("ee_position", m)
        self._held_index = self.DeclareDiscreteState([1.0])
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=schedule.knot_period, offset_sec=0.0, update=self._HoldNextKnot
        )
        self.DeclareInitializationDiscreteUpdateEvent(update=self._HoldNextKnot)
        self._joint_velocity_command_output_port = self.DeclareVectorOutputPort(
            "joint_velocity_command",
            n,
            self._CalcJointVelocityCommand,
            prerequisites_of_calc={
                self.input_port_ticket(self._ee_position_input_port.get_index()),
                self.xd_ticket(),
                self.time_ticket(),
            },
        )
        self._reference_output_port = self.DeclareVectorOutputPort(
            "reference", m, self._CalcReference, prerequisites_of_calc={self._reference_ticket()}
        )

    def get_ee_position_input_port(self):
        return self._ee_position_input_port

    def get_joint_velocity_command_output_port(self):
        return self._joint_velocity_command_output_port

    def get_reference_output_port(self):
        return self._reference_output_port

    def held_knot(self, context):
        """The index of the knot held in ``context``."""
        return int(context.get_discrete_state(self._held_index).GetAtIndex(0))

    def command(self, time, x):
        """u at ``time`` (s) for the measured ``x``, holding the knot held at ``time``.

        The same arithmetic as the output port, for a sampled controller: at
        a knot time t_k it holds the new knot k + 1.
        """
        return self._command(self.schedule.held_index(time), time, x)

    def reference_at(self, time):
        """The reference output's value at ``time`` (s), holding the knot held then."""
        return self._reference(self.schedule.held_index(time), time)

    def _HoldNextKnot(self, context, discrete_state):
        index = self.schedule.held_index(context.get_time())
        discrete_state.set_value(self._held_index, [float(index)])

    def _checked(self, context, u):
        """``u``, unless it is not finite; NaN or inf on the input would make it so."""
        if not _finite(u):
            # Drake's error control would shrink its step forever on NaN.
            raise SimulationError(
                f"simulation failed at t = {context.get_time():.6g} s: the ee_position "
                f"input is not finite ({self._ee_position_input_port.Eval(context)})"
            )
        return u


class HeldKnotLaw(_HeldGainLaw):
    """The report's law: u = −K_{k+1} (x − x̄_{k+1}) over [t_k, t_{k+1}).

    .. pydrake_system::

        name: HeldKnotLaw
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference

    The gains are Drake's ``LinearQuadraticRegulator`` at every knot
    (rr_arm.gains.make_knot_schedule), linearized at the knot's nominal joint
    positions; after the last knot the block holds the goal with the last
    gain.

    - ``ee_position``: the measured tracked point x (m, the task coordinates).
    - ``joint_velocity_command``: u (rad/s or m/s, one per joint); direct
      feedthrough of ``ee_position``.
    - ``reference``: the held knot's point x̄_{k+1} (m); not direct feedthrough.

    Args:
        schedule: the KnotSchedule.
    """

    def _reference_ticket(self):
        return self.xd_ticket()

    def _command(self, k, time, x):
        return self._gains[k].dot(self._points[k] - x)

    def _reference(self, k, time):
        return self._points[k]

    def _CalcJointVelocityCommand(self, context, output):
        # Called at every derivative evaluation: kept to the arithmetic.
        x = self._ee_position_input_port.Eval(context)
        k = self.held_knot(context)
        output.SetFromVector(self._checked(context, self._gains[k].dot(self._points[k] - x)))

    def _CalcReference(self, context, output):
        output.SetFromVector(self._points[self.held_knot(context)])

    def compiled(self, *, sampled=False):
        """This law as a CompiledLaw: u = −K(t) x + K(t) x̄(t), the held knot's gain and point.

        ``sampled``: for a controller that samples the law, which needs the
        new knot at each knot time and no step landings of its own.
        """
        schedule = self.schedule
        switch = _switch(sampled)
        return CompiledLaw(
            feedback=_held_knot_trajectory(schedule, "feedback", -schedule.gains, switch=switch),
            feedback_offset=_held_knot_trajectory(
                schedule,
                "offset",
                np.einsum("kij,kj->ki", schedule.gains, schedule.points),
                switch=switch,
            ),
            terms=[],
            offsets=[],
            reference=_held_knot_trajectory(schedule, "points", schedule.points, switch=switch),
            knot_period=None if sampled else schedule.knot_period,
        )


class PathLaw(_HeldGainLaw):
    """The path itself with the held knot's gain: u = u_ff(t) − K_{k+1} (x − p(t)).

    .. pydrake_system::

        name: PathLaw
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference

    The gain is held per knot as in HeldKnotLaw, not interpolated.

    - ``reference``: p(t) (m); not direct feedthrough.

    Args:
        schedule: the KnotSchedule.
        path: p(t) (m).
        feedforward: u_ff, with ``value(t)`` in rad/s (e.g. the
            NominalJointVelocity); None for none.
    """

    def __init__(self, *, schedule, path, feedforward):
        self.path = path
        self.feedforward = feedforward
        super().__init__(schedule=schedule)

    def _reference_ticket(self):
        return self.time_ticket()

    def _command(self, k, time, x):
        u = self._gains[k].dot(self.path.value(time)[:, 0] - x)
        if self.feedforward is not None:
            u = u + self.feedforward.value(time)
        return u

    def _reference(self, k, time):
        return self.path.value(time)[:, 0]

    def _CalcJointVelocityCommand(self, context, output):
        x = self._ee_position_input_port.Eval(context)
        u = self._command(self.held_knot(context), context.get_time(), x)
        output.SetFromVector(self._checked(context, u))

    def _CalcReference(self, context, output):
        output.SetFromVector(self.path.value(context.get_time())[:, 0])

    def compiled(self, *, sampled=False):
        """This law as a CompiledLaw: u = −K(t) x + K(t) p(t) + u_ff(t).

        u_ff(t) is the cubic spline of the nominal joint velocity every
        millisecond (NominalJointVelocity.spline). ``sampled``: as for
        HeldKnotLaw.compiled.
        """
        schedule = self.schedule
        switch = _switch(sampled)
        offsets = []
        if self.feedforward is not None:
            offsets.append(self.feedforward.spline(schedule.knot_period))
        return CompiledLaw(
            feedback=_held_knot_trajectory(schedule, "feedback", -schedule.gains, switch=switch),
            feedback_offset=offsets.pop() if offsets else None,
            terms=[
                (_held_knot_trajectory(schedule, "gains", schedule.gains, switch=switch), self.path)
            ],
            offsets=offsets,
            reference=self.path,
            knot_period=None if sampled else schedule.knot_period,
        )


class FiniteHorizonLaw(LeafSystem):
    """Drake's finite-horizon LQR: u = u0(t) − K(t) (x − x0(t)) − k0(t), with x0 = p.

    .. pydrake_system::

        name: FiniteHorizonLaw
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference

    The block holds no state. See rr_arm.gains.finite_horizon_lqr.

    - ``reference``: x0(t) = p(t) (m); not direct feedthrough.

    Args:
        result: Drake's FiniteHorizonLinearQuadraticRegulatorResult.
        schedule: the KnotSchedule of K(t) sampled at the knots (for the
            closed-loop rates).
    """

    def __init__(self, *, result, schedule):
        super().__init__()
        self.result = result
        self.schedule = schedule
        self._K, self._k0 = held_trajectories(result)
        # For a sampled controller, a discrete-time result's K[n] and k0[n]
        # switch a hair before their sample times (see _held_knot_values).
        self._sampled_K, self._sampled_k0 = held_trajectories(result, lead=0.5 * SWITCH_DELAY)
        m, n = schedule.points.shape[1], schedule.gains.shape[1]
        self._ee_position_input_port = self.DeclareVectorInputPort("ee_position", m)
        self._joint_velocity_command_output_port = self.DeclareVectorOutputPort(
            "joint_velocity_command",
            n,
            self._CalcJointVelocityCommand,
            prerequisites_of_calc={
                self.input_port_ticket(self._ee_position_input_port.get_index()),
                self.time_ticket(),
            },
        )
        self._reference_output_port = self.DeclareVectorOutputPort(
            "reference", m, self._CalcReference, prerequisites_of_calc={self.time_ticket()}
        )

    def get_ee_position_input_port(self):
        return self._ee_position_input_port

    def get_joint_velocity_command_output_port(self):
        return self._joint_velocity_command_output_port

    def get_reference_output_port(self):
        return self._reference_output_port

    def _CalcJointVelocityCommand(self, context, output):
        x = self._ee_position_input_port.Eval(context)
        t = context.get_time()
        if not _finite(x):
            raise SimulationError(
                f"simulation failed at t = {t:.6g} s: the ee_position input is not finite ({x})"
            )
        output.SetFromVector(self._command(self._K, self._k0, t, x))

    def _command(self, K, k0, time, x):
        result = self.result
        return (
            result.u0.value(time)[:, 0]
            - K.value(time) @ (x - result.x0.value(time)[:, 0])
            - k0.value(time)[:, 0]
        )

    def command(self, time, x):
        """u at ``time`` (s) for the measured ``x``, for a sampled controller."""
        return self._command(self._sampled_K, self._sampled_k0, time, x)

    def reference_at(self, time):
        """x0(t) at ``time`` (s)."""
        return self.result.x0.value(time)[:, 0]

    def _CalcReference(self, context, output):
        output.SetFromVector(self.result.x0.value(context.get_time())[:, 0])

    def compiled(self, *, sampled=False):
        """This law as a CompiledLaw: u = −K(t) x + K(t) x0(t) + u0(t) − k0(t).

        The same trajectories as this LeafSystem evaluates, not Drake's
        MakeFiniteHorizonLinearQuadraticRegulator: that solves the Riccati
        equation again, and for the discrete design model makes a sampled
        system, where this law applies the gains continuously. ``sampled``:
        for a controller that samples the law (see __init__).
        """
        result = self.result
        K, k0 = (self._sampled_K, self._sampled_k0) if sampled else (self._K, self._k0)
        return CompiledLaw(
            feedback=_scaled(K, -1.0),
            feedback_offset=result.u0,
            terms=[(K, result.x0)],
            offsets=[_scaled(k0, -1.0)],
            reference=result.x0,
            knot_period=None,
        )


class SampledLaw(LeafSystem):
    """A law applied by a sampled controller: u_n = law(t_n, y_n), held over [t_n, t_{n+1}).

    .. pydrake_system::

        name: SampledLaw
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference
        - measurement

    At each t_n = n·T a periodic discrete update reads the measurement y_n
    on ``ee_position``, and stores the law's command and reference at t_n
    for it (the law's ``command`` and ``reference_at``: at a knot time, the
    newly held knot). The outputs are that state, so none is direct
    feedthrough, and the integrator between samples sees a constant command.

    - ``measurement``: y_n, the measurement the command was computed from.

    Args:
        law: a HeldKnotLaw, PathLaw or FiniteHorizonLaw, which holds the gains.
        control_period: T (s).
    """

    def __init__(self, *, law, control_period):
        super().__init__()
        self.law = law
        self.control_period = control_period
        m, n = law.schedule.points.shape[1], law.schedule.gains.shape[1]
        self._ee_position_input_port = self.DeclareVectorInputPort("ee_position", m)
        self._command = self.DeclareDiscreteState(n)
        self._reference = self.DeclareDiscreteState(m)
        self._measurement = self.DeclareDiscreteState(m)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=control_period, offset_sec=0.0, update=self._Sample
        )
        self._joint_velocity_command_output_port = self.DeclareStateOutputPort(
            "joint_velocity_command", self._command
        )
        self._reference_output_port = self.DeclareStateOutputPort("reference", self._reference)
        self._measurement_output_port = self.DeclareStateOutputPort(
            "measurement", self._measurement
        )

    def get_ee_position_input_port(self):
        return self._ee_position_input_port

    def get_joint_velocity_command_output_port(self):
        return self._joint_velocity_command_output_port

    def get_reference_output_port(self):
        return self._reference_output_port

    def get_measurement_output_port(self):
        return self._measurement_output_port

    def _Sample(self, context, discrete_state):
        y = self._ee_position_input_port.Eval(context)
        t = context.get_time()
        if not _finite(y):
            raise SimulationError(
                f"simulation failed at t = {t:.6g} s: the ee_position input is not finite ({y})"
            )
        discrete_state.set_value(self._command, self.law.command(t, y))
        discrete_state.set_value(self._reference, self.law.reference_at(t))
        discrete_state.set_value(self._measurement, y)


def _scaled(trajectory, factor):
    """factor · trajectory, segment by segment (exactly)."""
    return PiecewisePolynomial(
        [
            factor * trajectory.getPolynomialMatrix(i)
            for i in range(trajectory.get_number_of_segments())
        ],
        trajectory.get_segment_times(),
    )


def _held_knot_law(config, design):
    return HeldKnotLaw(schedule=make_knot_schedule(**design, design_model=config.design_model))


def _path_law(config, design):
    feedforward = None
    if config.feedforward:
        feedforward = NominalJointVelocity(
            path=design["path"], kinematics=design["kinematics"], joint_path=design["joint_path"]
        )
    return PathLaw(
        schedule=make_knot_schedule(**design, design_model=config.design_model),
        path=design["path"],
        feedforward=feedforward,
    )


def _finite_horizon_law(config, design):
    result = finite_horizon_lqr(
        **design,
        Qf=None if config.Qf is None else np.array(config.Qf, dtype=float),
        design_model=config.design_model,
        feedforward=config.feedforward,
    )
    schedule = make_finite_horizon_schedule(
        result=result,
        path=design["path"],
        kinematics=design["kinematics"],
        joint_path=design["joint_path"],
        knot_period=design["knot_period"],
    )
    return FiniteHorizonLaw(result=result, schedule=schedule)


# (reference, feedforward, synthesis) → the function that builds the law:
# the valid combinations, defined once.
LAWS = {
    ("knots", False, "knot_lqr"): _held_knot_law,
    ("continuous", False, "knot_lqr"): _path_law,
    ("continuous", True, "knot_lqr"): _path_law,
    ("continuous", False, "finite_horizon"): _finite_horizon_law,
    ("continuous", True, "finite_horizon"): _finite_horizon_law,
}


def MakeTvlqrLaw(*, config, kinematics, path, joint_path, knot_period):
    """The law's LeafSystem that ``config``'s reference, feedforward and synthesis name.

    It holds the law's gains; its ``compiled()`` is the same law for Drake's
    C++ systems.

    ``config`` must be checked (check_controller_config); this trusts it.
    """
    Q, R = weights(
        config,
        num_task_coordinates=kinematics.num_task_coordinates,
        num_joints=kinematics.num_joints,
    )
    design = dict(
        path=path,
        kinematics=kinematics,
        joint_path=joint_path,
        Q=Q,
        R=R,
        knot_period=knot_period,
    )
    make = LAWS[(config.reference, config.feedforward, config.synthesis)]
    return make(config, design)


class TvlqrController(Diagram):
    """The TVLQR block: the law that the config names, then the joint speed limit if any.

    The law is its LeafSystem, or with ``implementation: compiled`` the
    systems of its CompiledLaw, built from the same gains. With a
    ``control_period`` T the law is sampled: at each t_n = n·T the command
    u_n = law(t_n, y_n) is computed from the measurement y_n on
    ``ee_position`` and held until t_{n+1} (a SampledLaw, or the compiled
    law followed by Drake's ZeroOrderHold).

    .. pydrake_system::

        name: TvlqrController
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - reference
        - measurement

    - ``ee_position``: the measured tracked point x (m, the task coordinates).
    - ``joint_velocity_command``: u (rad/s or m/s, one per joint), after
      Drake's Saturation at ``config.max_joint_speed`` when one is set; direct
      feedthrough of ``ee_position`` unless sampled.
    - ``reference``: what the law drives x towards (m): the held knot's point
      or p(t) (at t_n, when sampled); not direct feedthrough.
    - ``measurement``: only when sampled: y_n, the input the command was
      computed from.

    Args:
        config: a ControllerConfig, checked (check_controller_config).
        kinematics: the *nominal* ArmKinematics, whose Jacobian designs the
            gains (it may differ from the arm being controlled).
        path: the path p(t), an m×1 trajectory starting at t = 0 (m).
        joint_path: the nominal joint path θ̄(t) along it (rr_arm.joint_path).
        knot_period: time between knots (s); divides the path's duration.

    Attributes:
        law: the law's LeafSystem (HeldKnotLaw, PathLaw or FiniteHorizonLaw),
            which holds its gains; in the diagram only for leaf_system,
            within a SampledLaw when sampled.
        implementation: leaf_system or compiled.
        control_period: T (s), or None for a law applied continuously.
        schedule: the law's KnotSchedule (knot times, points, gains).
        compiled_law: the CompiledLaw in the diagram, or None for leaf_system.
    """

    def __init__(self, *, config, kinematics, path, joint_path, knot_period):
        super().__init__()
        builder = DiagramBuilder()
        self.law = MakeTvlqrLaw(
            config=config,
            kinematics=kinematics,
            path=path,
            joint_path=joint_path,
            knot_period=knot_period,
        )
        self.implementation = config.implementation or "leaf_system"
        self.control_period = period = config.control_period
        self.compiled_law = None
        measurement = None
        if self.implementation == "leaf_system" and period is None:
            builder.AddNamedSystem("law", self.law)
            ee_position = self.law.get_ee_position_input_port()
            command = self.law.get_joint_velocity_command_output_port()
            reference = self.law.get_reference_output_port()
        elif self.implementation == "leaf_system":
            sampled = builder.AddNamedSystem(
                "sampled_law", SampledLaw(law=self.law, control_period=period)
            )
            ee_position = sampled.get_ee_position_input_port()
            command = sampled.get_joint_velocity_command_output_port()
            reference = sampled.get_reference_output_port()
            measurement = sampled.get_measurement_output_port()
        else:
            # Kept for sample(): some laws' compiled form (a feedforward
            # spline) is costly to make.
            self.compiled_law = self.law.compiled(sampled=period is not None)
            ee_position, command, reference = self.compiled_law.AddTo(builder)
        builder.ExportInput(ee_position, "ee_position")
        if self.implementation == "compiled" and period is not None:
            m, n = kinematics.num_task_coordinates, kinematics.num_joints
            holds = {}
            for name, size in (("command", n), ("reference", m), ("measurement", m)):
                holds[name] = builder.AddNamedSystem(f"{name}_hold", ZeroOrderHold(period, size))
            builder.Connect(command, holds["command"].get_input_port())
            builder.Connect(reference, holds["reference"].get_input_port())
            builder.ConnectInput("ee_position", holds["measurement"].get_input_port())
            command = holds["command"].get_output_port()
            reference = holds["reference"].get_output_port()
            measurement = holds["measurement"].get_output_port()
        self.schedule = self.law.schedule
        self.saturation = None
        if config.max_joint_speed is not None:
            limit = np.full(kinematics.num_joints, config.max_joint_speed)
            self.saturation_limit = limit
            self.saturation = builder.AddNamedSystem("joint_speed_limit", Saturation(-limit, limit))
            builder.Connect(command, self.saturation.get_input_port())
            command = self.saturation.get_output_port()
        builder.ExportOutput(command, "joint_velocity_command")
        builder.ExportOutput(reference, "reference")
        if measurement is not None:
            builder.ExportOutput(measurement, "measurement")
        builder.BuildInto(self)

    @property
    def knot_times(self):
        return self.schedule.times

    def sample(self, *, times, ee_position, switched, held):
        """The reference (N×m) and command (N×n) at ``times`` for the measured ``ee_position``.

        For the samples of a finished run. The discrete state at each time
        is ``held[i]``, the controller's discrete state left by the switch at
        ``switched[i]``, the last at or before it. The LeafSystem law is
        evaluated through the system, sample by sample; the compiled law's
        trajectories are evaluated for all the times at once.
        """
        if self.implementation == "compiled" and self.control_period is None:
            law = self.compiled_law
            commands = law.evaluate(times, ee_position)
            if self.saturation is not None:
                limit = self.saturation_limit
                commands = np.clip(commands, -limit, limit)
            return law.reference.vector_values(times).T, commands
        context = self.CreateDefaultContext()
        measured = self.get_ee_position_input_port().FixValue(context, ee_position[0])
        reference_port = self.get_reference_output_port()
        command_port = self.get_joint_velocity_command_output_port()
        rows = np.searchsorted(switched, times, side="right") - 1
        reference = np.empty((len(times), reference_port.size()))
        commands = np.empty((len(times), command_port.size()))
        current = None
        for i, t in enumerate(times):
            context.SetTime(t)
            measured.GetMutableData().get_mutable_value().SetFromVector(ee_position[i])
            if rows[i] != current:
                current = rows[i]
                # Through the context, so that what is computed from it is recomputed.
                context.get_mutable_discrete_state().SetFrom(held[current])
            reference[i] = reference_port.Eval(context)
            commands[i] = command_port.Eval(context)
        return reference, commands

    def update_times(self, end_time):
        """When the controller's outputs change by an event, up to ``end_time`` (s).

        The knot switches t_k (t_k + SWITCH_DELAY compiled) of a law applied
        continuously, none for the finite-horizon law, and every control
        sample t_n = n·T of a sampled one. A sample at such a time must show
        the values after the event; simulate() reads them after it.
        """
        if self.control_period is not None:
            # Drake's periodic events fall at n·T, computed so.
            count = math.floor(end_time / self.control_period + 1e-9)
            return np.arange(count + 1) * self.control_period
        if isinstance(self.law, FiniteHorizonLaw):
            return np.array([])
        delay = SWITCH_DELAY if self.implementation == "compiled" else 0.0
        return self.schedule.times + delay

    def sample_times(self, end_time):
        """The event times that a log sample within a hair of is taken at.

        The knot times, or the control samples of a sampled controller: a
        knot time k·h and a sample time i·log_period may differ in their
        last bit.
        """
        if self.control_period is not None:
            return self.update_times(end_time)
        return self.schedule.times

    def get_measurement_output_port(self):
        """y_n, the measurement of the last sample; only for a sampled controller."""
        return self.GetOutputPort("measurement")

    def measurements(self, states):
        """The measurement y_n (one row per state) held in each of ``states``, for a sampled one.

        ``states`` are the controller's discrete states after its samples,
        as simulate() records them.
        """
        context = self.CreateDefaultContext()
        port = self.get_measurement_output_port()
        values = np.empty((len(states), port.size()))
        for i, state in enumerate(states):
            context.get_mutable_discrete_state().SetFrom(state)
            values[i] = port.Eval(context)
        return values

    def get_ee_position_input_port(self):
        return self.GetInputPort("ee_position")

    def get_joint_velocity_command_output_port(self):
        return self.GetOutputPort("joint_velocity_command")

    def get_reference_output_port(self):
        return self.GetOutputPort("reference")


def AddTvlqrController(
    *,
    builder,
    plant,
    end_effector_frame,
    task_coordinates,
    path,
    config,
    knot_period,
    home=None,
    min_singular_value=0.01,
    name="tvlqr_controller",
):
    """Adds a TvlqrController for your own arm to your DiagramBuilder and returns it.

    Connect its ports; nothing else of rr_arm is needed in the diagram:

    - input ``ee_position``: the measured task coordinates of the tracked
      point (m), from your arm;
    - output ``joint_velocity_command``: u (rad/s), for an Integrator, a
      velocity-controlled arm, or a joint-level controller's desired state;
    - output ``reference``: what the law drives the point towards (m), for
      logging.

    The nominal joint path θ̄(t) along ``path`` comes from Drake's
    InverseKinematics on ``plant``, starting at ``home`` (see
    rr_arm.joint_path), and is checked against the joint limits and the
    singularity margin ``min_singular_value``.

    Args:
        builder: a DiagramBuilder.
        plant: a finalized MultibodyPlant of the arm alone: the controller's
            model (it need not be, and usually is not, in ``builder``).
        end_effector_frame: the Frame of ``plant`` whose origin is tracked.
        task_coordinates: which world coordinates of it, e.g. ["x", "z"].
        path: p(t), an m×1 trajectory from t = 0 that starts at the tracked
            point of ``home``.
        config: a ControllerConfig; it is checked here.
        knot_period: time between knots (s); must divide the path's duration.
        home: the joint positions at which ``path`` starts; None for the
            plant's default positions.
        min_singular_value: the smallest singular value the task Jacobian may
            have along the nominal joint path.
        name: the name of the added system.

    Raises:
        RrArmError: naming what is wrong with the arguments.
    """
    from rr_arm.joint_path import solve_joint_path
    from rr_arm.kinematics import ArmKinematics, check_task_coordinates

    _check_arguments(
        builder=builder,
        plant=plant,
        end_effector_frame=end_effector_frame,
        path=path,
        config=config,
        knot_period=knot_period,
        home=home,
    )
    check_task_coordinates(task_coordinates)
    kinematics = ArmKinematics(
        plant=plant,
        end_effector_frame=end_effector_frame,
        task_coordinates=task_coordinates,
        home=home,
    )
    check_controller_config(
        config,
        num_task_coordinates=kinematics.num_task_coordinates,
        num_joints=kinematics.num_joints,
        knot_period=knot_period,
    )
    joint_path = solve_joint_path(
        kinematics=kinematics,
        path=path,
        knot_period=knot_period,
        min_singular_value=min_singular_value,
    )
    return builder.AddNamedSystem(
        name,
        TvlqrController(
            config=config,
            kinematics=kinematics,
            path=path,
            joint_path=joint_path,
            knot_period=knot_period,
        ),
    )


def _check_arguments(*, builder, plant, end_effector_frame, path, config, knot_period, home):
    """Raises TypeError naming the first of AddTvlqrController's arguments of the wrong kind."""
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import Frame
    from pydrake.trajectories import Trajectory

    def refuse(argument, expected, value):
        raise TypeError(
            f"AddTvlqrController: {argument} must be {expected}, got {type(value).__name__}"
        )

    if not isinstance(builder, DiagramBuilder):
        refuse("builder", "a DiagramBuilder", builder)
    if not isinstance(plant, MultibodyPlant):
        refuse("plant", "a finalized MultibodyPlant of the arm", plant)
    if not isinstance(end_effector_frame, Frame):
        refuse(
            "end_effector_frame",
            "a Frame of plant (e.g. plant.GetFrameByName(...))",
            end_effector_frame,
        )
    if not isinstance(path, Trajectory):
        refuse("path", "a Drake Trajectory, e.g. a PiecewisePolynomial", path)
    if not isinstance(config, ControllerConfig):
        refuse("config", "a ControllerConfig", config)
    if isinstance(knot_period, bool) or not isinstance(knot_period, (int, float)):
        refuse("knot_period", "a number of seconds", knot_period)
    if home is not None and (isinstance(home, str) or not np.iterable(home)):
        refuse("home", "None or one position per joint", home)
    if not plant.is_finalized():
        raise RrArmError(
            "plant: must be finalized (plant.Finalize()) before the controller is added"
        )
    if end_effector_frame.GetParentPlant() is not plant:
        raise RrArmError(
            f"end_effector_frame: {shown(end_effector_frame.name())} is a frame of another plant"
        )
    if home is not None and len(home) != plant.num_positions():
        raise RrArmError(
            f"home: must hold one position per joint of plant ({plant.num_positions()}), "
            f"got {len(home)}"
        )
    if not (math.isfinite(knot_period) and knot_period > 0.0):
        raise RrArmError(f"knot_period: must be positive and finite (s), got {knot_period!r}")
