"""The controller options beyond the report: continuous reference, feedforward,
finite-horizon synthesis, joint-speed limits and an off-path start."""

import numpy as np
import pytest
from helpers import designed

from rr_arm import (
    ControllerConfig,
    RrArmError,
    load_scenario,
    make_design,
    simulate,
    synthesize,
)
from rr_arm.gains import NominalJointVelocity, finite_horizon_lqr, knot_gain
from rr_arm.laws import check_law_config
from rr_arm.scipy_loop import fk, run


def scenario_text(**controller):
    return "controller: {" + ", ".join(f"{k}: {v}" for k, v in controller.items()) + "}"


FEEDFORWARD = dict(design_model="kinematic", reference="continuous", feedforward="true")


def path_error_after(result, t0):
    errors = np.linalg.norm(result.ee_position - result.path, axis=1)
    return errors[result.time >= t0].max()


@pytest.mark.parametrize("feedforward", [False, True])
def test_continuous_reference_matches_the_scipy_loop(feedforward):
    text = scenario_text(reference="continuous", feedforward=str(feedforward).lower())
    result = simulate(load_scenario(text=text))
    _, ee, reference = run(continuous=True, feedforward=feedforward)
    # The reference is p(t) itself, not a held knot.
    np.testing.assert_allclose(result.reference, result.path, atol=1e-15)
    np.testing.assert_allclose(result.reference, reference, atol=1e-12)
    np.testing.assert_allclose(result.ee_position, ee, rtol=0, atol=1e-5)


@pytest.mark.parametrize("name", ["feedforward", "planar_3r", "spatial_3r"])
def test_feedforward_is_the_nominal_joint_velocity(name):
    design = make_design(load_scenario(name=name))
    nominal, path, joint_path = design.kinematics, design.path, design.joint_path
    velocity = path.derivative(1)
    feedforward = NominalJointVelocity(path=path, kinematics=nominal, joint_path=joint_path)
    for t in (0.7, 2.5, 4.1):
        theta = joint_path.value(t)
        u_ff = feedforward.value(t)
        # The smallest joint velocity that does it: orthogonal to J's null space.
        J = nominal.jacobian(theta)
        np.testing.assert_allclose(u_ff, np.linalg.pinv(J) @ velocity.value(t)[:, 0], atol=1e-12)
        # Moves the nominal tip along the path: J u_ff = ṗ.
        np.testing.assert_allclose(J @ u_ff, velocity.value(t)[:, 0], atol=1e-12)


@pytest.mark.parametrize("name", ["feedforward", "finite_horizon"])
def test_feedforward_tracks_within_a_millimetre_after_half_a_second(name):
    # What feedforward is for: with Q = I, R = I, the kinematic model, a continuous
    # reference and feedforward, the nominal arm tracks the path within 1 mm.
    result = simulate(load_scenario(name=name))
    assert path_error_after(result, 0.5) <= 1e-3
    assert result.metrics()["final_error"] < 1e-4


@pytest.mark.parametrize("synthesis", ["knot_lqr", "finite_horizon"])
def test_feedforward_corrects_a_start_one_centimetre_off_the_path(synthesis):
    text = scenario_text(**FEEDFORWARD, synthesis=synthesis) + "\ninitial_joint_offset: [0.01, 0.0]"
    result = simulate(load_scenario(text=text))
    start_error = np.linalg.norm(result.ee_position[0] - result.path[0])
    assert start_error == pytest.approx(0.01, rel=0.01)
    errors = np.linalg.norm(result.ee_position - result.path, axis=1)
    # The error decays monotonically (kinematic design, R = I: at the rates
    # σ_i(J), about 1/s along the arm's swing and slower across it) to under
    # 1 mm within 4 s and keeps closing.
    assert np.all(np.diff(errors[result.time <= 4.0]) < 0), "it closes monotonically"
    assert errors[result.time >= 4.0].max() < 1e-3
    assert errors[-1] < 0.5e-3


def test_finite_horizon_law_is_drakes_result():
    scenario = load_scenario(name="finite_horizon", text="simulation: {duration: 2.0}")
    design = make_design(scenario)
    result = simulate(scenario)
    fh = finite_horizon_lqr(
        path=design.path,
        kinematics=design.kinematics,
        joint_path=design.joint_path,
        Q=np.eye(2),
        R=np.eye(2),
        Qf=None,
        design_model="kinematic",
        knot_period=0.1,
        feedforward=True,
    )
    for i in range(0, len(result.time), 23):
        t, x = result.time[i], result.ee_position[i]
        expected = (
            fh.u0.value(t)[:, 0] - fh.K.value(t) @ (x - fh.x0.value(t)[:, 0]) - fh.k0.value(t)[:, 0]
        )
        np.testing.assert_allclose(result.joint_velocity_commands[i], expected, atol=1e-9)


