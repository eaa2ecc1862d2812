"""The tracking laws as data, and the syntheses that make them.

Every law rr_arm runs is one affine law of the task error e(x, x0(t)),

    u = u0(t) − K(t) e(x, x0(t)) − k0(t),

the form of Drake's finite-horizon LQR result, x being the tool's measured
signal and x0 the reference signal (rr_arm.task.TaskSpace: for a position
task e = x − x0, for a pose task also the rotation vector of the tool's
orientation against the reference's). A ``TrackingLaw`` holds its
trajectories; a synthesis makes them from the nominal arm along the path and
the controller's weights:

- ``held_knot_law``, the report's: over [t_k, t_{k+1}) it holds the next knot,
  x0 = x̄_{k+1} = p(t_{k+1}) and K = K_{k+1}, Drake's LinearQuadraticRegulator
  at that knot; u0 = k0 = 0;
- ``path_law``: the same held gains on x0 = p(t), with u0 the nominal joint
  velocity J⁺ṗ (feedforward) or 0;
- ``finite_horizon_law``: Drake's FiniteHorizonLinearQuadraticRegulator
  along x0 = p(t), its result as it is.

``LAWS`` says which synthesis each valid (reference, feedforward, synthesis)
combination of the controller's config is, and is the one place that says
so. The systems that evaluate a TrackingLaw are in rr_arm.law_systems, and
rr_arm.controller.AddTrackingLaw builds them.
"""

import dataclasses

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.errors import RrArmError
from rr_arm.gains import (
    DESIGN_MODELS,
    KnotSchedule,
    NominalJointVelocity,
    check_design,
    check_gains,
    end_gains,
    finite_horizon_lqr,
    held_trajectories,
    make_finite_horizon_schedule,
    make_knot_schedule,
)
from rr_arm.law_parts import (
    constant,
    held,
    is_held,
    matrices_at,
    moved,
)
from rr_arm.limits import MAX_WEIGHT, MIN_WEIGHT, check_range, shown
from rr_arm.task import TaskSpace
from rr_arm.torque_law import JointStateSpace, torque_finite_horizon, torque_knot_schedule

# The systems that evaluate a law by time (rr_arm.law_systems) switch its
# held parts this far (s) from each knot time: half of it after the knot for a
# law applied continuously, whose integrator steps end at t_k and
# t_k + SWITCH_DELAY; half of it before the knot for a sampled law.
SWITCH_DELAY = 1e-9


