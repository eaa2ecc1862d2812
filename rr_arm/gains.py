"""The controller's design: LQR gains at every knot, or Drake's finite-horizon LQR.

Everything here is data made once from the arm's nominal model, before any
system is built: the knot schedule (knot times, the path's points there, the
nominal joint positions and Jacobians, and the gains), the nominal joint
velocity for feedforward, and Drake's finite-horizon LQR result. The laws
(rr_arm.laws) are made from them.
"""

import dataclasses

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.controllers import (
    DiscreteTimeLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
    LinearQuadraticRegulator,
)
from pydrake.systems.primitives import TrajectoryAffineSystem
from pydrake.trajectories import DiscreteTimeTrajectory, PiecewisePolynomial

from rr_arm.errors import RrArmError
from rr_arm.joint_path import (
    SampledJointPath,
    check_times,
    minimum_norm_joint_velocities,
    minimum_norm_joint_velocity,
)
from rr_arm.limits import (
    MAX_CLOSED_LOOP_RATE,
    MAX_FINITE_HORIZON_RATE,
    MIN_CLOSED_LOOP_RATE,
    shown,
)
from rr_arm.trajectory import knot_times as make_knot_times

# How each knot's linear model x_dot = A x + B u is read; see knot_lqr().
DESIGN_MODELS = ("report", "kinematic", "discrete")
# Spacing of the samples of J(θ̄(t)) and u_ff(t) given to the finite-horizon
# LQR (s). Cubic splines through them give the same gains as 10 ms samples to
# 1e-5 and track to 1e-7 m, in half the synthesis time.
_FINITE_HORIZON_SAMPLE_PERIOD = 0.05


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
            f"got {shown(design_model)}"
        )
    smallest = np.linalg.eigvalsh(np.asarray(Q, dtype=float)).min()
    if smallest <= 0.0:
        raise RrArmError(
            f"controller.Q: must be positive definite for the {design_model} design model "
            f"(A has no stable mode, so an unweighted mode is undetectable); "
            f"smallest eigenvalue is {smallest:.6g}"
        )


def knot_gain(*, jacobian, Q, R, design_model, knot_period):
    """The LQR gain K (n×m, rad/s per m) at one knot, for u = −K (x − x̄); see knot_lqr."""
    K, _ = knot_lqr(jacobian=jacobian, Q=Q, R=R, design_model=design_model, knot_period=knot_period)
    return K


def knot_lqr(*, jacobian, Q, R, design_model, knot_period):
    """The LQR gain K and cost-to-go S at one knot, for u = −K (x − x̄).

    ``design_model`` says which linear model of x_dot = J(θ) θ_dot is designed
    for, with x the m task coordinates and u the n joint velocities:

    - ``report``: A = I, B = J(θ̄), the continuous Riccati equation. This is the
      report's Eq. 1 as written. Its A = I belongs to the discrete-time model
      x[k+1] = x[k] + h J u[k]; read as a continuous model it designs for a plant
      that drifts away at rate 1/s, so the gains are higher than needed.
    - ``kinematic``: A = 0, B = J(θ̄), the exact linearization of
      x_dot = J(θ) θ_dot at a fixed point, continuous Riccati equation.
    - ``discrete``: A = I, B = knot_period · J(θ̄), the discrete Riccati equation
      (Drake's DiscreteTimeLinearQuadraticRegulator). The gain is then applied
      continuously, like the others.

    The caller has checked Q and R (check_design and the controller's config
    check); Drake is never asked what it aborts on.
    """
    identity = np.eye(len(Q))
    try:
        if design_model == "report":
            K, S = LinearQuadraticRegulator(identity, jacobian, Q, R)
        elif design_model == "kinematic":
            K, S = LinearQuadraticRegulator(0.0 * identity, jacobian, Q, R)
        else:
            K, S = DiscreteTimeLinearQuadraticRegulator(identity, knot_period * jacobian, Q, R)
    except RuntimeError as e:
        message = str(e).splitlines()[0]
        raise RrArmError(
            f"controller.Q/controller.R: Drake's LQR found no stabilizing gain "
            f"({design_model} model): {message}"
        ) from None
    return K, S