def test_finite_horizon_gain_at_the_start_approaches_the_knot_lqr_gain():
    # A long horizon with a small final cost: the Riccati ODE forgets Qf and
    # K(0) settles to the infinite-horizon gain at the start's linearization.
    # A home bend of 0.8 rad keeps the start well conditioned: near the
    # δθ = 0.1 singularity the gain changes too fast along the path for the
    # Riccati solution to settle on its value at t = 0.
    scenario = load_scenario(
        text="arm: {home_bend: 0.8}\ntrajectory: {duration: 40.0}\nsimulation: {duration: 1.0}"
    )
    design = make_design(scenario)
    law = synthesize(
        ControllerConfig(
            design_model="report",
            reference="continuous",
            synthesis="finite_horizon",
            Qf=(1e-6 * np.eye(2)).tolist(),
        ),
        kinematics=design.kinematics,
        path=design.path,
        joint_path=design.joint_path,
        knot_period=0.1,
    )
    schedule = law.schedule
    K_lqr = knot_gain(
        jacobian=schedule.jacobians[0],
        Q=np.eye(2),
        R=np.eye(2),
        design_model="report",
        knot_period=0.1,
    )
    np.testing.assert_allclose(schedule.gains[0], K_lqr, rtol=2e-3, atol=2e-3)
    # ... but not at the end, where the tiny Qf lets the gain fade.
    assert np.abs(schedule.gains[-1]).max() < 0.1 * np.abs(K_lqr).max()


def test_saturation_caps_the_joint_speed():
    free = simulate(load_scenario(name="report_low_r"))
    limit = 0.6
    assert free.metrics()["peak_joint_speed"] > limit
    capped = simulate(
        load_scenario(name="report_low_r", text=f"controller: {{max_joint_speed: {limit}}}")
    )
    assert capped.metrics()["peak_joint_speed"] == pytest.approx(limit, abs=1e-12)
    assert np.abs(capped.joint_velocity_commands).max() <= limit + 1e-12
    # The cap costs tracking.
    assert capped.metrics()["rms_error_to_path"] > free.metrics()["rms_error_to_path"]


def test_initial_joint_offset_starts_the_arm_there():
    result = simulate(
        load_scenario(text="initial_joint_offset: [0.02, -0.05]\nsimulation: {duration: 0.1}")
    )
    np.testing.assert_allclose(result.joint_positions[0], [0.12, 0.05])
    np.testing.assert_allclose(result.ee_position[0], fk(np.array([0.12, 0.05]), (0.5, 0.5)))


@pytest.mark.parametrize(
    "text, match",
    [
        (
            scenario_text(feedforward="true"),
            r"controller\.feedforward: true needs controller\.reference: continuous",
        ),
        (
            scenario_text(synthesis="finite_horizon"),
            r"controller\.synthesis: finite_horizon needs controller\.reference: continuous",
        ),
        (
            scenario_text(reference="path"),
            r"controller\.reference: must be one of knots, continuous",
        ),
        (
            scenario_text(synthesis="riccati"),
            r"controller\.synthesis: must be one of knot_lqr, finite_horizon",
        ),
        (scenario_text(feedforward="3"), r"controller\.feedforward: must be true or false"),
        (scenario_text(Qf="[[1, 0], [0, -1]]"), r"controller\.Qf: must be positive semidefinite"),
        (scenario_text(max_joint_speed="0"), r"controller\.max_joint_speed: must be positive"),
        (
            "initial_joint_offset: [2.0, 0.0]",
            r"initial_joint_offset\[0\]: must lie in \[−π/2, π/2\]",
        ),
        ("initial_joint_offset: [0.1]", r"initial_joint_offset: must hold one offset per joint"),
    ],
)
def test_bad_options_are_refused(text, match):
    with pytest.raises(RrArmError, match=match):
        designed(text=text)


def test_the_config_check_refuses_feedforward_on_knots():
    with pytest.raises(RrArmError, match="feedforward"):
        check_law_config(ControllerConfig(feedforward=True), num_task_coordinates=2, num_joints=2)