@dataclasses.dataclass(frozen=True)
class TrackingLaw:
    """u = u0(t) − K(t) e(x, x0(t)) − k0(t), as trajectories from t = 0 (held beyond their end).

    A trajectory that is piecewise constant (a zero-order hold, degree 0) is
    a *held* part of the law. With a ``switch_period`` h its segments are the
    knot intervals [k·h, (k+1)·h) and the law switches them as events at the
    knot times, so that no integrator step straddles a switch; without one
    (Drake's discrete-time finite-horizon gains) they are evaluated by time
    like every other part.

    Attributes:
        x0: the reference signal, (signal size)×1 (m, and a pose task's
            quaternion).
        u0: the nominal command, n×1 (rad/s or m/s).
        K: the gain, n×m (rad/s per m or per rad).
        k0: the affine term, n×1 (rad/s).
        switch_period: h (s), or None.
        schedule: the KnotSchedule of the law's gains at the knots, for the
            closed-loop rates and the sampling margins.
        task: the TaskSpace whose error e the law feeds back (for a law on
            the joint state, rr_arm.torque_law.JointStateSpace).
        signal_name: what the measured signal x is, the name of the law
            system's input port: ee_position, or joint_state.
        command_name: what u is, the name of its output port:
            joint_velocity_command, or joint_torque_command.
    """

    x0: PiecewisePolynomial
    u0: PiecewisePolynomial
    K: PiecewisePolynomial
    k0: PiecewisePolynomial
    switch_period: float | None
    schedule: KnotSchedule
    task: TaskSpace
    signal_name: str = "ee_position"
    command_name: str = "joint_velocity_command"

    @property
    def num_task_coordinates(self):
        return self.K.cols()

    @property
    def num_joints(self):
        return self.u0.rows()

    def parts(self):
        """(name, trajectory) of x0, u0, K and k0, in that order."""
        return [(name, getattr(self, name)) for name in ("x0", "u0", "K", "k0")]

    def with_held_parts_moved(self, offset):
        """This law with every held part switching ``offset`` seconds after its break times.

        For the implementations that evaluate the law by time (see
        rr_arm.law_systems): a positive offset switches just after the knot,
        a negative one just before it. Made once per law and offset.
        """
        return self.derived(
            ("moved", offset),
            lambda law: dataclasses.replace(
                law, **{name: moved(part, offset) for name, part in law.parts() if is_held(part)}
            ),
        )

    def sampled(self):
        """The law a sampled controller evaluates by time: held parts switching just before knots.

        A sample at t_k sees the new knot even if its time is an ulp early.
        Made once per law.
        """
        return self.derived(
            "sampled",
            lambda law: dataclasses.replace(
                law.with_held_parts_moved(-0.5 * SWITCH_DELAY), switch_period=None
            ),
        )

    def derived(self, key, make):
        """``make(self)``, made once for this law: a form of it that an evaluator builds from.

        A law is data that does not change; the trajectories an
        implementation makes from it (moved switches, a C++ system's terms)
        are kept with it, so that every diagram built from one law shares
        them (a sweep's cases, say).
        """
        # A frozen dataclass's __dict__ takes what is not one of its fields.
        forms = self.__dict__.setdefault("_derived", {})
        if key not in forms:
            forms[key] = make(self)
        return forms[key]

    def reference(self, times):
        """x0 at each of ``times`` (N×(signal size))."""
        return self.x0.vector_values(times).T

    def command(self, times, x):
        """u at each of ``times`` for the measured signals ``x``: N×n, vectorized.

        At a break time t a held part takes its new value (right-continuous),
        as the law's events leave it at t.
        """
        K = matrices_at(self.K, times)
        error = self.task.error(x, self.reference(times))[:, :, None]
        return (
            self.u0.vector_values(times).T - (K @ error)[:, :, 0] - self.k0.vector_values(times).T
        )


def _next_knot_held(schedule, values):
    """``values`` (one per knot) held over each knot interval at the next knot's.

    Over [t_k, t_{k+1}) it is values[k + 1]; after the last knot, the last.
    """
    count = len(schedule.times)
    return held(schedule.times, np.asarray(values)[np.minimum(np.arange(count) + 1, count - 1)])


def weights(config, *, num_task_coordinates, num_joints):
    """Q (m×m) and R (n×n) of a checked ControllerConfig, as arrays (I where null).

    Each is made symmetric to the last bit (the check allows rounding), as
    Drake's solvers check symmetry with an absolute tolerance.
    """
    Q = np.eye(num_task_coordinates) if config.Q is None else np.array(config.Q, dtype=float)
    R = np.eye(num_joints) if config.R is None else np.array(config.R, dtype=float)
    return 0.5 * (Q + Q.T), 0.5 * (R + R.T)


@dataclasses.dataclass(frozen=True)
class Nominal:
    """What a synthesis designs a law from: the nominal arm along its path, and the weights.

    Attributes:
        path: the reference signal x̄(t) (p(t) for a position task), from t = 0.
        design_path: ξ(t), m×1, whose rate is the task velocity (the path
            itself for a position task).
        kinematics: the *nominal* ArmKinematics, whose Jacobian designs the
            gains.
        joint_path: the nominal joint path θ̄(t) along the path.
        knot_period: the time between knots h (s).
        Q: the m×m state weight, as an array (weights).
        R: the n×n command weight, as an array.
        plant: the nominal arm's dynamic plant, for a law on its dynamics
            (rr_arm.torque_law); None on the kinematic plant.
    """

    path: PiecewisePolynomial
    design_path: PiecewisePolynomial
    kinematics: object
    joint_path: object
    knot_period: float
    Q: np.ndarray
    R: np.ndarray
    plant: object = None

    def knot_schedule(self, design_model):
        """Drake's LQR at every knot (rr_arm.gains.make_knot_schedule)."""
        return make_knot_schedule(
            path=self.path,
            kinematics=self.kinematics,
            joint_path=self.joint_path,
            Q=self.Q,
            R=self.R,
            design_model=design_model,
            knot_period=self.knot_period,
        )


