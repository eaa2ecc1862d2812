"""The quintic-time-scaled path of the tool as PiecewisePolynomials, and its knots.

A position task's path p(t) is exact: one degree-5 polynomial per segment. A
pose task's tool also turns, along the geodesic between the orientations of
consecutive points (a rotation about one world axis per segment) with the
same time scaling as the position; its path (the signal of
rr_arm.task.TaskSpace: positions, then the quaternion) is the cubic Hermite
spline through its exact values and rates on the check grid, within 1e-12 of
the geodesic. Its *design path* ξ(t) is exact again: the positions, and the
rotation the tool has turned through since the start (rad, world frame),
whose rate is the reference's angular velocity. The gains are designed along
ξ; the law tracks the path.
"""

import dataclasses
import math

import numpy as np
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.polynomial import Polynomial
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_KNOTS, MAX_PATH_DURATION, MIN_KNOT_PERIOD
from rr_arm.task import conjugate, exponential, quaternion_product, rotation_vector

# s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, ascending coefficients: rest to rest, zero velocity
# and acceleration at both ends.
QUINTIC_COEFFICIENTS = (0.0, 0.0, 0.0, 10.0, -15.0, 6.0)

# The path is checked against the workspace at this time spacing (s).
PATH_CHECK_SPACING = 1e-3


@dataclasses.dataclass
class TrajectoryConfig:
    # The goal (m): one value per task coordinate (arm.task_coordinates); the
    # path starts at the tracked point of the home pose.
    goal: list[float] = dataclasses.field(default_factory=lambda: [-0.5, 0.6])
    # Intermediate points [[x, y], ...] (m), visited in order. Each segment is a
    # rest-to-rest quintic; durations are in proportion to segment length.
    waypoints: list[list[float]] = dataclasses.field(default_factory=list)
    # The tool's orientation at the goal, for a task that tracks any of rx,
    # ry, rz: [roll, pitch, yaw] (rad) of the tool frame in the world (Drake's
    # RollPitchYaw); null holds the home orientation.
    goal_orientation: list[float] | None = None
    # The tool's orientation at each waypoint ([roll, pitch, yaw], rad), one
    # per waypoint; empty puts each on the geodesic from the home orientation
    # to the goal's, in proportion to the path's length up to it.
    waypoint_orientations: list[list[float]] = dataclasses.field(default_factory=list)
    # The time from the start to the goal (s).
    duration: float = 5.0
    # The time between knots (s); must divide duration.
    knot_period: float = 0.1
    # Whether to slow the whole path by one factor, to a whole number of knot
    # periods, until its nominal joint speeds lie within
    # controller.max_joint_speed and, on the dynamic plant, its nominal
    # torques within the torque limits: the tool then stays on its path and
    # arrives late, and the run says by how much (rr_arm.retiming).
    # simulation.duration grows by the same time.
    retime: bool = False


def check_timing(duration, knot_period, *, names=("trajectory.duration", "trajectory.knot_period")):
    """Raises unless a path's duration and knot period are within the bounds, as a scenario's.

    ``names`` are what the messages call the two (a scenario's fields, or
    the arguments of the Python API).
    """
    duration_name, period_name = names
    for field_name, value in ((duration_name, duration), (period_name, knot_period)):
        if not value > 0.0:
            raise RrArmError(f"{field_name}: must be positive (> 0), got {value}")
    if duration > MAX_PATH_DURATION:
        raise RrArmError(
            f"{duration_name}: must be at most {MAX_PATH_DURATION:g} s (the path is checked "
            f"every millisecond), got {float(duration)!r}"
        )
    if knot_period < MIN_KNOT_PERIOD:
        raise RrArmError(
            f"{period_name}: must be at least {MIN_KNOT_PERIOD:g} s (the path's check "
            f"spacing), got {float(knot_period)!r}"
        )
    knots = duration / knot_period
    if knots > MAX_KNOTS:
        raise RrArmError(
            f"{period_name}: {knot_period} s gives {knots:.3g} knots over "
            f"{duration_name} {duration} s; at most {MAX_KNOTS:g} are allowed, so "
            f"knot_period ≥ {duration / MAX_KNOTS:.3g} s"
        )
    knot_times(duration=duration, knot_period=knot_period)


