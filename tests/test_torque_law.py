"""TVLQR on the arm's dynamics: the joint torques from the joint state [θ, θ̇].

Checked against independent expectations: the nominal run tracks the
report's path; the gains are the LQR (scipy's Riccati solver) of a
finite-difference linearization of the plant; the feedforward is the
nominal inverse dynamics from the mass matrix, the bias and gravity.
"""

import re
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from pydrake.systems.framework import DiagramBuilder

import rr_arm
from rr_arm import RrArmError, TvlqrController, load_scenario, make_design, simulate_design
from rr_arm.dynamic_arm import gravity
from rr_arm.law_systems import JointErrorIntegral
from rr_arm.torque_law import JOINT_WEIGHT

TORQUE_LAW = (
    "plant: dynamic\ndynamics: {{gravity_in_plane: {gravity}}}\n"
    "controller: {{command: joint_torque, reference: continuous, feedforward: true, "
    "R: [[1e-4, 0], [0, 1e-4]], implementation: {implementation}}}"
)


def _design(gravity_in_plane="true", implementation="leaf_system", more=None):
    text = TORQUE_LAW.format(gravity=gravity_in_plane, implementation=implementation)
    scenario = load_scenario(name="report", text=text)
    return make_design(scenario if more is None else load_scenario(base=scenario, text=more))


@pytest.mark.parametrize("gravity_in_plane", ["false", "true"])
def test_the_torque_law_tracks_the_reports_path_on_the_dynamic_plant(gravity_in_plane):
    runs = [
        simulate_design(_design(gravity_in_plane, implementation))
        for implementation in ("leaf_system", "compiled")
    ]
    for result in runs:
        metrics = result.metrics()
        assert metrics["max_error_to_path"] <= 1e-6
        assert metrics["final_error"] <= 1e-6
        assert result.notes() == []
    # Both implementations of the same law.
    np.testing.assert_allclose(runs[0].joint_positions, runs[1].joint_positions, atol=1e-9)
    np.testing.assert_allclose(
        runs[0].commanded_joint_torques, runs[1].commanded_joint_torques, atol=1e-6
    )
    # On the path the feedback is nil: the torques are the feedforward.
    design = _design(gravity_in_plane)
    feedforward = design.law.u0.vector_values(runs[0].time).T
    np.testing.assert_allclose(runs[0].commanded_joint_torques, feedforward, atol=1e-5)


def _dynamics(design):
    plant = design.arm.dynamic_plant(gravity=gravity(design.scenario.dynamics))
    return plant, plant.CreateDefaultContext()


def _inverse_dynamics(design, t, damping=0.0):
    """θ̄ and θ̄̇ at t, and M θ̄̈ + C θ̄̇ + damping θ̄̇ − τ_g there, by central differences."""
    plant, context = _dynamics(design)
    h = 1e-4
    q = design.joint_path.values(np.array([t - h, t, t + h]))
    velocity, acceleration = (q[2] - q[0]) / (2 * h), (q[2] - 2 * q[1] + q[0]) / h**2
    plant.SetPositions(context, q[1])
    plant.SetVelocities(context, velocity)
    torque = (
        plant.CalcMassMatrix(context) @ acceleration
        + plant.CalcBiasTerm(context)
        + damping * velocity
        - plant.CalcGravityGeneralizedForces(context)
    )
    return q[1], velocity, torque


