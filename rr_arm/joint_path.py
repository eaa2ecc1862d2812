"""The nominal joint path θ̄(t) along the Cartesian path p(t), and the checks it must pass.

The controller linearizes the arm at θ̄(t): at each knot, and along the whole
path for the finite-horizon synthesis and the feedforward. How θ̄ is found:

- an arm with a closed-form inverse (the shipped 2R, rr_arm.planar_2r)
  gives it, and it is checked here like any other;
- any other arm follows the minimum-norm joint velocity, θ̇ = J(θ)⁺ ξ̇(t)
  (ξ̇ the task velocity along the path; for a redundant arm, n > m, the
  smallest joint motion that moves the tool along it, which is also what
  the feedforward commands): a classical Runge–Kutta step every
  SOLVE_SPACING (and at every knot), each end projected back onto the path
  by Gauss–Newton steps θ ← θ − J⁺ e(FK(θ), p(t)) until the task error is
  within IK_TOLERANCE. Only where those steps fail or leave the joint limits
  does Drake's ``InverseKinematics`` (SNOPT, or IPOPT where SNOPT is
  missing) solve the point, nearest the step's prediction, and the steps
  polish its answer. Between the points θ̄(t) is the cubic Hermite spline
  through them with the rates J⁺ ξ̇ there: positions and rates of one flow,
  so the feedforward integrates to θ̄.

Along the whole path θ̄ must stay inside the joint limits and keep the task
Jacobian's smallest singular value at or above ``arm.min_singular_value``.
"""

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.errors import RrArmError
from rr_arm.joint_checks import outside_limits, smallest_singular_values
from rr_arm.trajectory import check_times, format_point, knot_times

# An IK solution must put the tracked point this close to the path (m).
IK_TOLERANCE = 1e-10
# The spacing of the points solved for (s; the knots join them). The checks
# run on the spline through them every millisecond.
SOLVE_SPACING = 0.005


def minimum_norm_joint_velocity(J, velocity):
    """θ̇ = J⁺ v = Jᵀ (J Jᵀ)⁻¹ v: the smallest joint velocity that moves the point at v."""
    J = np.asarray(J, dtype=float)
    if J.shape[0] == J.shape[1]:
        return np.linalg.solve(J, velocity)
    return J.T @ np.linalg.solve(J @ J.T, velocity)


def minimum_norm_joint_velocities(J, velocities):
    """minimum_norm_joint_velocity for each of N Jacobians (N×m×n) and velocities (N×m)."""
    J = np.asarray(J, dtype=float)
    v = np.asarray(velocities, dtype=float)[:, :, None]
    if J.shape[1] == J.shape[2]:
        return np.linalg.solve(J, v)[:, :, 0]
    Jt = np.swapaxes(J, 1, 2)
    return (Jt @ np.linalg.solve(J @ Jt, v))[:, :, 0]


class SampledJointPath:
    """θ̄(t) as the cubic Hermite spline through IK solutions on the check grid.

    Args:
        trajectory: the PiecewisePolynomial θ̄(t) (n×1).
    """

    def __init__(self, *, trajectory):
        self.trajectory = trajectory

    def value(self, time):
        """θ̄(t) (rad or m)."""
        return self.trajectory.value(time)[:, 0]

    def values(self, times):
        """θ̄ at each of ``times`` (N×n, rad or m)."""
        return self.trajectory.vector_values(np.asarray(times, dtype=float)).T


# The most Gauss–Newton steps at one point before Drake's InverseKinematics is asked.
_MAX_STEPS = 8


def _project(kinematics, p, theta):
    """Gauss–Newton steps θ ← θ − J⁺ e from ``theta`` onto the point ``p``, or None.

    Each step is the smallest joint motion that removes the task error to
    first order. None unless the error comes within IK_TOLERANCE.
    """
    error_of = kinematics.task.error
    for _ in range(_MAX_STEPS):
        signal, J = kinematics.forward_and_jacobian(theta)
        error = error_of(signal, p)
        size = np.linalg.norm(error)
        if size <= 1e-3 * IK_TOLERANCE:
            return theta
        theta = theta - minimum_norm_joint_velocity(J, error)
        if not np.isfinite(theta).all():
            return None
    signal = kinematics.forward(theta)
    return theta if np.linalg.norm(error_of(signal, p)) <= IK_TOLERANCE else None


