"""The TVLQR block: Drake's LQR solved at every knot, holding the next knot's fixed point."""

import math

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.controllers import (
    DiscreteTimeLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
    LinearQuadraticRegulator,
)
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import TrajectoryAffineSystem
from pydrake.trajectories import DiscreteTimeTrajectory, PiecewisePolynomial

from rr_arm.errors import RrArmError, SimulationError
from rr_arm.trajectory import knot_times as make_knot_times

# How each knot's linear model x_dot = A x + B u is read; see knot_lqr().
DESIGN_MODELS = ("report", "kinematic", "discrete")
# What the block tracks: the next knot held (the report), or p(t) itself.
REFERENCES = ("knots", "continuous")
# How the gains are made: Drake's LQR per knot, or Drake's finite-horizon LQR.
SYNTHESES = ("knot_lqr", "finite_horizon")
# Spacing of the samples of J(θ_path(t)) and u_ff(t) given to the
# finite-horizon LQR (s). Cubic splines through them give the same gains as
# 10 ms samples to 1e-5 and track to 1e-7 m, in half the synthesis time.
_FINITE_HORIZON_SAMPLE_PERIOD = 0.05


def check_options(*, reference, feedforward, synthesis):
    """Raises unless reference, feedforward and synthesis form a valid combination."""
    if reference not in REFERENCES:
        raise RrArmError(
            f"controller.reference: must be one of {', '.join(REFERENCES)}, got {reference!r}"
        )
    if synthesis not in SYNTHESES:
        raise RrArmError(
            f"controller.synthesis: must be one of {', '.join(SYNTHESES)}, got {synthesis!r}"
        )
    if not isinstance(feedforward, bool):
        raise RrArmError(f"controller.feedforward: must be true or false, got {feedforward!r}")
    if feedforward and reference != "continuous":
        raise RrArmError(
            "controller.feedforward: true needs controller.reference: continuous "
            "(a held knot has no nominal velocity to feed forward), got reference: knots"
        )
    if synthesis == "finite_horizon" and reference != "continuous":
        raise RrArmError(
            "controller.synthesis: finite_horizon tracks x0(t) = p(t) and needs "
            "controller.reference: continuous, got reference: knots"
        )


def check_weights(*, Q, R, q_name="controller.Q"):
    """Returns Q and R as 2×2 arrays, or raises naming the matrix that is wrong.

    Q must be symmetric positive semidefinite and R symmetric positive definite.
    ``q_name`` names Q in the message (Qf is checked the same way).
    """
    checked = []
    for name, matrix, definite in ((q_name, Q, False), ("controller.R", R, True)):
        try:
            M = np.array(matrix, dtype=float)
        except (TypeError, ValueError):
            raise RrArmError(f"{name}: must be a 2×2 matrix of numbers, got {matrix!r}") from None
        if M.shape != (2, 2):
            raise RrArmError(f"{name}: must be 2×2, got shape {M.shape}")
        if not np.isfinite(M).all():
            raise RrArmError(f"{name}: must be finite, got {M.tolist()}")
        if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(M).max())):
            raise RrArmError(f"{name}: must be symmetric, got {M.tolist()}")
        smallest = np.linalg.eigvalsh(M).min()
        if definite and smallest <= 0.0:
            raise RrArmError(
                f"{name}: must be positive definite (smallest eigenvalue > 0), "
                f"smallest eigenvalue is {smallest:.6g}"
            )
        if not definite and smallest < -1e-12 * max(1.0, np.abs(M).max()):
            raise RrArmError(
                f"{name}: must be positive semidefinite (eigenvalues ≥ 0), "
                f"smallest eigenvalue is {smallest:.6g}"
            )
        checked.append(M)
    return tuple(checked)


def check_design(*, Q, design_model):
    """Raises unless Drake's LQR can find a stabilizing gain for ``design_model`` with Q.

    All three design models have A = I or A = 0: no mode is asymptotically
    stable on its own, so detectability of (A, Q^½) needs every mode weighted,
    i.e. Q positive definite. (Drake's discrete Riccati solver aborts the
    process on an undetectable pair, so this is checked before calling it.)
    """
    if design_model not in DESIGN_MODELS:
        raise RrArmError(
            f"controller.design_model: must be one of {', '.join(DESIGN_MODELS)}, "
            f"got {design_model!r}"
        )
    smallest = np.linalg.eigvalsh(np.asarray(Q, dtype=float)).min()
    if smallest <= 0.0:
        raise RrArmError(
            f"controller.Q: must be positive definite for the {design_model} design model "
            f"(A has no stable mode, so an unweighted mode is undetectable); "
            f"smallest eigenvalue is {smallest:.6g}"
        )