def test_the_feedforward_is_the_nominal_inverse_dynamics():
    design = _design()
    for t in (0.7, 2.5, 4.1):
        position, velocity, expected = _inverse_dynamics(design, t)
        np.testing.assert_allclose(design.law.u0.value(t)[:, 0], expected, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(design.law.x0.value(t)[:, 0], [*position, *velocity], atol=1e-7)


def test_the_gains_are_the_lqr_of_a_finite_difference_linearization():
    design = _design()
    plant, context = _dynamics(design)
    schedule = design.law.schedule
    Q, R = np.eye(2), 1e-4 * np.eye(2)
    for k in (5, 25, 50):
        t = schedule.times[k]
        x, u = design.law.x0.value(t)[:, 0], design.law.u0.value(t)[:, 0]

        def f(x, u):
            context.SetContinuousState(x)
            plant.get_actuation_input_port().FixValue(context, u)
            return plant.EvalTimeDerivatives(context).CopyToVector()

        step = 1e-6
        A = np.column_stack(
            [(f(x + step * e, u) - f(x - step * e, u)) / (2 * step) for e in np.eye(4)]
        )
        B = np.column_stack(
            [(f(x, u + step * e) - f(x, u - step * e)) / (2 * step) for e in np.eye(2)]
        )
        np.testing.assert_allclose(schedule.A[k], A, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(schedule.B[k], B, rtol=1e-5, atol=1e-6)
        J = design.kinematics.jacobian(x[:2])
        weight = scipy.linalg.block_diag(J.T @ Q @ J + JOINT_WEIGHT * np.eye(2), 0.01 * np.eye(2))
        S = scipy.linalg.solve_continuous_are(A, B, weight, R)
        np.testing.assert_allclose(schedule.gains[k], np.linalg.solve(R, B.T @ S), rtol=1e-4)
    # The closed loop at the goal is stable, at the rate the schedule reports.
    A, B, K = schedule.A[-1], schedule.B[-1], schedule.gains[-1]
    assert schedule.goal_rate() == pytest.approx(-np.linalg.eigvals(A - B @ K).real.max())
    assert schedule.goal_rate() > 0.0


def test_a_torque_limited_torque_law_saturates_and_says_so():
    design = _design(more="dynamics: {torque_limits: [8.0, 8.0]}")
    result = simulate_design(design)
    assert np.abs(result.commanded_joint_torques).max() > 9.0
    assert np.abs(result.joint_torques).max() == 8.0
    assert result.metrics()["peak_torque_to_limit"] == 1.0
    assert result.torque_note().startswith("1 joint was held at the torque limit, joint1 first")


def test_the_torque_laws_block_names_its_ports_after_what_they_carry():
    design = _design()
    block = TvlqrController(law=design.law, config=design.controller)
    assert block.get_input_port(0).get_name() == "joint_state"
    assert block.get_input_port(0).size() == 4
    assert block.get_output_port(0).get_name() == "joint_torque_command"
    builder = DiagramBuilder()
    builder.AddSystem(block)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("plant: kinematic", r"^controller.command: joint_torque needs plant: dynamic"),
        ("controller: {max_joint_speed: 1.0}", r"^controller.max_joint_speed: must be null with"),
        ("controller: {reference: knots}", r"^controller.reference: command: joint_torque needs"),
        (
            "controller: {synthesis: finite_horizon, integral_weight: 1.0}",
            r"^controller.integral_weight: needs synthesis: knot_lqr",
        ),
        ("controller: {velocity_weight: 0}", r"^controller.velocity_weight: must lie in \["),
        ("controller: {command: torque}", r"^controller.command: must be one of joint_velocity"),
    ],
)
def test_what_the_torque_law_cannot_do_is_one_line(text, message):
    with pytest.raises(RrArmError, match=message):
        _design(more=text)


def _heavier(tmp_path, factor):
    """The shipped 2R with every link's mass and inertia times ``factor``, as a file."""
    model = (Path(rr_arm.__file__).parent / "models" / "rr_arm.urdf").read_text()
    model = re.sub(
        r'<mass value="([0-9.]+)"/>', lambda m: f'<mass value="{float(m[1]) * factor}"/>', model
    )
    model = re.sub(
        r'(i[xyz]{2})="([0-9.e-]+)"', lambda m: f'{m[1]}="{float(m[2]) * factor}"', model
    )
    path = tmp_path / f"rr_arm_{factor}.urdf"
    path.write_text(model)
    return path


def _run(name, text):
    return simulate_design(make_design(load_scenario(name=name, text=text))).metrics()


# The kinematic law with feedforward, through the inverse-dynamics servo.
KINEMATIC = (
    "controller: {command: joint_velocity, integral_weight: null, R: null, "
    "reference: continuous, feedforward: true}"
)


