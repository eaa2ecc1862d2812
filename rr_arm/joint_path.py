"""The nominal joint path θ̄(t) along the Cartesian path p(t), and the checks it must pass.

The controller linearizes the arm at θ̄(t): at each knot, and along the whole
path for the finite-horizon synthesis and the feedforward. How θ̄ is found:

- an arm with a closed-form inverse (the shipped 2R, rr_arm.planar_2r)
  gives it, and it is checked here like any other;
- any other arm uses Drake's ``InverseKinematics`` (SNOPT, or IPOPT where
  SNOPT is missing) at every point of the check grid (every millisecond, and
  every knot time), each solve warm-started from the point before and
  minimizing ‖θ − θ_previous‖² subject to FK(θ) = p(t) in the task
  coordinates and the model's joint limits. A redundant arm (n > m) is so
  resolved by the smallest joint motion: to first order each step is
  θ̇ = J⁺ ṗ, the minimum-norm joint velocity, which is also what the
  feedforward uses. Between grid points θ̄(t) is the cubic Hermite spline
  through the solutions with those velocities.

Along the whole path θ̄ must stay inside the joint limits and keep the task
Jacobian's smallest singular value at or above ``arm.min_singular_value``.
"""

import math

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.errors import RrArmError
from rr_arm.trajectory import PATH_CHECK_SPACING, format_point, knot_times

# An IK solution must put the tracked point this close to the path (m).
IK_TOLERANCE = 1e-10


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


def check_times(*, duration, knots):
    """Every ``PATH_CHECK_SPACING`` from 0 to ``duration``, with the knot times merged in (s)."""
    count = max(2, math.ceil(duration / PATH_CHECK_SPACING) + 1)
    grid = np.linspace(0.0, duration, count)
    # A grid time within a nanosecond of a knot gives way to the knot itself.
    after = np.clip(np.searchsorted(knots, grid), 0, len(knots) - 1)
    before = np.clip(after - 1, 0, len(knots) - 1)
    nearest = np.minimum(np.abs(grid - knots[after]), np.abs(grid - knots[before]))
    return np.union1d(grid[nearest > 1e-9], knots)


class _InverseKinematics:
    """Drake's InverseKinematics for one point at a time, warm-started and continuous."""

    def __init__(self, kinematics, *, with_joint_limits=True):
        plant = kinematics.plant
        self._kinematics = kinematics
        self._with_joint_limits = with_joint_limits
        self._ik = InverseKinematics(plant, with_joint_limits=with_joint_limits)
        self._q = self._ik.q()
        self._rows = kinematics.task.rows
        self._position = self._ik.AddPositionConstraint(
            kinematics.end_effector_frame,
            np.zeros(3),
            plant.world_frame(),
            np.full(3, -np.inf),
            np.full(3, np.inf),
        )
        n = kinematics.num_joints
        self._prog = self._ik.get_mutable_prog()
        self._cost = self._prog.AddQuadraticErrorCost(np.eye(n), np.zeros(n), self._q)
        snopt = SnoptSolver()
        self._solver = snopt if snopt.available() and snopt.enabled() else IpoptSolver()
        self._options = SolverOptions()

    def solve(self, p, previous):
        """θ with FK(θ) = p nearest to ``previous`` (within the limits), or None."""
        lower, upper = np.full(3, -np.inf), np.full(3, np.inf)
        lower[self._rows] = p
        upper[self._rows] = p
        self._position.evaluator().UpdateLowerBound(lower)
        self._position.evaluator().UpdateUpperBound(upper)
        self._cost.evaluator().UpdateCoefficients(
            2.0 * np.eye(len(previous)), -2.0 * previous, previous @ previous
        )
        result = self._solver.Solve(self._prog, previous, self._options)
        if not result.is_success():
            return None
        theta = self._polish(result.GetSolution(self._q), p, previous)
        residual = np.linalg.norm(self._kinematics.forward(theta) - p)
        inside = not self._with_joint_limits or self._kinematics.limits_violation(theta) is None
        return theta if residual <= IK_TOLERANCE and inside else None

    def _polish(self, theta, p, previous):
        # The solver stops at its tolerances (~1e-6). These Gauss–Newton steps
        # θ ← θ_prev + J⁺ (p − FK(θ) + J (θ − θ_prev)) converge to the exact
        # minimum-motion solution: FK(θ) = p with θ − θ_prev in the row space
        # of J (no motion along J's null space that the cost does not pay for).
        for _ in range(6):
            J = self._kinematics.jacobian(theta)
            step = p - self._kinematics.forward(theta) + J @ (theta - previous)
            updated = previous + minimum_norm_joint_velocity(J, step)
            if np.linalg.norm(updated - theta) <= 1e-15:
                return updated
            theta = updated
        return theta