def knot_gain(*, jacobian, Q, R, design_model, knot_period):
    """The LQR gain K (rad/s per m) at one knot, for u = −K (x − x̄); see knot_lqr."""
    K, _ = knot_lqr(jacobian=jacobian, Q=Q, R=R, design_model=design_model, knot_period=knot_period)
    return K


def knot_lqr(*, jacobian, Q, R, design_model, knot_period):
    """The LQR gain K and cost-to-go S at one knot, for u = −K (x − x̄).

    ``design_model`` says which linear model of x_dot = J(θ) θ_dot is designed for:

    - ``report``: A = I, B = J(θ̄), the continuous Riccati equation. This is the
      report's Eq. 1 as written. Its A = I belongs to the discrete-time model
      x[k+1] = x[k] + h J u[k]; read as a continuous model it designs for a plant
      that drifts away at rate 1/s, so the gains are higher than needed.
    - ``kinematic``: A = 0, B = J(θ̄), the exact linearization of
      x_dot = J(θ) θ_dot at a fixed point, continuous Riccati equation.
    - ``discrete``: A = I, B = knot_period · J(θ̄), the discrete Riccati equation
      (Drake's DiscreteTimeLinearQuadraticRegulator). The gain is then applied
      continuously, like the others.
    """
    check_design(Q=Q, design_model=design_model)
    identity = np.eye(2)
    try:
        if design_model == "report":
            K, S = LinearQuadraticRegulator(identity, jacobian, Q, R)
        elif design_model == "kinematic":
            K, S = LinearQuadraticRegulator(np.zeros((2, 2)), jacobian, Q, R)
        else:
            K, S = DiscreteTimeLinearQuadraticRegulator(identity, knot_period * jacobian, Q, R)
    except RuntimeError as e:
        message = str(e).splitlines()[0]
        raise RrArmError(
            f"controller.Q/controller.R: Drake's LQR found no stabilizing gain "
            f"({design_model} model): {message}"
        ) from None
    return K, S


def nominal_joint_velocity(*, kinematics, path, velocity, time):
    """u_ff(t) = J(IK(p(t)))⁻¹ ṗ(t) (rad/s): the joint speeds that move the nominal tip along p.

    Args:
        velocity: ṗ, the path's derivative trajectory.
    """
    p = path.value(time)[:, 0]
    J = kinematics.jacobian(kinematics.inverse(p))
    return np.linalg.solve(J, velocity.value(time)[:, 0])


def _negated(trajectory):
    return PiecewisePolynomial(
        [
            -1.0 * trajectory.getPolynomialMatrix(i)
            for i in range(trajectory.get_number_of_segments())
        ],
        trajectory.get_segment_times(),
    )