def held_knot_law(config, nominal):
    """The report's law: u = −K_{k+1} (x − x̄_{k+1}) over [t_k, t_{k+1})."""
    schedule = nominal.knot_schedule(config.design_model)
    return _held_gain_law(
        schedule, x0=_next_knot_held(schedule, schedule.points), task=nominal.kinematics.task
    )


def path_law(config, nominal):
    """The path itself with the held knot's gain: u = u_ff(t) − K_{k+1} (x − p(t)).

    u_ff is the nominal joint velocity J(θ̄(t))⁺ ξ̇(t) with feedforward (a
    cubic spline through its values every millisecond, see
    NominalJointVelocity.spline), else 0.
    """
    schedule = nominal.knot_schedule(config.design_model)
    u0 = None
    if config.feedforward:
        feedforward = NominalJointVelocity(
            path=nominal.design_path, kinematics=nominal.kinematics, joint_path=nominal.joint_path
        )
        u0 = feedforward.spline(nominal.knot_period)
    return _held_gain_law(schedule, x0=nominal.path, u0=u0, task=nominal.kinematics.task)


def _held_gain_law(schedule, *, x0, task, u0=None):
    """A law with the next knot's LQR gain held over each knot interval, and k0 = 0.

    ``u0`` None is zero.
    """
    zero = constant(np.zeros((schedule.gains.shape[1], 1)))
    return TrackingLaw(
        x0=x0,
        u0=zero if u0 is None else u0,
        K=_next_knot_held(schedule, schedule.gains),
        k0=zero,
        switch_period=schedule.knot_period,
        schedule=schedule,
        task=task,
    )


def torque_knot_law(config, nominal):
    """The law on the arm's dynamics: τ = τ̄(t) − K_{k+1} (x − x̄(t)), x = [θ, θ̇].

    Drake's LQR of the nominal plant's linearization at every knot, held
    as path_law holds its gains (rr_arm.torque_law.torque_knot_schedule); τ̄,
    the nominal inverse dynamics, is fed forward with ``feedforward``;
    without, the law holds the path by feedback alone (u0 = 0), against
    gravity too.
    """
    schedule, state, torque = torque_knot_schedule(config, nominal)
    n = nominal.kinematics.num_joints
    zero = constant(np.zeros((n, 1)))
    return TrackingLaw(
        x0=state,
        u0=torque if config.feedforward else zero,
        K=_next_knot_held(schedule, schedule.gains),
        k0=zero,
        switch_period=schedule.knot_period,
        schedule=schedule,
        task=JointStateSpace(n, integral=config.integral_weight is not None),
        signal_name="joint_state" if config.integral_weight is None else "joint_state_and_integral",
        command_name="joint_torque_command",
    )


def torque_finite_horizon_law(config, nominal):
    """The law on the arm's dynamics from Drake's finite-horizon LQR of the nominal plant.

    rr_arm.torque_law.torque_finite_horizon: u = u0(t) − K(t) (x − x0(t)) −
    k0(t), Drake's result as it is, x = [θ, θ̇].
    """
    schedule, result = torque_finite_horizon(config, nominal)
    n = nominal.kinematics.num_joints
    return TrackingLaw(
        x0=result.x0,
        u0=result.u0 if config.feedforward else constant(np.zeros((n, 1))),
        K=result.K,
        k0=result.k0,
        switch_period=None,
        schedule=schedule,
        task=JointStateSpace(n),
        signal_name="joint_state",
        command_name="joint_torque_command",
    )