def _solve_along(kinematics, path, times):
    """IK at every time from the home pose on; returns the solutions and the first failure.

    Returns:
        (solutions for times[:i], i) where IK failed at times[i], or
        (solutions for every time, None).
    """
    ik = _InverseKinematics(kinematics)
    samples = [kinematics.home_joint_positions]
    for i, t in enumerate(times[1:], start=1):
        theta = ik.solve(path.value(t)[:, 0], samples[-1])
        if theta is None:
            return np.array(samples), i
        samples.append(theta)
    return np.array(samples), None


def _ik_failure(kinematics, path, time, previous):
    """The one-line error for an IK failure: the joint that would leave its limits, or reach."""
    p = path.value(time)[:, 0]
    where = f"p({time:.3f} s) = {format_point(p, 4)}"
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
    outside = (positions < kinematics.lower_limits - 1e-9) | (
        positions > kinematics.upper_limits + 1e-9
    )
    if outside.any():
        i = int(np.argmax(outside.any(axis=1)))
        joint = int(np.argmax(outside[i]))
        raise RrArmError(
            f"trajectory: the nominal joint path leaves {kinematics.joint_names[joint]}'s "
            f"limits [{kinematics.lower_limits[joint]:.6g}, "
            f"{kinematics.upper_limits[joint]:.6g}] at t = {times[i]:.3f} s, point "
            f"{format_point(path.value(times[i])[:, 0], 4)}, where it is "
            f"{positions[i, joint]:.6g}; move the goal or waypoints"
        )
    # σ_min(J)² is the smallest eigenvalue of the m×m J Jᵀ (m ≤ n).
    gram = jacobians @ np.swapaxes(jacobians, 1, 2)
    smallest = np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[:, 0], 0.0))
    if smallest.min() < min_singular_value:
        i = int(np.argmax(smallest < min_singular_value))
        raise RrArmError(
            f"trajectory: the nominal joint path comes too near a singularity at "
            f"t = {times[i]:.3f} s, point {format_point(path.value(times[i])[:, 0], 4)}: the "
            f"task Jacobian's smallest singular value is {smallest[i]:.3g} < "
            f"arm.min_singular_value {min_singular_value:g}; move the goal or waypoints"
        )


def solve_joint_path(*, kinematics, path, knot_period, min_singular_value, analytic=None):
    """The nominal joint path along ``path`` from the arm's home pose, checked on the grid.

    Args:
        kinematics: the nominal ArmKinematics; its home is where the path starts.
        path: p(t) (m), which must start at the home pose's tracked point.
        knot_period: the time between knots (s), whose times join the grid.
        min_singular_value: the singularity margin.
        analytic: a closed-form joint path to check and return (the 2R's), or
            None to solve Drake's InverseKinematics along the grid.

    Raises:
        RrArmError: the path does not start at the home pose, IK fails, or
            the path leaves the joint limits or the singularity margin.
    """
    start = kinematics.forward(kinematics.home_joint_positions)
    if path.rows() != len(start) or np.linalg.norm(path.value(0.0)[:, 0] - start) > 1e-9:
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
        positions = analytic.values(times)
    else:
        positions, failure = _solve_along(kinematics, path, times)
    jacobians = kinematics.jacobians(positions)
    # Where IK fails, what came before says why first: a path that runs into
    # a singularity is out of reach beyond it.
    check_joint_path(
        kinematics=kinematics,
        times=times[: len(positions)],
        positions=positions,
        jacobians=jacobians,
        path=path,
        min_singular_value=min_singular_value,
    )
    if failure is not None:
        raise _ik_failure(kinematics, path, times[failure], positions[-1])
    if analytic is not None:
        return analytic
    rates = minimum_norm_joint_velocities(jacobians, path.derivative(1).vector_values(times).T)
    return SampledJointPath(
        trajectory=PiecewisePolynomial.CubicHermite(times, positions.T, rates.T)
    )