def finite_horizon_lqr(*, path, kinematics, Q, R, Qf, design_model, knot_period, feedforward):
    """Drake's FiniteHorizonLinearQuadraticRegulator along the nominal x0(t) = p(t).

    The plant model is a TrajectoryAffineSystem, which Drake can convert to
    AutoDiffXd, with B(t) = J(θ_path(t)) (θ_path = IK(p(t)), a cubic spline
    through samples every 50 ms) and, by design model:

    - ``kinematic``: x_dot = J(t) u, exactly the arm;
    - ``report``: x_dot = (x − p(t)) + J(t) u, the report's A = I acting on
      the deviation from the nominal, as Eq. 1 acts on x − x̄;
    - ``discrete``: x[n+1] = x[n] + knot_period · J(t_n) u[n], solved with
      the Riccati difference equation.

    The nominal input u0(t) is u_ff(t) with feedforward, else zero (then
    Drake's affine term k0(t) is all the anticipation there is). Qf defaults
    to the infinite-horizon cost-to-go S of knot_lqr at the goal, so the gains
    do not fade as the horizon ends.

    Returns:
        Drake's FiniteHorizonLinearQuadraticRegulatorResult: the law is
        u = u0(t) − K(t) (x − x0(t)) − k0(t).
    """
    duration = path.end_time()
    count = int(np.ceil(duration / _FINITE_HORIZON_SAMPLE_PERIOD)) + 1
    times = np.linspace(0.0, duration, count)
    velocity = path.derivative(1)
    jacobians = [kinematics.jacobian(kinematics.inverse(path.value(t)[:, 0])) for t in times]
    zero_2x2 = np.zeros((2, 2))
    B = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        times, jacobians, zero_2x2, zero_2x2
    )
    if feedforward:
        u_ff = np.column_stack(
            [
                np.linalg.solve(J, velocity.value(t)[:, 0])
                for J, t in zip(jacobians, times, strict=True)
            ]
        )
        u0 = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            times, u_ff, np.zeros((2, 1)), np.zeros((2, 1))
        )
    else:
        u0 = PiecewisePolynomial(np.zeros((2, 1)))
    constant = PiecewisePolynomial
    if design_model == "kinematic":
        system = TrajectoryAffineSystem(
            constant(zero_2x2),
            B,
            constant(np.zeros((2, 1))),
            constant(np.eye(2)),
            constant(zero_2x2),
            constant(np.zeros((2, 1))),
        )
    elif design_model == "report":
        system = TrajectoryAffineSystem(
            constant(np.eye(2)),
            B,
            _negated(path),
            constant(np.eye(2)),
            constant(zero_2x2),
            constant(np.zeros((2, 1))),
        )
    else:
        B_discrete = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            times, [knot_period * J for J in jacobians], zero_2x2, zero_2x2
        )
        system = TrajectoryAffineSystem(
            constant(np.eye(2)),
            B_discrete,
            constant(np.zeros((2, 1))),
            constant(np.eye(2)),
            constant(zero_2x2),
            constant(np.zeros((2, 1))),
            time_period=knot_period,
        )
    if Qf is None:
        _, Qf = knot_lqr(
            jacobian=jacobians[-1], Q=Q, R=R, design_model=design_model, knot_period=knot_period
        )
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    # The Riccati ODE is smooth: fifth order takes a quarter of the time of
    # Drake's default RK3 for the same gains (to 1e-5).
    options.simulator_config = SimulatorConfig(
        integration_scheme="runge_kutta5", accuracy=1e-4, max_step_size=0.1
    )
    options.x0 = path
    options.u0 = u0
    options.Qf = np.asarray(Qf, dtype=float)
    try:
        return FiniteHorizonLinearQuadraticRegulator(
            system, system.CreateDefaultContext(), 0.0, duration, Q, R, options
        )
    except RuntimeError as e:
        raise RrArmError(
            f"controller.synthesis: Drake's finite-horizon LQR failed: {str(e).splitlines()[0]}"
        ) from None