def finite_horizon_law(config, nominal):
    """Drake's finite-horizon LQR along ξ(t); see rr_arm.gains.finite_horizon_lqr.

    Its K(t) and k0(t) act on deviations from ξ(t), which are the task
    error e(x, x̄(t)) to first order; the law applies them to e, with x0 the
    reference signal x̄(t) (for a position task ξ is x̄ itself). A
    discrete-time result's K[n] and k0[n] are held between their sample
    times, by time.
    """
    result = finite_horizon_lqr(
        path=nominal.design_path,
        kinematics=nominal.kinematics,
        joint_path=nominal.joint_path,
        Q=nominal.Q,
        R=nominal.R,
        knot_period=nominal.knot_period,
        Qf=None if config.Qf is None else np.array(config.Qf, dtype=float),
        design_model=config.design_model,
        feedforward=config.feedforward,
    )
    K, k0 = held_trajectories(result)
    knots = {name: getattr(nominal, name) for name in ("path", "kinematics", "joint_path")}
    return TrackingLaw(
        x0=nominal.path,
        u0=result.u0,
        K=K,
        k0=k0,
        switch_period=None,
        schedule=make_finite_horizon_schedule(
            result=result, **knots, knot_period=nominal.knot_period
        ),
        task=nominal.kinematics.task,
    )


# (reference, feedforward, synthesis) → the synthesis of its law, a function
# of (config, Nominal) that returns a TrackingLaw: the valid combinations of
# the controller's config, defined once.
LAWS = {
    ("knots", False, "knot_lqr"): held_knot_law,
    ("continuous", False, "knot_lqr"): path_law,
    ("continuous", True, "knot_lqr"): path_law,
    ("continuous", False, "finite_horizon"): finite_horizon_law,
    ("continuous", True, "finite_horizon"): finite_horizon_law,
}
# What a law commands: the joint velocities (every law of LAWS) or the joint
# torques (rr_arm.torque_law).
COMMANDS = ("joint_velocity", "joint_torque")
# What the law drives the tip towards: the held knot (the report), or p(t).
REFERENCES = tuple(dict.fromkeys(reference for reference, _, _ in LAWS))
# How the gains are made: Drake's LQR per knot, or Drake's finite-horizon LQR.
SYNTHESES = tuple(dict.fromkeys(synthesis for _, _, synthesis in LAWS))


def check_law_config(config, *, num_task_coordinates, num_joints=None):
    """Raises RrArmError naming the first field of the law's config that is out of range.

    Q and Qf must be m×m and R n×n for an arm with m task coordinates and n
    joints (R square when ``num_joints`` is None); the combination of
    reference, feedforward and synthesis must be one of LAWS. Whether Q
    suits the design model is the synthesis's to check (check_design).
    """
    m, n = num_task_coordinates, num_joints
    check_combination(config)
    if config.design_model not in DESIGN_MODELS:
        raise RrArmError(
            f"controller.design_model: must be one of {', '.join(DESIGN_MODELS)}, "
            f"got {shown(config.design_model)}"
        )
    check_range(
        "controller.velocity_weight", config.velocity_weight, MIN_WEIGHT, MAX_WEIGHT, unit="s²/rad²"
    )
    if config.integral_weight is not None:
        check_range(
            "controller.integral_weight",
            config.integral_weight,
            MIN_WEIGHT,
            MAX_WEIGHT,
            unit="1/(rad·s)²",
        )
        if config.command != "joint_torque":
            raise RrArmError(
                "controller.integral_weight: needs command: joint_torque (the integral "
                "of the joint error is the torque law's)",
                field="controller.integral_weight",
            )
    tracked = f"one row and column per task coordinate, {m} here"
    if config.Q is not None:
        _check_matrix("controller.Q", config.Q, m, tracked, definite=False)
    if config.R is not None:
        joints = "one row and column per joint" + ("" if n is None else f", {n} here")
        _check_matrix("controller.R", config.R, n, joints, definite=True)
    if config.Qf is not None:
        _check_matrix("controller.Qf", config.Qf, m, tracked, definite=False)


def _check_matrix(name, matrix, size, what, *, definite):
    try:
        M = np.array(matrix, dtype=float)
    except (TypeError, ValueError, OverflowError):
        shape = "a square" if size is None else f"a {size}×{size}"
        raise RrArmError(f"{name}: must be {shape} matrix of numbers") from None
    if size is None and (M.ndim != 2 or M.shape[0] != M.shape[1] or not M.size):
        raise RrArmError(f"{name}: must be a square matrix ({what}), got shape {M.shape}")
    if size is not None and M.shape != (size, size):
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