class _InverseKinematics:
    """Joint positions at a point near a guess: Gauss–Newton steps, else Drake's IK."""

    def __init__(self, kinematics, *, with_joint_limits=True):
        self._kinematics = kinematics
        self._with_joint_limits = with_joint_limits
        snopt = SnoptSolver()
        self._solver = snopt if snopt.available() and snopt.enabled() else IpoptSolver()
        self._options = SolverOptions()

    def solve(self, p, guess):
        """θ with FK(θ) = p near ``guess`` (within the limits), or None.

        Drake's IK is asked only where the steps do not converge: a point
        they reach outside the joint limits is where the path leaves them.
        """
        theta = _project(self._kinematics, p, guess)
        if theta is None:
            theta = self._drake_ik(p, guess)
            theta = None if theta is None else _project(self._kinematics, p, theta)
        return theta if theta is not None and self._inside(theta) else None

    def _inside(self, theta):
        return not self._with_joint_limits or self._kinematics.limits_violation(theta) is None

    def _drake_ik(self, p, guess):
        """Drake's InverseKinematics nearest ``guess`` for the positions (and full orientation)."""
        kinematics = self._kinematics
        ik = InverseKinematics(kinematics.plant, with_joint_limits=self._with_joint_limits)
        # A subset of the rotations is left to the Gauss–Newton steps that follow.
        kinematics.task.add_ik_constraints(
            ik, plant=kinematics.plant, frame=kinematics.end_effector_frame, signal=p
        )
        prog = ik.get_mutable_prog()
        prog.AddQuadraticErrorCost(np.eye(len(guess)), guess, ik.q())
        result = self._solver.Solve(prog, guess, self._options)
        return result.GetSolution(ik.q()) if result.is_success() else None


def _solve_along(kinematics, path, velocity, times):
    """θ̄ and its rates at every time from the home pose on, and where no solution was found.

    A step that finds none is taken again in ten, so that a failure is
    placed within a tenth of the spacing and the checks see what came
    before it.

    Args:
        velocity: ξ̇(t), the task velocity.

    Returns:
        (times, positions, rates, failure): the times solved, the joint
        positions and rates J⁺ ξ̇ there, and the time where no solution was
        found, or None.
    """
    ik = _InverseKinematics(kinematics)

    def rate(theta, task_velocity):
        return minimum_norm_joint_velocity(kinematics.jacobian(theta), task_velocity)

    def step(theta, theta_rate, t0, t1):
        h = t1 - t0
        middle, end = velocity.vector_values([t0 + 0.5 * h, t1]).T
        k2 = rate(theta + 0.5 * h * theta_rate, middle)
        k3 = rate(theta + 0.5 * h * k2, middle)
        k4 = rate(theta + h * k3, end)
        predicted = theta + h / 6.0 * (theta_rate + 2.0 * k2 + 2.0 * k3 + k4)
        return ik.solve(path.value(t1)[:, 0], predicted)

    solved = [times[0]]
    positions = [kinematics.home_joint_positions]
    rates = [rate(positions[0], velocity.value(times[0])[:, 0])]
    for t1 in times[1:]:
        theta = step(positions[-1], rates[-1], solved[-1], t1)
        targets = [t1] if theta is not None else np.linspace(solved[-1], t1, 11)[1:]
        for t in targets:
            if theta is None:
                theta = step(positions[-1], rates[-1], solved[-1], t)
            if theta is None:
                return np.array(solved), np.array(positions), np.array(rates), t
            solved.append(t)
            positions.append(theta)
            rates.append(rate(theta, velocity.value(t)[:, 0]))
            theta = None
    return np.array(solved), np.array(positions), np.array(rates), None


def _ik_failure(kinematics, path, time, previous):
    """The one-line error for an IK failure: the joint that would leave its limits, or reach."""
    p = path.value(time)[:, 0]
    where = f"p({time:.3f} s) = {format_point(kinematics.task.position(p), 4)}"
    unlimited = _InverseKinematics(kinematics, with_joint_limits=False).solve(p, previous)
    joint = None if unlimited is None else kinematics.limits_violation(unlimited)
    if joint is not None:
        return RrArmError(
            f"trajectory: the nominal joint path leaves {kinematics.joint_names[joint]}'s "
            f"limits [{kinematics.lower_limits[joint]:.6g}, {kinematics.upper_limits[joint]:.6g}] "
            f"at {where}, where it would be {unlimited[joint]:.6g}; move the goal or waypoints"
        )
    return RrArmError(
        f"trajectory: Drake's InverseKinematics found no joint positions within the joint "
        f"limits that reach {where} from θ = {format_point(previous, 4)}; the point may be out "
        f"of reach: move the goal or waypoints"
    )


