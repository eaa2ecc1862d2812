"""TVLQR on the arm's dynamics: the joint torques from the joint state, as a TrackingLaw.

The kinematic laws (rr_arm.laws) command joint velocities and assume each
is met. ``controller.command: joint_torque`` designs the law on the arm's
own dynamics instead, as Drake users and the Underactuated course mean
TVLQR: its state is the joint state x = [θ, θ̇] (2n), its input the joint
torques τ (n), linearized along the nominal

    x̄(t) = [θ̄(t), θ̄̇(t)],   ū(t) = τ̄(t) = M(θ̄)θ̄̈ + C(θ̄, θ̄̇)θ̄̇ + D θ̄̇ − τ_g(θ̄),

the nominal joint path, its velocity J⁺ξ̇ and the inverse dynamics of the
*nominal* arm's plant (rr_arm.retiming.nominal_torque_terms). The law is

    τ = τ̄(t) − K(t) (x − x̄(t)),

the same TrackingLaw form (x0 = x̄, u0 = τ̄, K, k0 = 0) that both
implementations evaluate, with the joint state as its measured signal
(``JointStateSpace``). Its weights carry the task's into joint space: the
position error θ − θ̄ moves the tool by J(θ̄)(θ − θ̄) to first order, so
its weight is Jᵀ Q J (1/rad², from Q's 1/m² and 1/rad²), plus
JOINT_WEIGHT I, which keeps a redundant arm's self-motion detectable; the
velocity error's is ``controller.velocity_weight`` I (s²/rad²); R weighs
the torques (1/(N·m)²).

``synthesis: knot_lqr`` is the report's scheme on the dynamics: at each
knot t_k Drake's FirstOrderTaylorApproximation of the nominal plant at
(x̄(t_k), τ̄(t_k)) gives A_k, B_k, and Drake's LinearQuadraticRegulator K_k,
held over [t_{k−1}, t_k) as the kinematic path law holds its gains.
``synthesis: finite_horizon`` is Drake's FiniteHorizonLinearQuadraticRegulator
on the nominal plant itself (torque_finite_horizon). rr_arm.laws builds
both into TrackingLaws (torque_knot_law, torque_finite_horizon_law).
"""

import dataclasses

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
    LinearQuadraticRegulator,
)
from pydrake.systems.framework import OutputPortSelection
from pydrake.systems.primitives import FirstOrderTaylorApproximation
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.errors import RrArmError
from rr_arm.retiming import nominal_motion, torque_terms
from rr_arm.trajectory import knot_times

# The weight (1/rad²) added to Jᵀ Q J on every joint position: without it a
# redundant arm's self-motion, which moves no task coordinate, would be an
# undetectable mode of the Riccati equation.
JOINT_WEIGHT = 1e-6


class JointStateSpace:
    """The joint state x = [θ, θ̇] as a law's measured signal: its error subtracts.

    With ``integral``, x = [θ, θ̇, z], z = ∫(θ − θ̄) dt the joint error's
    integral (rr_arm.law_systems.JointErrorIntegral). The part of
    rr_arm.task.TaskSpace that the law systems use (``signal_size``,
    ``tracks_point_only``, ``error``, ``error_function``,
    ``error_expressions``), for a law on the joint state.
    """

    tracks_point_only = True

    def __init__(self, num_joints, *, integral=False):
        self.num_joints = num_joints
        self.integral = integral
        self.signal_size = (3 if integral else 2) * num_joints

    def error(self, x, x0):
        """x − x0, for one state or rows of them."""
        return np.asarray(x, dtype=float) - np.asarray(x0, dtype=float)

    def error_function(self):
        """e(x, x0) for one state, as the LeafSystem evaluates it."""
        return np.subtract

    def error_expressions(self, x, x0):
        """x − x0 for symbolic vectors."""
        return x - x0