def check_gains(ends, *, synthesis):
    """Raises unless the gains at the first knot and at the goal give a usable closed loop.

    Weights far apart (a tiny R, a huge Q) make Drake's Riccati solvers
    return gains of zero, or so high that the integrator cannot follow; the
    closed loop's rates J K at the first knot after t = 0 and at the goal
    must lie in [MIN_CLOSED_LOOP_RATE, MAX_CLOSED_LOOP_RATE]; the
    finite-horizon ``synthesis`` allows at most MAX_FINITE_HORIZON_RATE.

    Args:
        ends: the Jacobian J and the knot's LQR gain K at the first knot and
            at the goal: ((J, K), (J, K)), as a KnotSchedule's ``ends()``
            or end_gains give them.
        synthesis: the controller's synthesis.
    """
    for label, (J, K) in zip(("the first knot", "the goal"), ends, strict=True):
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
        if synthesis == "finite_horizon" and rates.max() > MAX_FINITE_HORIZON_RATE:
            raise RrArmError(
                f"controller.Q/controller.R: the gains at {label} close the loop at "
                f"{rates.max():.3g} /s; the finite-horizon synthesis allows at most "
                f"{MAX_FINITE_HORIZON_RATE:g} /s (its Riccati equation is as stiff as the "
                f"loop); raise R or lower Q"
            )


def end_gains(*, Q, R, design_model, kinematics, joint_path, duration, knot_period):
    """((J, K), (J, K)) of the knot LQR at the first knot and at the goal, for check_gains."""
    ends = []
    for time in (min(knot_period, duration), duration):
        J = kinematics.jacobian(joint_path.value(time))
        ends.append(
            (J, knot_gain(jacobian=J, Q=Q, R=R, design_model=design_model, knot_period=knot_period))
        )
    return tuple(ends)


@dataclasses.dataclass(frozen=True)
class KnotSchedule:
    """The knots and their gains: knot k sits at t_k = k · knot_period.

    Attributes:
        knot_period: h (s).
        times: t_k (s), N + 1 of them, from 0 to the path's duration.
        points: x̄_k = p(t_k) (m), (N + 1)×m: the points the gains are designed at.
        joint_positions: θ̄_k = θ̄(t_k) (rad or m), (N + 1)×n.
        jacobians: J(θ̄_k), (N + 1)×m×n.
        gains: K_k (rad/s per m), (N + 1)×n×m: the per-knot LQR gains, or the
            finite-horizon gains K(t_k) for that synthesis.
    """

    knot_period: float
    times: np.ndarray
    points: np.ndarray
    joint_positions: np.ndarray
    jacobians: np.ndarray
    gains: np.ndarray

    def closed_loop_rates(self):
        """The rates (1/s) at which the nominal arm closes on each knot, (N + 1)×m, ascending.

        Holding knot k, the nominal arm near x̄_k obeys e_dot = −J_k K_k e; these
        are the real parts of the eigenvalues of J_k K_k. The error left after
        one knot period is about exp(−rate · knot_period).
        """
        rates = [
            np.linalg.eigvals(J @ K).real for J, K in zip(self.jacobians, self.gains, strict=True)
        ]
        return np.sort(np.array(rates), axis=1)

    def ends(self):
        """(J, K) at the first knot after t = 0 and at the goal, for check_gains."""
        return ((self.jacobians[1], self.gains[1]), (self.jacobians[-1], self.gains[-1]))

    def goal_rate(self):
        """The slowest closed-loop rate at the last knot, the goal (1/s)."""
        return float(np.linalg.eigvals(self.jacobians[-1] @ self.gains[-1]).real.min())


def knots_of(*, path, kinematics, joint_path, knot_period):
    """The schedule's knots without gains: times, points, joint positions and Jacobians."""
    times = make_knot_times(duration=path.end_time(), knot_period=knot_period)
    joint_positions = joint_path.values(times)
    return dict(
        knot_period=float(knot_period),
        times=times,
        points=path.vector_values(times).T,
        joint_positions=joint_positions,
        jacobians=kinematics.jacobians(joint_positions),
    )


def make_knot_schedule(*, path, kinematics, joint_path, Q, R, design_model, knot_period):
    """Drake's LQR at every knot, linearized at the knot's nominal joint positions."""
    knots = knots_of(
        path=path, kinematics=kinematics, joint_path=joint_path, knot_period=knot_period
    )
    gains = np.array(
        [
            knot_gain(jacobian=J, Q=Q, R=R, design_model=design_model, knot_period=knot_period)
            for J in knots["jacobians"]
        ]
    )
    return KnotSchedule(**knots, gains=gains)


