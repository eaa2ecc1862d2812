"""The quintic-time-scaled Cartesian path as an exact PiecewisePolynomial, and its knots.

This module must not use ``from __future__ import annotations``: the scenario
loader reads TrajectoryConfig's field types at run time.
"""

import dataclasses

import numpy as np
from pydrake.polynomial import Polynomial
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_KNOTS, MAX_PATH_DURATION, MIN_KNOT_PERIOD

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
    # The time from the start to the goal (s).
    duration: float = 5.0
    # The time between knots (s); must divide duration.
    knot_period: float = 0.1


def check_trajectory_config(config, *, task):
    """Raises RrArmError naming the trajectory field that is out of range.

    ``task`` is the arm's TaskSpace, whose coordinates the goal and the
    waypoints give.
    """
    for field_name in ("duration", "knot_period"):
        value = getattr(config, field_name)
        if not value > 0.0:
            raise RrArmError(f"trajectory.{field_name}: must be positive (> 0), got {value}")
    if config.duration > MAX_PATH_DURATION:
        raise RrArmError(
            f"trajectory.duration: must be at most {MAX_PATH_DURATION:g} s (the path is checked "
            f"every millisecond), got {float(config.duration)!r}"
        )
    if config.knot_period < MIN_KNOT_PERIOD:
        raise RrArmError(
            f"trajectory.knot_period: must be at least {MIN_KNOT_PERIOD:g} s (the path's check "
            f"spacing), got {float(config.knot_period)!r}"
        )
    knots = config.duration / config.knot_period
    if knots > MAX_KNOTS:
        raise RrArmError(
            f"trajectory.knot_period: {config.knot_period} s gives {knots:.3g} knots over "
            f"trajectory.duration {config.duration} s; at most {MAX_KNOTS:g} are allowed, so "
            f"knot_period ≥ {config.duration / MAX_KNOTS:.3g} s"
        )
    knot_times(duration=config.duration, knot_period=config.knot_period)
    task.check_point("trajectory.goal", config.goal)
    for i, waypoint in enumerate(config.waypoints):
        task.check_point(f"trajectory.waypoints[{i}]", waypoint)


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


def make_cartesian_path(*, points, duration):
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

    Returns:
        An m×1 PiecewisePolynomial p(t) (m).
    """
    points = np.asarray(points, dtype=float)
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
    """The TrajectoryConfig's path from ``start`` (the home pose's tracked point) to the goal."""
    points = [np.asarray(start, dtype=float), *config.waypoints, config.goal]
    return make_cartesian_path(points=points, duration=config.duration)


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
            f"got {duration}"
        )
    if abs(count - round(count)) > 1e-9 * max(1.0, count):
        raise RrArmError(
            f"trajectory.knot_period: {knot_period} s does not divide "
            f"trajectory.duration {duration} s into whole knots"
        )
    # k · h, computed as Drake computes its periodic event times, so that the
    # controller's knot switches and these times are the same floats.
    return np.arange(round(count) + 1) * knot_period