def check_trajectory_config(config, *, task):
    """Raises RrArmError naming the trajectory field that is out of range.

    ``task`` is the arm's TaskSpace, whose coordinates the goal and the
    waypoints give.
    """
    check_timing(config.duration, config.knot_period)
    task.check_point("trajectory.goal", config.goal)
    for i, waypoint in enumerate(config.waypoints):
        task.check_point(f"trajectory.waypoints[{i}]", waypoint)
    orientations = [("trajectory.goal_orientation", config.goal_orientation)] + [
        (f"trajectory.waypoint_orientations[{i}]", value)
        for i, value in enumerate(config.waypoint_orientations)
    ]
    for field_name, value in orientations:
        if value is not None:
            task.check_orientation(field_name, value)
    if config.waypoint_orientations and len(config.waypoint_orientations) != len(config.waypoints):
        raise RrArmError(
            f"trajectory.waypoint_orientations: must hold one orientation per waypoint "
            f"({len(config.waypoints)}), or none, got {len(config.waypoint_orientations)}"
        )


def quintic_time_scaling(tau):
    """s(τ), ṡ(τ) and s̈(τ) of the quintic time scaling at τ ∈ [0, 1] (per unit τ)."""
    tau = np.asarray(tau, dtype=float)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    s_dot = 30 * tau**2 - 60 * tau**3 + 30 * tau**4
    s_ddot = 60 * tau - 180 * tau**2 + 120 * tau**3
    return s, s_dot, s_ddot


def segment_durations(*, points, duration):
    """Splits ``duration`` (s) over the straight segments in proportion to their lengths.

    Equal durations would make short segments slow and long ones fast; in
    proportion to length, every segment has the same average speed.
    """
    lengths = np.linalg.norm(np.diff(np.asarray(points, dtype=float), axis=0), axis=1)
    for index, length in enumerate(lengths):
        if length == 0.0:
            raise RrArmError(
                f"trajectory: point {index + 1} of the path (start, waypoints, goal) repeats "
                f"point {index} at {format_point(points[index])}; "
                f"each segment needs a positive length"
            )
    return duration * lengths / lengths.sum()


def make_cartesian_path(*, points, duration, durations=None):
    """The quintic-time-scaled straight-line path through ``points``, rest to rest.

    Each segment from points[i] to points[i + 1] is p(t) = a + (b − a) s(τ),
    τ = (t − t_i) / T_i, with the durations T_i in proportion to the segment
    lengths and summing to ``duration``. The result is exact: one degree-5
    polynomial per segment (local time, ascending coefficients). It holds the
    last point for t past the end, as Drake trajectories clamp time.

    Args:
        points: the start, the waypoints and the goal, each m task
            coordinates in metres.
        duration: the total time (s).
        durations: each segment's duration (s), summing to ``duration``;
            None for durations in proportion to the segments' lengths.

    Returns:
        An m×1 PiecewisePolynomial p(t) (m).
    """
    points = np.asarray(points, dtype=float)
    if durations is None:
        durations = segment_durations(points=points, duration=duration)
    breaks = np.concatenate([[0.0], np.cumsum(durations)])
    breaks[-1] = duration
    polynomials = []
    for a, b, T in zip(points[:-1], points[1:], durations, strict=True):
        delta = b - a
        rows = []
        for axis in range(len(delta)):
            coefficients = [
                c * delta[axis] / T**power for power, c in enumerate(QUINTIC_COEFFICIENTS)
            ]
            coefficients[0] = a[axis]
            rows.append([Polynomial(coefficients)])
        polynomials.append(np.array(rows, dtype=object))
    return PiecewisePolynomial(polynomials, breaks.tolist())


def make_path(config, *, start):
    """A position task's path from ``start`` (the home pose's tracked point) to the goal."""
    points = [np.asarray(start, dtype=float), *config.waypoints, config.goal]
    return make_cartesian_path(points=points, duration=config.duration)


def quaternion_of(rpy):
    """The unit quaternion (w, x, y, z) of a roll-pitch-yaw orientation (rad)."""
    q = RotationMatrix(RollPitchYaw(np.asarray(rpy, dtype=float))).ToQuaternion()
    return np.array([q.w(), q.x(), q.y(), q.z()])