class NominalJointVelocity:
    """u_ff(t) = J(θ̄(t))⁺ ṗ(t) (rad/s): the joint speeds that move the nominal tip along p.

    J⁺ is the Moore–Penrose (minimum-norm) inverse, J⁻¹ for a square J: for a
    redundant arm the smallest joint velocity, as the nominal joint path's
    resolution of redundancy.
    """

    def __init__(self, *, path, kinematics, joint_path):
        self._path = path
        self._velocity = path.derivative(1)
        self._kinematics = kinematics
        self._joint_path = joint_path

    def value(self, time):
        J = self._kinematics.jacobian(self._joint_path.value(time))
        return minimum_norm_joint_velocity(J, self._velocity.value(time)[:, 0])

    def spline(self, knot_period):
        """u_ff(t) as a cubic spline through its values every millisecond, or θ̄'s own rate.

        A joint path solved along the path (rr_arm.joint_path.SampledJointPath)
        is the Hermite spline through positions with the rates J⁺ ξ̇: its
        derivative is u_ff there and integrates to θ̄ exactly, so it is u_ff.
        Otherwise (the shipped 2R's closed form) the samples are the path
        check's grid (every millisecond and every knot,
        rr_arm.joint_path.check_times); a cubic through them is within ~1e-10
        rad/s of u_ff. The end slopes are one-sided second-order differences.
        """
        if isinstance(self._joint_path, SampledJointPath):
            return self._joint_path.trajectory.derivative(1)
        duration = self._path.end_time()
        times = check_times(
            duration=duration, knots=make_knot_times(duration=duration, knot_period=knot_period)
        )
        J = self._kinematics.jacobians(self._joint_path.values(times))
        values = minimum_norm_joint_velocities(J, self._velocity.vector_values(times).T).T

        def slope(i0, i1, i2):
            t0, t1, t2 = times[[i0, i1, i2]]
            v0, v1, v2 = values[:, i0], values[:, i1], values[:, i2]
            # d/dt at t0 of the parabola through the three samples.
            return (
                v0 * (2 * t0 - t1 - t2) / ((t0 - t1) * (t0 - t2))
                + v1 * (t0 - t2) / ((t1 - t0) * (t1 - t2))
                + v2 * (t0 - t1) / ((t2 - t0) * (t2 - t1))
            )[:, None]

        return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            times, values, slope(0, 1, 2), slope(-1, -2, -3)
        )


def _negated(trajectory):
    return PiecewisePolynomial(
        [
            -1.0 * trajectory.getPolynomialMatrix(i)
            for i in range(trajectory.get_number_of_segments())
        ],
        trajectory.get_segment_times(),
    )


def _constant(value):
    return PiecewisePolynomial(np.asarray(value, dtype=float))