@dataclasses.dataclass(frozen=True)
class TorqueSchedule:
    """The knots of a torque law and their linearizations and gains.

    Attributes:
        knot_period: h (s).
        times: t_k (s), from 0 to the path's duration.
        points: the tool's nominal signal p(t_k), one row per knot.
        joint_positions: θ̄(t_k), one row per knot.
        A: the nominal plant's ∂ẋ/∂x at (x̄(t_k), τ̄(t_k)), (N + 1)×2n×2n;
            with integral action, of [θ, θ̇, z], (N + 1)×3n×3n.
        B: its ∂ẋ/∂τ, (N + 1)×2n×n (×3n×n).
        gains: K_k (N·m per rad, per rad/s and per rad·s), (N + 1)×n×2n
            (×3n).
    """

    knot_period: float
    times: np.ndarray
    points: np.ndarray
    joint_positions: np.ndarray
    A: np.ndarray
    B: np.ndarray
    gains: np.ndarray

    def closed_loop_rates(self):
        """−Re of the eigenvalues of A_k − B_k K_k at each knot, (N + 1)×2n, ascending (1/s)."""
        rates = [
            -np.linalg.eigvals(A - B @ K).real
            for A, B, K in zip(self.A, self.B, self.gains, strict=True)
        ]
        return np.sort(np.array(rates), axis=1)

    def goal_rate(self):
        """The slowest closed-loop rate at the goal's knot (1/s)."""
        return float(self.closed_loop_rates()[-1].min())


def nominal_state_and_torque(nominal, *, plant, knot_period, integral=False):
    """x̄(t) = [θ̄, θ̄̇] and τ̄(t) as PiecewisePolynomials through their values every millisecond.

    x̄ is the cubic Hermite spline through [θ̄, θ̄̇] with slopes [θ̄̇, θ̄̈]
    (with ``integral`` also z̄ = 0 after them); τ̄
    the cubic spline with continuous second derivatives through the inverse
    dynamics at the same times (rr_arm.retiming.torque_terms).
    """
    motion = nominal_motion(nominal, knot_period=knot_period)
    positions, velocities = motion.positions, motion.velocities
    integrals = np.zeros_like(positions[:, : positions.shape[1] if integral else 0])
    state = PiecewisePolynomial.CubicHermite(
        motion.times,
        np.hstack([positions, velocities, integrals]).T,
        np.hstack([velocities, motion.accelerations, integrals]).T,
    )
    inertial, damping, gravity = torque_terms(motion, plant=plant)
    torque = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        motion.times, (inertial + damping - gravity).T, periodic_end_condition=False
    )
    return state, torque


def linearizations(*, plant, state, torque, times):
    """A_k, B_k of ``plant`` at (x̄(t_k), τ̄(t_k)) for each of ``times``.

    Drake's FirstOrderTaylorApproximation (by automatic differentiation).
    """
    context = plant.CreateDefaultContext()
    actuation = plant.get_actuation_input_port()
    size = context.num_continuous_states()
    A, B = [], []
    for t in times:
        context.SetContinuousState(state.value(t)[:size, 0])
        actuation.FixValue(context, torque.value(t)[:, 0])
        linear = FirstOrderTaylorApproximation(
            plant,
            context,
            input_port_index=actuation.get_index(),
            output_port_index=OutputPortSelection.kNoOutput,
        )
        A.append(linear.A())
        B.append(linear.B())
    return np.array(A), np.array(B)


def state_weights(*, Q, jacobian, velocity_weight, integral_weight=None):
    """The joint-state weight blkdiag(Jᵀ Q J + JOINT_WEIGHT I, velocity_weight I) at one knot.

    With an ``integral_weight``, blkdiag(…, integral_weight I) for z too.
    """
    n = jacobian.shape[1]
    blocks = [jacobian.T @ Q @ jacobian + JOINT_WEIGHT * np.eye(n), velocity_weight * np.eye(n)]
    if integral_weight is not None:
        blocks.append(integral_weight * np.eye(n))
    size = n * len(blocks)
    weight = np.zeros((size, size))
    for i, block in enumerate(blocks):
        weight[i * n : (i + 1) * n, i * n : (i + 1) * n] = block
    return weight


def with_error_integral(A, B):
    """A_k, B_k of [θ, θ̇, z] from those of [θ, θ̇]: ż = θ − θ̄ adds rows [I 0 0] and no input."""
    count, size, n = B.shape
    augmented_A = np.zeros((count, size + n, size + n))
    augmented_A[:, :size, :size] = A
    augmented_A[:, size:, :n] = np.eye(n)
    augmented_B = np.zeros((count, size + n, n))
    augmented_B[:, :size] = B
    return augmented_A, augmented_B


