"""Paths timed to the joints' speed and torque limits: slowed by one factor, on the same path."""

import numpy as np
import pytest

from rr_arm import RrArmError, laws, load_scenario, make_design, simulate_design
from rr_arm.dynamic_arm import gravity
from rr_arm.retiming import nominal_torque_terms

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
    assert retiming.peak == pytest.approx(fast_peaks.max(), rel=1e-3)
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


# The report's 2R on the dynamic plant under 2 N·m a joint, asked to move in 1 s.
TORQUE = (
    "plant: dynamic\ndynamics: {{gravity_in_plane: {gravity}, torque_limits: [2.0, 2.0]}}\n"
    "trajectory: {{duration: {duration}, retime: {retime}}}\n"
    "controller: {{reference: continuous, feedforward: true}}"
)


def _torque_design(duration, retime, gravity="false"):
    text = TORQUE.format(duration=duration, retime=str(retime).lower(), gravity=gravity)
    return make_design(load_scenario(name="report", text=text))


def _nominal_torques(design):
    """The nominal torques M θ̄̈ + C θ̄̇ − τ_g along the design's joint path, on its grid."""
    plant = design.arm.dynamic_plant(gravity=gravity(design.scenario.dynamics))
    nominal = laws.Nominal(
        path=design.path,
        design_path=design.design_path,
        kinematics=design.kinematics,
        joint_path=design.joint_path,
        knot_period=design.scenario.trajectory.knot_period,
        Q=None,
        R=None,
    )
    inertial, damping, gravity_torques = nominal_torque_terms(
        nominal, plant=plant, knot_period=nominal.knot_period
    )
    return inertial + damping - gravity_torques


def test_retiming_slows_the_path_until_its_nominal_torques_fit_the_limits():
    fast, retimed = _torque_design(1.0, False), _torque_design(1.0, True)
    assert np.abs(_nominal_torques(fast)).max() > 2.0
    retiming = retimed.retiming
    assert retiming.limit_name == "torque limit" and retiming.limit == 2.0
    assert retiming.peak == pytest.approx(np.abs(_nominal_torques(fast)).max())
    # Within the limits at the new duration, and not at one knot period less.
    assert np.abs(_nominal_torques(retimed)).max() <= 2.0 * (1 + 1e-6)
    one_less = retiming.retimed_duration - 0.1
    assert np.abs(_nominal_torques(_torque_design(one_less, False))).max() > 2.0
    assert retimed.path.end_time() == pytest.approx(retiming.retimed_duration)
    result = simulate_design(retimed)
    assert result.torque_note() is None and np.abs(result.joint_torques).max() < 2.0
    assert result.notes()[-1].startswith(
        f"retimed: the path takes {retiming.retimed_duration:.4g} s instead of 1 s"
    )


def test_a_path_that_gravity_alone_pushes_past_a_torque_limit_cannot_be_retimed():
    # In the vertical plane the 2R's links weigh 9.7 N·m on its first joint.
    with pytest.raises(RrArmError, match=r"^trajectory.retime: joint1 needs 9.7\d N·m against"):
        _torque_design(1.0, True, gravity="true")