def finite_horizon_lqr(
    *, path, kinematics, joint_path, Q, R, Qf, design_model, knot_period, feedforward
):
    """Drake's FiniteHorizonLinearQuadraticRegulator along the nominal x0(t) = p(t).

    The plant model is a TrajectoryAffineSystem, which Drake can convert to
    AutoDiffXd, with B(t) = J(θ̄(t)) (a cubic spline through samples every
    50 ms) and, by design model:

    - ``kinematic``: x_dot = J(t) u, exactly the arm;
    - ``report``: x_dot = (x − p(t)) + J(t) u, the report's A = I acting on
      the deviation from the nominal, as Eq. 1 acts on x − x̄;
    - ``discrete``: x[n+1] = x[n] + knot_period · J(t_n) u[n], solved with
      the Riccati difference equation.

    The nominal input u0(t) is u_ff(t) with feedforward, else zero (then
    Drake's affine term k0(t) is all the anticipation there is). Qf None
    means the infinite-horizon cost-to-go S of knot_lqr at the goal, so the
    gains do not fade as the horizon ends.

    Returns:
        Drake's FiniteHorizonLinearQuadraticRegulatorResult: the law is
        u = u0(t) − K(t) (x − x0(t)) − k0(t).
    """
    m, n = kinematics.num_task_coordinates, kinematics.num_joints
    duration = path.end_time()
    count = int(np.ceil(duration / _FINITE_HORIZON_SAMPLE_PERIOD)) + 1
    times = np.linspace(0.0, duration, count)
    velocity = path.derivative(1)
    jacobians = [kinematics.jacobian(joint_path.value(t)) for t in times]
    zero_mn = np.zeros((m, n))
    if design_model == "discrete":
        # The arm under a held joint velocity u over [t_n, t_{n+1}) moves
        # its tip by exactly h J̄_n u along the nominal step, J̄_n the mean
        # Jacobian from θ̄(t_n) to θ̄(t_{n+1}); the nominal input is that
        # step, (θ̄(t_{n+1}) − θ̄(t_n)) / h. So (x0, u0) is a trajectory of
        # the design model, k0 vanishes on it, and the arm sampled and held
        # at the knot period lands on the path at every knot.
        steps = make_knot_times(duration=duration, knot_period=knot_period)
        joints = joint_path.values(steps)
        step_jacobians = _mean_jacobians(kinematics, joints)
        u_steps = np.diff(joints, axis=0) / knot_period
        if feedforward:
            # Zero from the last knot on: the arm holds the goal.
            u0 = PiecewisePolynomial.ZeroOrderHold(
                np.append(steps, steps[-1] + knot_period),
                np.vstack([u_steps, np.zeros((2, n))]).T,
            )
        else:
            u0 = _constant(np.zeros((n, 1)))
    elif feedforward:
        u_ff = np.column_stack(
            [
                minimum_norm_joint_velocity(J, velocity.value(t)[:, 0])
                for J, t in zip(jacobians, times, strict=True)
            ]
        )
        u0 = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            times, u_ff, np.zeros((n, 1)), np.zeros((n, 1))
        )
    else:
        u0 = _constant(np.zeros((n, 1)))
    identity, zero = np.eye(m), np.zeros((m, m))
    if design_model == "discrete":
        B = PiecewisePolynomial.ZeroOrderHold(
            steps, [knot_period * J for J in [*step_jacobians, step_jacobians[-1]]]
        )
        system = TrajectoryAffineSystem(
            _constant(identity),
            B,
            _constant(np.zeros((m, 1))),
            _constant(identity),
            _constant(zero_mn),
            _constant(np.zeros((m, 1))),
            time_period=knot_period,
        )
    else:
        B = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            times, jacobians, zero_mn, zero_mn
        )
        report = design_model == "report"
        system = TrajectoryAffineSystem(
            _constant(identity if report else zero),
            B,
            _negated(path) if report else _constant(np.zeros((m, 1))),
            _constant(identity),
            _constant(zero_mn),
            _constant(np.zeros((m, 1))),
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
    # Symmetric to the last bit: Drake's check of Qf uses an absolute
    # tolerance, which a cost-to-go of large entries can miss by rounding.
    Qf = np.asarray(Qf, dtype=float)
    options.Qf = 0.5 * (Qf + Qf.T)
    try:
        return FiniteHorizonLinearQuadraticRegulator(
            system, system.CreateDefaultContext(), 0.0, duration, Q, R, options
        )
    except RuntimeError as e:
        raise RrArmError(
            f"controller.synthesis: Drake's finite-horizon LQR failed: {str(e).splitlines()[0]}"
        ) from None


# Gauss–Legendre nodes and weights on [0, 1] for the mean Jacobian of a step.
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(5)
_NODES, _WEIGHTS = 0.5 * (_NODES + 1.0), 0.5 * _WEIGHTS


def _mean_jacobians(kinematics, joints):
    """J̄_n = ∫₀¹ J(θ_n + s (θ_{n+1} − θ_n)) ds for each step of ``joints`` (N×n): (N−1)×m×n.

    The tip's displacement over a step at constant joint velocity is
    exactly J̄_n (θ_{n+1} − θ_n); five Gauss–Legendre nodes give it to
    round-off for steps of a tenth of a radian.
    """
    steps = np.diff(joints, axis=0)
    mean = 0.0
    for node, weight in zip(_NODES, _WEIGHTS, strict=True):
        mean = mean + weight * kinematics.jacobians(joints[:-1] + node * steps)
    return mean


def held_trajectories(result, *, lead=0.0):
    """The finite-horizon result's K(t) and k0(t), zero-order held for a discrete-time result.

    A discrete-time result holds K[n] and k0[n] at the sample times only; the
    law applies them held between samples, each from ``lead`` seconds before
    its sample time (the first from the start).
    """
    return tuple(
        _zero_order_hold(trajectory, lead)
        if isinstance(trajectory, DiscreteTimeTrajectory)
        else trajectory
        for trajectory in (result.K, result.k0)
    )


def _zero_order_hold(trajectory, lead):
    times = np.array(trajectory.get_times())
    breaks = times - lead
    breaks[0] = times[0]
    return PiecewisePolynomial.ZeroOrderHold(breaks, [trajectory.value(t) for t in times])


def make_finite_horizon_schedule(*, result, path, kinematics, joint_path, knot_period):
    """A KnotSchedule whose gains are the finite-horizon K(t) sampled at the knots."""
    K, _ = held_trajectories(result)
    knots = knots_of(
        path=path, kinematics=kinematics, joint_path=joint_path, knot_period=knot_period
    )
    return KnotSchedule(**knots, gains=np.array([K.value(t) for t in knots["times"]]))