class TvlqrController(LeafSystem):
    """Tracks a Cartesian path with LQR gains: scheduled per knot, or finite-horizon.

    .. pydrake_system::

        name: TvlqrController
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - fixed_point

    Knot k sits at t_k = k · knot_period. With ``synthesis="knot_lqr"`` (the
    report) the block solves Drake's LQR at every knot at construction,
    linearized at the IK of the knot's point x̄_k = p(t_k), and over
    [t_k, t_{k+1}) holds the *next* knot's gain K_{k+1}; after the last knot,
    the last gain. The reference x̄ is then, by ``reference``:

    - ``knots``: the held knot's point x̄_{k+1} (the report): u = −K (x − x̄);
    - ``continuous``: the path itself, x̄(t) = p(t). The gain stays held per
      knot, not interpolated. With ``feedforward`` the command adds the nominal
      joint velocity: u = u_ff(t) − K (x − p(t)), u_ff = J(IK(p(t)))⁻¹ ṗ(t).

    The held knot is discrete state, switched by a periodic discrete update at
    the knot times (and set by an initialization event from the start time),
    so a switch lands exactly on a step boundary rather than inside an
    integrator step. As with any Drake discrete update, a logger that
    publishes at t_k itself sees the value held just before the switch.

    With ``synthesis="finite_horizon"`` the block holds no state: Drake's
    FiniteHorizonLinearQuadraticRegulator (see finite_horizon_lqr) gives K(t),
    k0(t), x0(t) = p(t) and u0(t), and u = u0(t) − K(t) (x − x0(t)) − k0(t).

    - ``ee_position``: the measured end-effector position x (m).
    - ``joint_velocity_command``: u = [θ1_dot, θ2_dot] (rad/s); direct
      feedthrough of ``ee_position``.
    - ``fixed_point``: the reference x̄ the command drives towards (m): the
      held knot, or p(t). Not direct feedthrough.

    Args:
        path: the Cartesian path p(t), a 2×1 trajectory starting at t = 0 (m).
        kinematics: the *nominal* ArmKinematics, whose IK and Jacobian design
            the gains (it may differ from the arm being controlled).
        Q: 2×2 state weight, symmetric positive definite (1/m²).
        R: 2×2 command weight, symmetric positive definite (s²/rad²).
        knot_period: time between knots (s); must divide the path's duration.
        design_model: ``report``, ``kinematic`` or ``discrete`` (see knot_lqr).
        reference: ``knots`` or ``continuous``.
        feedforward: add u_ff(t); needs ``reference="continuous"``.
        synthesis: ``knot_lqr`` or ``finite_horizon``; the latter needs
            ``reference="continuous"``.
        Qf: the finite-horizon final cost (1/m²); None for the goal's
            infinite-horizon cost-to-go. Unused by ``knot_lqr``.
    """

    def __init__(
        self,
        *,
        path,
        kinematics,
        Q,
        R,
        knot_period,
        design_model="report",
        reference="knots",
        feedforward=False,
        synthesis="knot_lqr",
        Qf=None,
    ):
        super().__init__()
        Q, R = check_weights(Q=Q, R=R)
        check_options(reference=reference, feedforward=feedforward, synthesis=synthesis)
        if not 0.0 < knot_period < math.inf:
            raise RrArmError(f"trajectory.knot_period: must be positive, got {knot_period}")
        self._knot_period = float(knot_period)
        self._path = path
        self._velocity = path.derivative(1)
        self._kinematics = kinematics
        self._reference = reference
        self._feedforward = feedforward
        self._synthesis = synthesis
        self.knot_times = make_knot_times(duration=path.end_time(), knot_period=knot_period)
        self.fixed_points = path.vector_values(self.knot_times).T
        self.knot_joint_positions = np.array([kinematics.inverse(p) for p in self.fixed_points])
        self.knot_jacobians = np.array([kinematics.jacobian(q) for q in self.knot_joint_positions])
        check_design(Q=Q, design_model=design_model)
        self.finite_horizon = None
        if synthesis == "finite_horizon":
            self.finite_horizon = finite_horizon_lqr(
                path=path,
                kinematics=kinematics,
                Q=Q,
                R=R,
                Qf=Qf,
                design_model=design_model,
                knot_period=knot_period,
                feedforward=feedforward,
            )
            # A discrete-time result holds K[n] and k0[n] at the sample times
            # only; the law applies them continuously, held between samples.
            self._fh_K, self._fh_k0 = (
                trajectory.ToZeroOrderHold()
                if isinstance(trajectory, DiscreteTimeTrajectory)
                else trajectory
                for trajectory in (self.finite_horizon.K, self.finite_horizon.k0)
            )
            self.gains = np.array([self._fh_K.value(t) for t in self.knot_times])
        else:
            self.gains = np.array(
                [
                    knot_gain(
                        jacobian=J, Q=Q, R=R, design_model=design_model, knot_period=knot_period
                    )
                    for J in self.knot_jacobians
                ]
            )

        self._ee_position_input_port = self.DeclareVectorInputPort("ee_position", 2)
        if synthesis == "knot_lqr":
            # The discrete state is the held fixed point x̄ (2) then the held
            # gain K (4, row-major).
            self._held_index = self.DeclareDiscreteState(self._HeldKnotState(1))
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._knot_period, offset_sec=0.0, update=self._HoldNextKnot
            )
            self.DeclareInitializationDiscreteUpdateEvent(update=self._HoldNextKnot)
            reference_ticket = self.xd_ticket() if reference == "knots" else self.time_ticket()
            command_tickets = {self.xd_ticket(), self.time_ticket()}
        else:
            reference_ticket = self.time_ticket()
            command_tickets = {self.time_ticket()}
        self._joint_velocity_command_output_port = self.DeclareVectorOutputPort(
            "joint_velocity_command",
            2,
            self._CalcJointVelocityCommand,
            prerequisites_of_calc={
                self.input_port_ticket(self._ee_position_input_port.get_index()),
                *command_tickets,
            },
        )
        self._fixed_point_output_port = self.DeclareVectorOutputPort(
            "fixed_point", 2, self._CalcFixedPoint, prerequisites_of_calc={reference_ticket}
        )

    def get_ee_position_input_port(self):
        return self._ee_position_input_port

    def get_joint_velocity_command_output_port(self):
        return self._joint_velocity_command_output_port

    def get_fixed_point_output_port(self):
        return self._fixed_point_output_port

    def closed_loop_rates(self):
        """The rates (1/s) at which the nominal arm closes on each knot, N×2, ascending.

        Holding knot k, the nominal arm near x̄_k obeys e_dot = −J_k K_k e; these
        are the real parts of the eigenvalues of J_k K_k. The error left after
        one knot period is about exp(−rate · knot_period).
        """
        rates = [
            np.linalg.eigvals(J @ K).real
            for J, K in zip(self.knot_jacobians, self.gains, strict=True)
        ]
        return np.sort(np.array(rates), axis=1)

    def held_knot_index(self, time):
        """The index of the knot held at ``time`` (s): k + 1 over [t_k, t_{k+1})."""
        # The tolerance keeps an event at k·h, which may round to just below
        # k·h / h = k, on knot k.
        k = math.floor(time / self._knot_period + 1e-6)
        return min(max(k + 1, 1), len(self.knot_times) - 1)

    def _HeldKnotState(self, index):
        return np.concatenate([self.fixed_points[index], self.gains[index].ravel()])

    def _HoldNextKnot(self, context, discrete_state):
        index = self.held_knot_index(context.get_time())
        discrete_state.set_value(self._held_index, self._HeldKnotState(index))

    def _CalcJointVelocityCommand(self, context, output):
        x = self._ee_position_input_port.Eval(context)
        t = context.get_time()
        if not (math.isfinite(x[0]) and math.isfinite(x[1])):
            # Drake's error control would shrink its step forever on NaN.
            raise SimulationError(
                f"simulation failed at t = {t:.6g} s: the ee_position input is not finite ({x})"
            )
        if self.finite_horizon is not None:
            result = self.finite_horizon
            u = (
                result.u0.value(t)[:, 0]
                - self._fh_K.value(t) @ (x - result.x0.value(t)[:, 0])
                - self._fh_k0.value(t)[:, 0]
            )
            output.SetFromVector(u)
            return
        held = context.get_discrete_state(self._held_index).value()
        K = held[2:].reshape(2, 2)
        if self._reference == "knots":
            output.SetFromVector(-K @ (x - held[:2]))
            return
        u = -K @ (x - self._path.value(t)[:, 0])
        if self._feedforward:
            u = u + nominal_joint_velocity(
                kinematics=self._kinematics, path=self._path, velocity=self._velocity, time=t
            )
        output.SetFromVector(u)

    def _CalcFixedPoint(self, context, output):
        if self._reference == "knots":
            output.SetFromVector(context.get_discrete_state(self._held_index).value()[:2])
        else:
            output.SetFromVector(self._path.value(context.get_time())[:, 0])