def check_combination(config):
    """Raises unless the command, reference, feedforward and synthesis name a law.

    A law on joint velocities is one of LAWS; one on joint torques
    (rr_arm.torque_law) tracks the path itself (reference: continuous) with
    Drake's LQR at every knot, for now.
    """
    if config.command not in COMMANDS:
        raise RrArmError(
            f"controller.command: must be one of {', '.join(COMMANDS)}, got {shown(config.command)}"
        )
    if config.command == "joint_torque":
        if config.reference != "continuous":
            raise RrArmError(
                f"controller.reference: command: joint_torque needs reference: continuous, "
                f"got {shown(config.reference)}"
            )
        if config.synthesis not in SYNTHESES:
            raise RrArmError(
                f"controller.synthesis: must be one of {', '.join(SYNTHESES)}, "
                f"got {shown(config.synthesis)}"
            )
        if config.synthesis == "finite_horizon" and config.integral_weight is not None:
            raise RrArmError(
                "controller.integral_weight: needs synthesis: knot_lqr (Drake's finite-horizon "
                "LQR linearizes the plant itself, which has no integral state)",
                field="controller.integral_weight",
            )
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
    if config.feedforward and not any(
        feedforward for reference, feedforward, _ in LAWS if reference == config.reference
    ):
        raise RrArmError(
            f"controller.feedforward: true needs controller.reference: continuous "
            f"(a held knot has no nominal velocity to feed forward), got reference: "
            f"{config.reference}"
        )
    references = [
        reference
        for reference, feedforward, synthesis in LAWS
        if (feedforward, synthesis) == (config.feedforward, config.synthesis)
    ]
    raise RrArmError(
        f"controller.synthesis: {config.synthesis} needs controller.reference: "
        f"{' or '.join(references)}, got reference: {config.reference}"
    )


def synthesize(
    config, *, path, kinematics, joint_path, knot_period, design_path=None, dynamic_plant=None
):
    """The TrackingLaw that a checked ControllerConfig names, with its gains checked.

    Args:
        config: the ControllerConfig (rr_arm.controller), checked.
        path: the reference signal (p(t) for a position task), from t = 0.
        kinematics: the *nominal* ArmKinematics, whose Jacobian designs the
            gains.
        joint_path: the nominal joint path θ̄(t) along the path.
        knot_period: the time between knots (s).
        design_path: ξ(t) (rr_arm.trajectory.make_task_path); None for a
            position task's, the path itself.
        dynamic_plant: the nominal arm's dynamic plant, which a law on the
            arm's dynamics (``command: joint_torque``) is designed on.

    Raises:
        RrArmError: a field of the config out of range (check_law_config),
            a Q that leaves a mode undetectable (check_design), weights that
            give a degenerate or too stiff a loop (check_gains), or Drake's
            LQR failing.
    """
    m, n = kinematics.num_task_coordinates, kinematics.num_joints
    check_law_config(config, num_task_coordinates=m, num_joints=n)
    Q, R = weights(config, num_task_coordinates=m, num_joints=n)
    nominal = Nominal(
        path=path,
        design_path=path if design_path is None else design_path,
        kinematics=kinematics,
        joint_path=joint_path,
        knot_period=float(knot_period),
        Q=Q,
        R=R,
        plant=dynamic_plant,
    )
    if config.command == "joint_torque":
        if config.synthesis == "finite_horizon":
            return torque_finite_horizon_law(config, nominal)
        return torque_knot_law(config, nominal)
    check_design(Q=Q, design_model=config.design_model)
    if config.synthesis == "finite_horizon":
        # Before Drake's finite-horizon solver integrates a Riccati equation
        # that is as stiff as the loop.
        ends = end_gains(
            Q=Q,
            R=R,
            design_model=config.design_model,
            kinematics=kinematics,
            joint_path=joint_path,
            duration=path.end_time(),
            knot_period=knot_period,
        )
        check_gains(ends, synthesis=config.synthesis)
    law = LAWS[(config.reference, config.feedforward, config.synthesis)](config, nominal)
    if config.synthesis != "finite_horizon":
        # The knot syntheses' schedule holds the knot LQR gains themselves.
        check_gains(law.schedule.ends(), synthesis=config.synthesis)
    return law