def check_joint_path(*, kinematics, times, positions, jacobians, path, min_singular_value):
    """Raises if θ̄ leaves the joint limits or the singularity margin anywhere on the grid.

    Raises:
        RrArmError: naming the time, the point and what is wrong.
    """
    outside = outside_limits(kinematics, positions)
    if outside.any():
        i = int(np.argmax(outside.any(axis=1)))
        joint = int(np.argmax(outside[i]))
        raise RrArmError(
            f"trajectory: the nominal joint path leaves {kinematics.joint_names[joint]}'s "
            f"limits [{kinematics.lower_limits[joint]:.6g}, "
            f"{kinematics.upper_limits[joint]:.6g}] at t = {times[i]:.3f} s, point "
            f"{format_point(kinematics.task.position(path.value(times[i])[:, 0]), 4)}, where it is "
            f"{positions[i, joint]:.6g}; move the goal or waypoints"
        )
    smallest = smallest_singular_values(jacobians)
    if smallest.min() < min_singular_value:
        i = int(np.argmax(smallest < min_singular_value))
        raise RrArmError(
            f"trajectory: the nominal joint path comes too near a singularity at "
            f"t = {times[i]:.3f} s, point "
            f"{format_point(kinematics.task.position(path.value(times[i])[:, 0]), 4)}: the "
            f"task Jacobian's smallest singular value is {smallest[i]:.3g} < "
            f"arm.min_singular_value {min_singular_value:g}; move the goal or waypoints"
        )


def solve_joint_path(
    *, kinematics, path, knot_period, min_singular_value, analytic=None, design_path=None
):
    """The nominal joint path along ``path`` from the arm's home pose, checked on the grid.

    Args:
        kinematics: the nominal ArmKinematics; its home is where the path starts.
        path: p(t) (m), which must start at the home pose's tracked point.
        knot_period: the time between knots (s), whose times join the grid.
        min_singular_value: the singularity margin.
        analytic: a closed-form joint path to check and return (the 2R's), or
            None to solve it along the grid.
        design_path: the path's ξ(t), whose rate is the task velocity
            (rr_arm.trajectory.make_task_path); None for a position task's,
            ``path`` itself.

    Raises:
        RrArmError: the path does not start at the home pose, IK fails, or
            the path leaves the joint limits or the singularity margin.
    """
    start = kinematics.forward(kinematics.home_joint_positions)
    if (
        path.rows() != len(start)
        or np.linalg.norm(kinematics.task.error(path.value(0.0)[:, 0], start)) > 1e-9
    ):
        raise RrArmError(
            f"path: must start at the home pose's tracked point {format_point(start)} "
            f"(m = {len(start)} rows), got {path.rows()} rows starting at "
            f"{format_point(path.value(0.0)[:, 0])}"
        )
    home = kinematics.home_joint_positions
    smallest = np.linalg.svd(kinematics.jacobian(home), compute_uv=False).min()
    if not smallest >= min_singular_value:
        raise RrArmError(
            f"arm.home: the home pose {format_point(home)} is too near a singularity: the task "
            f"Jacobian's smallest singular value there is {smallest:.3g} < "
            f"arm.min_singular_value {min_singular_value:g}; choose another home"
        )
    duration = path.end_time()
    knots = knot_times(duration=duration, knot_period=knot_period)
    times = check_times(duration=duration, knots=knots)
    failure = None
    if analytic is not None:
        joint_path = analytic
    else:
        solve_times = check_times(duration=duration, knots=knots, spacing=SOLVE_SPACING)
        velocity = (path if design_path is None else design_path).derivative(1)
        solved, solutions, rates, failure = _solve_along(kinematics, path, velocity, solve_times)
        times = np.union1d(times[times <= solved[-1]], solved)
        if len(solved) < 2:
            # Failed at the first step: the home pose, held.
            solved, solutions = [0.0, 1.0], np.vstack([solutions] * 2)
            rates = np.zeros_like(solutions)
        joint_path = SampledJointPath(
            trajectory=PiecewisePolynomial.CubicHermite(solved, solutions.T, rates.T)
        )
    positions = joint_path.values(times)
    # Where no solution is found, what came before says why first: a path
    # that runs into a singularity is out of reach beyond it.
    check_joint_path(
        kinematics=kinematics,
        times=times,
        positions=positions,
        jacobians=kinematics.jacobians(positions),
        path=path,
        min_singular_value=min_singular_value,
    )
    if failure is not None:
        raise _ik_failure(kinematics, path, failure, solutions[-1])
    return joint_path
