"""The parts a law is made of: trajectories held between knots, constants, scaled copies.

A TrackingLaw's x0, u0, K and k0 are Drake PiecewisePolynomials; those that
are piecewise constant (a zero-order hold, degree 0, more than one segment)
are its *held* parts, which the law systems switch at the knot times
(rr_arm.laws, rr_arm.law_systems).
"""

import numpy as np
from pydrake.trajectories import PiecewisePolynomial


def is_held(trajectory):
    """Whether a trajectory is piecewise constant with more than one segment."""
    return (
        isinstance(trajectory, PiecewisePolynomial)
        and trajectory.get_number_of_segments() > 1
        and all(
            trajectory.getSegmentPolynomialDegree(i) == 0
            for i in range(trajectory.get_number_of_segments())
        )
    )


def is_zero(trajectory):
    """Whether a trajectory is one constant segment of zeros."""
    return (
        isinstance(trajectory, PiecewisePolynomial)
        and trajectory.get_number_of_segments() == 1
        and trajectory.getSegmentPolynomialDegree(0) == 0
        and not trajectory.value(trajectory.start_time()).any()
    )


def held_values(trajectory):
    """The value of each segment of a held trajectory, (segments)×rows×cols."""
    return matrices_at(trajectory, np.array(trajectory.get_segment_times()[:-1]))


def held(breaks, values):
    """The zero-order hold of one value per break (N×rows or N×rows×cols) as one trajectory.

    PiecewisePolynomial.ZeroOrderHold, given the values as one array: a
    matrix-valued one is held by its column-major entries and reshaped.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim == 2:
        return PiecewisePolynomial.ZeroOrderHold(breaks, values.T)
    count, rows, cols = values.shape
    entries = values.transpose(0, 2, 1).reshape(count, rows * cols)
    trajectory = PiecewisePolynomial.ZeroOrderHold(breaks, entries.T)
    trajectory.Reshape(rows, cols)
    return trajectory


def moved(trajectory, offset):
    """A held trajectory with its breaks (but the first) ``offset`` seconds later."""
    breaks = np.array(trajectory.get_segment_times()) + offset
    breaks[0] = trajectory.start_time()
    values = held_values(trajectory)
    return held(breaks, [*values, values[-1]])


def matrices_at(trajectory, times):
    """A matrix trajectory's values at each of ``times``, N×rows×cols."""
    rows, cols = trajectory.rows(), trajectory.cols()
    entries = trajectory.Clone()
    entries.Reshape(rows * cols, 1)
    return entries.vector_values(times).T.reshape(len(times), cols, rows).transpose(0, 2, 1)


def constant(value):
    """A constant trajectory."""
    return PiecewisePolynomial(np.asarray(value, dtype=float))


def scaled(trajectory, factor):
    """factor · trajectory, segment by segment (exactly)."""
    if is_held(trajectory):
        values = factor * held_values(trajectory)
        return held(trajectory.get_segment_times(), [*values, values[-1]])
    return PiecewisePolynomial(
        [
            factor * trajectory.getPolynomialMatrix(i)
            for i in range(trajectory.get_number_of_segments())
        ],
        trajectory.get_segment_times(),
    )