def AddTvlqrController(
    *,
    builder,
    path,
    kinematics,
    Q,
    R,
    knot_period,
    design_model="report",
    reference="knots",
    feedforward=False,
    synthesis="knot_lqr",
    Qf=None,
    name="tvlqr_controller",
):
    """Adds a TvlqrController to someone else's DiagramBuilder and returns it.

    Connect its ports; nothing else of rr_arm is needed in the diagram:

    - input ``ee_position`` (``get_ee_position_input_port()``): the measured
      end-effector position (m, world x–y), from your arm;
    - output ``joint_velocity_command`` (``get_joint_velocity_command_output_port()``):
      u (rad/s), for an Integrator, a velocity-controlled arm, or a joint-level
      controller's desired state;
    - output ``fixed_point`` (``get_fixed_point_output_port()``): the reference
      held (m), for logging.

    Every argument but ``builder`` and ``name`` is TvlqrController's.

    Returns:
        The TvlqrController, added to ``builder`` as ``name``.
    """
    return builder.AddNamedSystem(
        name,
        TvlqrController(
            path=path,
            kinematics=kinematics,
            Q=Q,
            R=R,
            knot_period=knot_period,
            design_model=design_model,
            reference=reference,
            feedforward=feedforward,
            synthesis=synthesis,
            Qf=Qf,
        ),
    )
