"""Paths timed to the joints' speed limits: slowed by one factor, on the same path."""

import numpy as np
import pytest

from rr_arm import RrArmError, load_scenario, make_design, simulate_design

# The 6R's pose task, made fast: its URDF limits joint1 to 2.5 rad/s.
FAST = "trajectory: {{duration: {duration}, retime: {retime}}}\n" + (
    "controller: {{max_joint_speed: urdf, reference: continuous, feedforward: true}}"
)


def _design(duration, retime):
    text = FAST.format(duration=duration, retime=str(retime).lower())
    return make_design(load_scenario(name="industrial_6r_pose", text=text))


def _peak_speeds(design):
    """Each joint's largest speed along the nominal joint path, by finite differences."""
    times = np.arange(0.0, design.path.end_time(), 1e-4)
    positions = design.joint_path.values(times)
    return np.abs(np.diff(positions, axis=0) / np.diff(times)[:, None]).max(axis=0)


def test_retiming_slows_the_path_just_enough_for_every_joint_speed_limit():
    fast, retimed = _design(0.3, False), _design(0.3, True)
    limits = np.array(fast.kinematics.velocity_limits)
    fast_peaks, retimed_peaks = _peak_speeds(fast), _peak_speeds(retimed)
    assert (fast_peaks > limits).any()
    retiming = retimed.retiming
    # The least whole number of 0.1 s knot periods at which every joint keeps up.
    assert retiming.retimed_duration == 0.6 and retiming.delay == pytest.approx(0.3)
    factor = (fast_peaks / limits).max()
    assert 0.5 < factor * 0.3 <= 0.6
    # Every nominal speed is divided by the same factor, T'/T.
    np.testing.assert_allclose(retimed_peaks, fast_peaks * 0.3 / 0.6, rtol=1e-3)
    assert (retimed_peaks <= limits).all()
    assert retiming.joint == fast.kinematics.joint_names[np.argmax(fast_peaks / limits)]
    assert retiming.peak_speed == pytest.approx(fast_peaks.max(), rel=1e-3)
    # The same path in space, later: p'(c·t) = p(t).
    times = np.linspace(0.0, 0.3, 31)
    np.testing.assert_allclose(
        retimed.path.vector_values(times * 2.0), fast.path.vector_values(times), atol=1e-12
    )
    # As long at the goal as the scenario gave the arm.
    assert retimed.scenario.simulation.duration == pytest.approx(
        fast.scenario.simulation.duration + 0.3
    )


def test_a_retimed_run_stays_on_its_path_where_a_saturated_one_leaves_it():
    saturated = simulate_design(_design(0.3, False))
    retimed = simulate_design(_design(0.3, True))
    limits = np.array(retimed.velocity_limits)
    assert (np.abs(retimed.joint_velocity_commands) <= limits * (1 + 1e-12)).all()
    metrics = retimed.metrics()
    assert metrics["max_error_to_path"] < 1e-3
    assert metrics["max_orientation_error_to_path"] < 0.5
    assert saturated.metrics()["max_error_to_path"] > 0.05
    assert retimed.path_duration == pytest.approx(0.6)
    (note,) = retimed.notes()
    assert note.startswith("retimed: the path takes 0.6 s instead of 0.3 s and reaches the goal")
    (advice,) = saturated.notes()
    assert advice.startswith("the joint speed limit held joint1 at 2.5 from t = ")
    assert advice.endswith("trajectory.retime: true slows the path instead")


def test_a_path_within_its_limits_is_not_retimed():
    plain, retimed = _design(1.0, False), _design(1.0, True)
    assert retimed.retiming.delay == 0.0 and retimed.retiming.note() is None
    assert retimed.scenario.trajectory.duration == 1.0
    np.testing.assert_array_equal(
        simulate_design(retimed).ee_position, simulate_design(plain).ee_position
    )


def test_retiming_needs_a_speed_limit():
    with pytest.raises(RrArmError, match=r"^trajectory.retime: needs controller.max_joint_speed"):
        make_design(load_scenario(name="report", text="trajectory: {retime: true}"))
