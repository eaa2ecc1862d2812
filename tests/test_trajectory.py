import numpy as np
import pytest

from rr_arm import RrArmError, knot_times, make_cartesian_path, quintic_time_scaling
from rr_arm.planar_2r import Workspace, check_path_in_workspace
from rr_arm.scipy_loop import straight_quintic

START = np.array([0.98753537, 0.14925137])
GOAL = np.array([-0.5, 0.6])


def test_quintic_time_scaling_endpoints():
    s, s_dot, s_ddot = quintic_time_scaling(np.array([0.0, 1.0]))
    np.testing.assert_allclose(s, [0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(s_dot, [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(s_ddot, [0.0, 0.0], atol=1e-15)
    tau = np.linspace(0, 1, 101)
    s, s_dot, _ = quintic_time_scaling(tau)
    np.testing.assert_allclose(s_dot, np.gradient(s, tau), atol=2e-3)


def test_path_is_an_exact_quintic():
    path = make_cartesian_path(points=[START, GOAL], duration=5.0)
    assert path.get_number_of_segments() == 1
    assert path.getSegmentPolynomialDegree(0) == 5
    for t in np.linspace(0.0, 5.0, 37):
        np.testing.assert_allclose(
            path.value(t).ravel(), straight_quintic(t, START, GOAL, 5.0), atol=1e-14
        )


def test_path_rests_at_both_ends_and_holds_the_goal():
    path = make_cartesian_path(points=[START, GOAL], duration=5.0)
    velocity, acceleration = path.derivative(1), path.derivative(2)
    for t in (0.0, 5.0):
        np.testing.assert_allclose(velocity.value(t).ravel(), 0.0, atol=1e-13)
        np.testing.assert_allclose(acceleration.value(t).ravel(), 0.0, atol=1e-12)
    np.testing.assert_allclose(path.value(0.0).ravel(), START, atol=1e-15)
    np.testing.assert_allclose(path.value(5.0).ravel(), GOAL, atol=1e-15)
    np.testing.assert_allclose(path.value(6.0).ravel(), GOAL, atol=1e-15)


def test_waypoint_segments_rest_and_share_time_by_length():
    points = np.array([START, [0.6, 0.6], [0.0, 0.8], GOAL])
    path = make_cartesian_path(points=points, duration=5.0)
    breaks = np.array(path.get_segment_times())
    lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
    np.testing.assert_allclose(np.diff(breaks), 5.0 * lengths / lengths.sum(), rtol=1e-12)
    velocity = path.derivative(1)
    for t, p in zip(breaks, points, strict=True):
        np.testing.assert_allclose(path.value(t).ravel(), p, atol=1e-12)
        np.testing.assert_allclose(velocity.value(t).ravel(), 0.0, atol=1e-12)


def test_knot_count_and_times():
    times = knot_times(duration=5.0, knot_period=0.1)
    assert len(times) == 51
    assert times[0] == 0.0 and times[-1] == 5.0
    np.testing.assert_allclose(np.diff(times), 0.1, rtol=1e-12)


def test_knot_period_must_divide_the_duration():
    with pytest.raises(RrArmError, match="knot_period"):
        knot_times(duration=5.0, knot_period=0.3)


def test_path_through_the_hole_is_refused_even_between_knots():
    workspace = Workspace(inner_radius=0.05, outer_radius=0.99875)
    path = make_cartesian_path(points=[[0.5, 0.049], [-0.4, 0.049]], duration=1.0)
    knots = path.vector_values(knot_times(duration=1.0, knot_period=0.1))
    assert np.hypot(*knots).min() > 0.05, "every knot is outside the hole"
    with pytest.raises(RrArmError, match=r"crosses the inner hole at t = 0\.5"):
        check_path_in_workspace(path=path, workspace=workspace)


def test_repeated_point_is_refused():
    with pytest.raises(RrArmError, match="repeats point"):
        make_cartesian_path(points=[START, GOAL, GOAL], duration=5.0)