def torque_knot_schedule(config, nominal):
    """The TorqueSchedule along an rr_arm.laws.Nominal, with x̄(t) and τ̄(t): (schedule, x̄, τ̄).

    Raises:
        RrArmError: naming controller.command, without the nominal dynamic
            plant, or when Drake's LQR fails at a knot.
    """
    integral = config.integral_weight is not None
    schedule, state, torque = _linearized(nominal, integral=integral)
    A, B = schedule.A, schedule.B
    if integral:
        A, B = with_error_integral(A, B)
    gains = []
    times = schedule.times
    for k, J in enumerate(nominal.kinematics.jacobians(schedule.joint_positions)):
        weight = state_weights(
            Q=nominal.Q,
            jacobian=J,
            velocity_weight=config.velocity_weight,
            integral_weight=config.integral_weight,
        )
        try:
            K, _ = LinearQuadraticRegulator(A[k], B[k], weight, nominal.R)
        except RuntimeError as e:
            raise RrArmError(
                f"controller.command: Drake's LQR of the arm's dynamics failed at the knot "
                f"t = {times[k]:.3g} s: {str(e).splitlines()[0]}",
                field="controller.command",
            ) from None
        gains.append(K)
    return dataclasses.replace(schedule, A=A, B=B, gains=np.array(gains)), state, torque


def _linearized(nominal, *, integral=False):
    """x̄(t), τ̄(t) and a TorqueSchedule of the knots' A_k, B_k, without gains yet.

    Raises:
        RrArmError: naming controller.command, without the nominal dynamic plant.
    """
    plant = nominal.plant
    if plant is None:
        raise RrArmError(
            "controller.command: joint_torque needs plant: dynamic (a law on the arm's "
            "dynamics needs its masses)",
            field="controller.command",
        )
    state, torque = nominal_state_and_torque(
        nominal, plant=plant, knot_period=nominal.knot_period, integral=integral
    )
    times = knot_times(duration=nominal.path.end_time(), knot_period=nominal.knot_period)
    A, B = linearizations(plant=plant, state=state, torque=torque, times=times)
    schedule = TorqueSchedule(
        knot_period=nominal.knot_period,
        times=times,
        points=nominal.path.vector_values(times).T,
        joint_positions=nominal.joint_path.values(times),
        A=A,
        B=B,
        gains=np.zeros((len(times), B.shape[2], A.shape[1])),
    )
    return schedule, state, torque


def torque_finite_horizon(config, nominal):
    """Drake's FiniteHorizonLinearQuadraticRegulator on the nominal plant: (schedule, result).

    TVLQR exactly: the Riccati ODE along x̄(t), ū(t) = τ̄(t) of the plant
    itself (a MultibodyPlant converts to AutoDiffXd, which the solver
    linearizes with). Drake's solver takes one constant Q, so the position
    weight is the goal's, J(θ̄_N)ᵀ Q J(θ̄_N) + JOINT_WEIGHT I, with the
    velocity weight; Qf is the goal's infinite-horizon cost-to-go (Drake's
    LQR there) unless ``controller.Qf`` gives one, carried into joint space
    alike.

    Raises:
        RrArmError: naming controller.command without the nominal plant,
            or controller.synthesis when Drake's solver fails.
    """
    schedule, state, torque = _linearized(nominal)
    plant, A, B = nominal.plant, schedule.A, schedule.B
    goal = nominal.kinematics.jacobian(schedule.joint_positions[-1])
    Q = state_weights(Q=nominal.Q, jacobian=goal, velocity_weight=config.velocity_weight)
    if config.Qf is None:
        _, Qf = LinearQuadraticRegulator(A[-1], B[-1], Q, nominal.R)
    else:
        Qf = state_weights(
            Q=np.array(config.Qf, dtype=float),
            jacobian=goal,
            velocity_weight=config.velocity_weight,
        )
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.simulator_config = SimulatorConfig(
        integration_scheme="runge_kutta5", accuracy=1e-4, max_step_size=0.1
    )
    options.x0 = state
    options.u0 = torque
    options.input_port_index = plant.get_actuation_input_port().get_index()
    options.Qf = 0.5 * (Qf + Qf.T)
    # The Riccati ODE of stiff gains (R = 1e-6 I) defeats Drake 1.51's
    # integration of S itself; its square root integrates on both Drakes.
    options.use_square_root_method = True
    try:
        result = FiniteHorizonLinearQuadraticRegulator(
            plant, plant.CreateDefaultContext(), 0.0, nominal.path.end_time(), Q, nominal.R, options
        )
    except RuntimeError as e:
        raise RrArmError(
            f"controller.synthesis: Drake's finite-horizon LQR of the arm's dynamics failed: "
            f"{str(e).splitlines()[0]}",
            field="controller.synthesis",
        ) from None
    gains = np.array([result.K.value(t) for t in schedule.times])
    return dataclasses.replace(schedule, gains=gains), result
