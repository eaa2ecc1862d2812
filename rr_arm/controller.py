"""The TVLQR block: Drake's LQR solved at every knot, holding the next knot's fixed point."""

import math

import numpy as np
from pydrake.systems.controllers import (
    DiscreteTimeLinearQuadraticRegulator,
    LinearQuadraticRegulator,
)
from pydrake.systems.framework import LeafSystem

from rr_arm.errors import RrArmError
from rr_arm.trajectory import knot_times as make_knot_times

# How each knot's linear model x_dot = A x + B u is read; see knot_gain().
DESIGN_MODELS = ("report", "kinematic", "discrete")


def check_weights(*, Q, R):
    """Returns Q and R as 2×2 arrays, or raises naming the matrix that is wrong.

    Q must be symmetric positive semidefinite and R symmetric positive definite.
    """
    checked = []
    for name, matrix, definite in (("controller.Q", Q, False), ("controller.R", R, True)):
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
    """The LQR gain K (rad/s per m) at one knot, for u = −K (x − x̄).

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
            K, _ = LinearQuadraticRegulator(identity, jacobian, Q, R)
        elif design_model == "kinematic":
            K, _ = LinearQuadraticRegulator(np.zeros((2, 2)), jacobian, Q, R)
        elif design_model == "discrete":
            K, _ = DiscreteTimeLinearQuadraticRegulator(identity, knot_period * jacobian, Q, R)
        else:
            raise RrArmError(
                f"controller.design_model: must be one of {', '.join(DESIGN_MODELS)}, "
                f"got {design_model!r}"
            )
    except RuntimeError as e:
        message = str(e).splitlines()[0]
        raise RrArmError(
            f"controller.Q/controller.R: Drake's LQR found no stabilizing gain "
            f"({design_model} model): {message}"
        ) from None
    return K


class TvlqrController(LeafSystem):
    """Tracks a Cartesian path with an LQR gain solved at each knot (gain scheduling).

    .. pydrake_system::

        name: TvlqrController
        input_ports:
        - ee_position
        output_ports:
        - joint_velocity_command
        - fixed_point

    Knot k sits at t_k = k · knot_period. At construction the block solves
    Drake's LQR at every knot, linearized at the IK of the knot's point
    x̄_k = p(t_k). Over [t_k, t_{k+1}) it holds the *next* knot's fixed point
    x̄_{k+1} and gain K_{k+1}; after the last knot it holds the goal with the
    last gain. Its command is u = −K (x − x̄).

    The held knot is discrete state, switched by a periodic discrete update at
    the knot times (and set by an initialization event from the start time), so
    a switch lands exactly on a step boundary rather than inside an integrator
    step. As with any Drake discrete update, a logger that publishes at t_k
    itself sees the value held just before the switch.

    - ``ee_position``: the measured end-effector position x (m).
    - ``joint_velocity_command``: u = [θ1_dot, θ2_dot] (rad/s); direct
      feedthrough of ``ee_position``.
    - ``fixed_point``: the held fixed point x̄ (m); not direct feedthrough.

    Args:
        path: the Cartesian path p(t), a 2×1 trajectory starting at t = 0 (m).
        kinematics: the *nominal* ArmKinematics, whose IK and Jacobian design
            the gains (it may differ from the arm being controlled).
        Q: 2×2 state weight, symmetric positive semidefinite (1/m²).
        R: 2×2 command weight, symmetric positive definite (s²/rad²).
        knot_period: time between knots (s); must divide the path's duration.
        design_model: ``report``, ``kinematic`` or ``discrete`` (see knot_gain).
    """

    def __init__(self, *, path, kinematics, Q, R, knot_period, design_model="report"):
        super().__init__()
        Q, R = check_weights(Q=Q, R=R)
        if not 0.0 < knot_period < math.inf:
            raise RrArmError(f"trajectory.knot_period: must be positive, got {knot_period}")
        self._knot_period = float(knot_period)
        self.knot_times = make_knot_times(duration=path.end_time(), knot_period=knot_period)
        self.fixed_points = path.vector_values(self.knot_times).T
        self.knot_joint_positions = np.array([kinematics.inverse(p) for p in self.fixed_points])
        self.knot_jacobians = np.array([kinematics.jacobian(q) for q in self.knot_joint_positions])
        self.gains = np.array(
            [
                knot_gain(jacobian=J, Q=Q, R=R, design_model=design_model, knot_period=knot_period)
                for J in self.knot_jacobians
            ]
        )

        # The discrete state is the held fixed point x̄ (2) then the held gain K
        # (4, row-major).
        self._held_index = self.DeclareDiscreteState(self._HeldKnotState(1))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._knot_period, offset_sec=0.0, update=self._HoldNextKnot
        )
        self.DeclareInitializationDiscreteUpdateEvent(update=self._HoldNextKnot)

        self._ee_position_input_port = self.DeclareVectorInputPort("ee_position", 2)
        self._joint_velocity_command_output_port = self.DeclareVectorOutputPort(
            "joint_velocity_command",
            2,
            self._CalcJointVelocityCommand,
            prerequisites_of_calc={
                self.input_port_ticket(self._ee_position_input_port.get_index()),
                self.xd_ticket(),
            },
        )
        self._fixed_point_output_port = self.DeclareVectorOutputPort(
            "fixed_point",
            2,
            self._CalcFixedPoint,
            prerequisites_of_calc={self.xd_ticket()},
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
        held = context.get_discrete_state(self._held_index).value()
        x = self._ee_position_input_port.Eval(context)
        K = held[2:].reshape(2, 2)
        output.SetFromVector(-K @ (x - held[:2]))

    def _CalcFixedPoint(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._held_index).value()[:2])