@pytest.mark.parametrize("factor", [0.8, 1.2])
def test_integral_action_holds_a_mismatched_arm_against_gravity(tmp_path, factor):
    # The report's arm in the vertical plane, its masses and inertias off by 20%.
    arm = f"plant_model: {_heavier(tmp_path, factor)}\n"
    integral = _run("torque_law", arm)
    plain = _run("torque_law", arm + "controller: {integral_weight: null}")
    kinematic = _run("torque_law", arm + KINEMATIC)
    assert integral["final_error"] <= 5e-5
    assert plain["final_error"] > 5e-4, "without the integral, gravity leaves an offset"
    assert integral["rms_error_to_path"] <= 0.5 * kinematic["rms_error_to_path"]


def test_the_integral_does_not_wind_up_while_a_torque_limit_binds(tmp_path):
    # The heavier arm in 1.5 s: its first joint needs 12.8 N·m, held to 12.2.
    text = (
        f"plant_model: {_heavier(tmp_path, 1.2)}\ntrajectory: {{duration: 1.5}}\n"
        "simulation: {duration: 3.0}\ndynamics: {torque_limits: [12.2, 12.2]}\n"
    )
    design = make_design(load_scenario(name="torque_law", text=text))
    result = simulate_design(design)
    assert result.torque_note() is not None
    kinematic = _run("torque_law", text + KINEMATIC)
    metrics = result.metrics()
    assert metrics["rms_error_to_path"] <= kinematic["rms_error_to_path"]
    assert metrics["final_error"] <= 5e-5


def test_the_error_integral_stops_while_the_applied_torque_is_not_the_commanded():
    design = make_design(load_scenario(name="torque_law"))
    block = TvlqrController(law=design.law, config=design.controller)
    assert block.get_input_port(0).get_name() == "joint_state"
    assert block.GetInputPort("joint_torque_applied").size() == 2
    integral = JointErrorIntegral(joint_path=design.law.x0.Block(0, 0, 2, 1))
    context = integral.CreateDefaultContext()
    context.SetTime(2.0)
    state = np.array([0.3, 0.4, 0.1, -0.2])
    integral.GetInputPort("joint_state").FixValue(context, state)
    integral.GetInputPort("joint_torque_command").FixValue(context, [5.0, 1.0])
    integral.GetInputPort("joint_torque_applied").FixValue(context, [5.0, 1.0])
    rate = integral.EvalTimeDerivatives(context).CopyToVector()
    np.testing.assert_allclose(rate, state[:2] - design.joint_path.value(2.0), atol=1e-9)
    integral.GetInputPort("joint_torque_applied").FixValue(context, [4.0, 1.0])
    assert not integral.EvalTimeDerivatives(context).CopyToVector().any()
    output = integral.GetOutputPort("joint_state_and_integral").Eval(context)
    np.testing.assert_array_equal(output, [*state, 0.0, 0.0])


def test_the_integral_laws_gains_are_the_lqr_of_the_augmented_linearization():
    design = make_design(load_scenario(name="torque_law"))
    schedule = design.law.schedule
    A, B, K = schedule.A[30], schedule.B[30], schedule.gains[30]
    assert A.shape == (6, 6) and B.shape == (6, 2) and K.shape == (2, 6)
    # ż = θ − θ̄: the rows of z read the positions and nothing else.
    np.testing.assert_array_equal(A[4:], np.hstack([np.eye(2), np.zeros((2, 4))]))
    np.testing.assert_array_equal(B[4:], 0.0)
    J = design.kinematics.jacobian(schedule.joint_positions[30])
    weight = scipy.linalg.block_diag(
        J.T @ J + JOINT_WEIGHT * np.eye(2), 1e-6 * np.eye(2), 100.0 * np.eye(2)
    )
    R = 1e-6 * np.eye(2)
    S = scipy.linalg.solve_continuous_are(A, B, weight, R)
    np.testing.assert_allclose(K, np.linalg.solve(R, B.T @ S), rtol=1e-5)