def make_task_path(config, *, task, start):
    """The path and the design path of a TrajectoryConfig from the home pose's ``start`` signal.

    Args:
        config: the checked TrajectoryConfig.
        task: the arm's TaskSpace.
        start: the tool's signal at the home pose (TaskSpace.from_pose).

    Returns:
        (path, design_path): PiecewisePolynomials of the signal (rows
        ``task.signal_size``) and of ξ (m rows). For a task that tracks the
        point only both are p(t), the same object.
    """
    if task.tracks_point_only:
        path = make_path(config, start=start)
        return path, path
    start = np.asarray(start, dtype=float)
    positions = np.array([task.position(start), *config.waypoints, config.goal], dtype=float)
    quaternions = _orientations(config, positions, home=task.quaternion(start))
    # The rotation of each segment (world frame) and the rotation turned through at each point.
    turns = rotation_vector(quaternion_product(quaternions[1:], conjugate(quaternions[:-1])))
    turned = np.vstack([np.zeros(3), np.cumsum(turns, axis=0)])
    # A segment's length is sqrt(|Δp|² + |Δφ|²), metres and radians weighed as
    # Q = I weighs them: a turn in place takes time, as a move does.
    durations = segment_durations(points=np.hstack([positions, turned]), duration=config.duration)
    design_path = make_cartesian_path(
        points=np.hstack([positions, turned[:, task.rotation_rows]]),
        duration=config.duration,
        durations=durations,
    )
    position_path = make_cartesian_path(
        points=positions, duration=config.duration, durations=durations
    )
    knots = knot_times(duration=config.duration, knot_period=config.knot_period)
    times = check_times(duration=config.duration, knots=knots)
    breaks = np.array(position_path.get_segment_times())
    segment = np.clip(np.searchsorted(breaks, times, side="right") - 1, 0, len(turns) - 1)
    tau = (times - breaks[segment]) / np.diff(breaks)[segment]
    s, s_dot, _ = quintic_time_scaling(np.clip(tau, 0.0, 1.0))
    q = quaternion_product(exponential(s[:, None] * turns[segment]), quaternions[segment])
    omega = (s_dot / np.diff(breaks)[segment])[:, None] * turns[segment]
    # q̇ = ½ ω ⊗ q for the world angular velocity ω.
    q_dot = 0.5 * quaternion_product(np.hstack([np.zeros((len(times), 1)), omega]), q)
    values = np.hstack([position_path.vector_values(times).T, q])
    rates = np.hstack([position_path.derivative(1).vector_values(times).T, q_dot])
    path = PiecewisePolynomial.CubicHermite(times, values.T, rates.T)
    return path, design_path


def _orientations(config, positions, *, home):
    """The unit quaternion of the tool at each point: home, the waypoints', the goal's."""
    goal = home if config.goal_orientation is None else quaternion_of(config.goal_orientation)
    if np.dot(goal, home) < 0.0:
        goal = -goal
    if config.waypoint_orientations:
        given = [quaternion_of(rpy) for rpy in config.waypoint_orientations]
    else:
        lengths = np.linalg.norm(np.diff(positions, axis=0), axis=1)
        if not lengths.sum() > 0.0:
            lengths = np.ones_like(lengths)
        fractions = np.cumsum(lengths)[:-1] / lengths.sum()
        turn = rotation_vector(quaternion_product(goal, conjugate(home)))
        given = [quaternion_product(exponential(f * turn), home) for f in fractions]
    quaternions = [home]
    # Each on the hemisphere of the one before, so that the path's quaternion is continuous.
    for q in [*given, goal]:
        quaternions.append(q if np.dot(q, quaternions[-1]) >= 0.0 else -q)
    return np.array(quaternions)


def check_times(*, duration, knots, spacing=PATH_CHECK_SPACING):
    """Every ``spacing`` (s) from 0 to ``duration``, with the knot times merged in (s)."""
    count = max(2, math.ceil(duration / spacing) + 1)
    grid = np.linspace(0.0, duration, count)
    # A grid time within a nanosecond of a knot gives way to the knot itself.
    after = np.clip(np.searchsorted(knots, grid), 0, len(knots) - 1)
    before = np.clip(after - 1, 0, len(knots) - 1)
    nearest = np.minimum(np.abs(grid - knots[after]), np.abs(grid - knots[before]))
    return np.union1d(grid[nearest > 1e-9], knots)


def format_point(p, digits=6):
    """(x, y, …) with ``digits`` significant digits, for messages."""
    return "(" + ", ".join(f"{float(v):.{digits}g}" for v in p) + ")"


def knot_times(*, duration, knot_period):
    """The knot times k · knot_period from 0 to ``duration``, both included (s).

    Raises:
        RrArmError: knot_period does not divide duration.
    """
    count = duration / knot_period
    if count < 1.0 - 1e-9:
        raise RrArmError(
            f"trajectory.duration: must be at least trajectory.knot_period ({knot_period} s), "
            f"got {duration}",
            field=("trajectory.duration", "trajectory.knot_period"),
        )
    if abs(count - round(count)) > 1e-9 * max(1.0, count):
        raise RrArmError(
            f"trajectory.knot_period: {knot_period} s does not divide "
            f"trajectory.duration {duration} s into whole knots",
            field=("trajectory.duration", "trajectory.knot_period"),
        )
    # k · h, computed as Drake computes its periodic event times, so that the
    # controller's knot switches and these times are the same floats.
    return np.arange(round(count) + 1) * knot_period