@pytest.mark.parametrize("gravity_in_plane", ["false", "true"])
def test_drakes_finite_horizon_lqr_on_the_plant_tracks_the_path(gravity_in_plane):
    text = (
        f"dynamics: {{gravity_in_plane: {gravity_in_plane}}}\n"
        "controller: {synthesis: finite_horizon, integral_weight: null}"
    )
    design = make_design(load_scenario(name="torque_law", text=text))
    law, schedule = design.law, design.law.schedule
    runs = [
        simulate_design(
            make_design(
                load_scenario(base=design.scenario, text=f"controller: {{implementation: {name}}}")
            )
        )
        for name in ("leaf_system", "compiled")
    ]
    for result in runs:
        assert result.metrics()["max_error_to_path"] <= 1e-6
    np.testing.assert_allclose(runs[0].joint_positions, runs[1].joint_positions, atol=1e-9)
    # Along a trajectory of the plant itself the affine term vanishes.
    times = np.linspace(0.0, 5.0, 51)
    assert np.abs(law.k0.vector_values(times)).max() < 1e-6
    # At the end, with Qf the goal's cost-to-go, K is the goal's LQR gain.
    J = design.kinematics.jacobian(schedule.joint_positions[-1])
    weight = scipy.linalg.block_diag(J.T @ J + JOINT_WEIGHT * np.eye(2), 1e-6 * np.eye(2))
    R = 1e-6 * np.eye(2)
    S = scipy.linalg.solve_continuous_are(schedule.A[-1], schedule.B[-1], weight, R)
    np.testing.assert_allclose(
        law.K.value(5.0), np.linalg.solve(R, schedule.B[-1].T @ S), rtol=1e-4
    )


@pytest.mark.parametrize("integral", ["100.0", "null"])
def test_a_sampled_torque_law_tracks_with_its_commands_held(integral):
    text = f"controller: {{control_period: 0.01, integral_weight: {integral}}}"
    runs = [
        simulate_design(
            make_design(
                load_scenario(
                    name="torque_law",
                    text=text.replace("}", f", implementation: {name}}}"),
                )
            )
        )
        for name in ("leaf_system", "compiled")
    ]
    for result in runs:
        assert result.metrics()["max_error_to_path"] <= 3e-5
        assert result.margins is None, "the sampling margins are a law on the tool's"
    np.testing.assert_allclose(runs[0].joint_positions, runs[1].joint_positions, atol=1e-9)
    result = runs[0]
    # Each command is held from its sample t_n = n·0.01 s to the next.
    period = np.floor(result.time / 0.01 + 1e-6).astype(int)
    for n in (3, 150, 420):
        held = result.commanded_joint_torques[period == n]
        assert len(held) == 1 or np.ptp(held, axis=0).max() == 0.0
    np.testing.assert_allclose(result.measurement_times[:3], [0.0, 0.01, 0.02])
    # The law's measurement: [θ, θ̇], and with integral action its sum z_n.
    assert result.measurements.shape[1] == (6 if integral != "null" else 4)


def test_a_delayed_noisy_torque_law_converges_and_repeats_itself():
    text = (
        "controller: {control_period: 0.01, R: [[1.0e-3, 0], [0, 1.0e-3]], "
        "velocity_weight: 1.0e-3, integral_weight: 1.0}\n"
        "sensor: {delay: 0.02, noise_std: 1.0e-5, seed: 3}"
    )
    scenario = load_scenario(name="torque_law", text=text)
    first, again = (simulate_design(make_design(scenario)) for _ in range(2))
    np.testing.assert_array_equal(first.joint_positions, again.joint_positions)
    assert first.metrics()["final_error"] < 1e-3
    assert first.notes() == []


def test_the_feedforward_carries_the_joints_damping(tmp_path):
    # Drake's CalcInverseDynamics leaves a joint's viscous damping out; the
    # nominal torque must pay for it, D θ̄̇, or the arm lags its path.
    model = (Path(rr_arm.__file__).parent / "models" / "rr_arm.urdf").read_text()
    damped = re.sub(r"(<limit [^>]*/>)", r'\1<dynamics damping="0.5"/>', model)
    (tmp_path / "damped.urdf").write_text(damped)
    text = (
        f"arm: {{model: {tmp_path / 'damped.urdf'}, home: [0.1, 0.1]}}\n"
        "controller: {integral_weight: null}"
    )
    design = make_design(load_scenario(name="torque_law", text=text))
    _, _, expected = _inverse_dynamics(design, 2.5, damping=0.5)
    np.testing.assert_allclose(design.law.u0.value(2.5)[:, 0], expected, rtol=1e-5, atol=1e-6)
    assert simulate_design(design).metrics()["max_error_to_path"] <= 1e-6
