"""The controller as it runs on an arm: a fixed control rate, measurement delay and noise,
torque limits, and the stability boundary they set.

The expectations are independent of rr_arm: between control samples the
kinematic arm moves at a constant joint velocity, so θ is exactly linear in
t and a plain loop over the samples (scipy's Riccati solver, closed-form 2R
kinematics and the quintic in closed form) gives every logged value.
"""

import math

import numpy as np
import pytest
from helpers import designed

from rr_arm import MakeClosedLoop, RrArmError, load_scenario, make_design, simulate
from rr_arm.cli import main
from rr_arm.margins import (
    critical_product,
    is_stable,
    largest_stable_delay_samples,
    sampling_margins,
)
from rr_arm.scipy_loop import fk, gain, ik, jacobian, straight_quintic


def schedule_of(scenario):
    """The knot schedule (gains along the path) of a scenario's law."""
    return make_design(scenario).law.schedule


LENGTHS = (0.5, 0.5)
BEND = 0.1
GOAL = np.array([-0.5, 0.6])
PATH_DURATION = 5.0
KNOT_PERIOD = 0.1


def independent_sampled_run(*, control_period, delay_samples, times, noise=None):
    """The report's law sampled every T on x(t_n − m·T), in plain numpy.

    u_n = K_k (x̄_k − y_n) with k the knot held at t_n (k + 1 at t_k), held
    over [t_n, t_{n+1}); θ(t) = θ_n + (t − t_n) u_n in between. ``noise``
    (one row per sample) is added to the measurements. Returns the tip
    positions and commands at ``times``.
    """
    T, m = control_period, delay_samples
    start = fk(np.array([BEND, BEND]), LENGTHS)
    knots = np.arange(round(PATH_DURATION / KNOT_PERIOD) + 1) * KNOT_PERIOD
    points = [straight_quintic(t, start, GOAL, PATH_DURATION) for t in knots]
    gains = [
        gain(jacobian(ik(p, LENGTHS), LENGTHS), np.eye(2), np.eye(2), "report", KNOT_PERIOD)
        for p in points
    ]
    count = math.floor(times[-1] / T + 1e-9) + 1
    theta = np.array([BEND, BEND])
    thetas, commands, tips = [], [], []
    for n in range(count):
        t = n * T
        tips.append(fk(theta, LENGTHS))
        y = tips[max(n - m, 0)] + (0.0 if noise is None else noise[n])
        k = min(math.floor(t / KNOT_PERIOD + 1e-6) + 1, len(knots) - 1)
        u = gains[k] @ (points[k] - y)
        thetas.append(theta)
        commands.append(u)
        theta = theta + T * u
    sample = np.minimum(np.floor(times / T + 1e-9).astype(int), count - 1)
    theta_at = np.array(thetas)[sample] + (times - sample * T)[:, None] * np.array(commands)[sample]
    tips_at = np.array([fk(q, LENGTHS) for q in theta_at])
    return tips_at, np.array(commands)[sample]


@pytest.mark.parametrize("implementation", ["leaf_system", "compiled"])
@pytest.mark.parametrize(("period", "delay"), [(0.01, 0.0), (0.02, 0.04)])
def test_the_sampled_loop_is_the_independent_loop(implementation, period, delay):
    result = simulate(
        load_scenario(
            text=f"controller: {{control_period: {period}, implementation: {implementation}}}\n"
            f"sensor: {{delay: {delay}}}"
        )
    )
    tips, commands = independent_sampled_run(
        control_period=period, delay_samples=round(delay / period), times=result.time
    )
    np.testing.assert_allclose(result.ee_position, tips, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.joint_velocity_commands, commands, rtol=0, atol=1e-8)
    # One measurement per control sample, the tip m samples earlier.
    assert len(result.measurement_times) == round(6.0 / period) + 1
    np.testing.assert_allclose(np.diff(result.measurement_times), period, rtol=1e-9)


def test_between_samples_the_command_is_constant():
    result = simulate(load_scenario(text="controller: {control_period: 0.05}"))
    sample = np.floor(result.time / 0.05 + 1e-9)
    for n in np.unique(sample)[:-1]:
        held = result.joint_velocity_commands[sample == n]
        np.testing.assert_array_equal(held, np.broadcast_to(held[0], held.shape))


def noisy(seed, sigma=0.002):
    return simulate(
        load_scenario(
            text=f"controller: {{control_period: 0.01}}\n"
            f"sensor: {{noise_std: {sigma}, seed: {seed}}}"
        )
    )


def test_the_same_seed_gives_the_same_run_bit_for_bit():
    first, again, other = noisy(7), noisy(7), noisy(8)
    np.testing.assert_array_equal(first.ee_position, again.ee_position)
    np.testing.assert_array_equal(first.measurements, again.measurements)
    np.testing.assert_array_equal(first.joint_velocity_commands, again.joint_velocity_commands)
    assert not np.array_equal(first.measurements, other.measurements)


def test_the_noise_implied_by_the_commands_has_the_configured_deviation():
    sigma = 0.002
    result = noisy(3, sigma)
    # The samples every 10 ms are the control samples; there u_n = K (x̄ − y_n),
    # so y_n = x̄ − K⁻¹ u_n, with the known gains of each held knot.
    start = fk(np.array([BEND, BEND]), LENGTHS)
    implied = []
    samples = zip(result.time, result.ee_position, result.joint_velocity_commands, strict=True)
    for t, x, u in samples:
        k = min(math.floor(t / KNOT_PERIOD + 1e-6) + 1, round(PATH_DURATION / KNOT_PERIOD))
        point = straight_quintic(k * KNOT_PERIOD, start, GOAL, PATH_DURATION)
        K = gain(jacobian(ik(point, LENGTHS), LENGTHS), np.eye(2), np.eye(2), "report", 0.1)
        implied.append(point - np.linalg.solve(K, u) - x)
    implied = np.array(implied)
    assert abs(implied.std() / sigma - 1.0) < 0.1
    assert abs(implied.mean()) < 3 * sigma / math.sqrt(implied.size)
    # The coordinates and the samples are independent.
    assert abs(np.corrcoef(implied.T)[0, 1]) < 0.1
    assert abs(np.corrcoef(implied[:-1, 0], implied[1:, 0])[0, 1]) < 0.1
    # The logged measurements are the same numbers.
    np.testing.assert_allclose(result.measurements - result.ee_position, implied, atol=1e-9)


def test_noise_reaches_the_loop_the_independent_loop_predicts():
    result = noisy(5)
    noise = result.measurements - result.ee_position
    tips, _ = independent_sampled_run(
        control_period=0.01, delay_samples=0, times=result.time, noise=noise
    )
    np.testing.assert_allclose(result.ee_position, tips, rtol=0, atol=1e-9)


@pytest.mark.parametrize("delay_samples", [0, 1, 2, 5, 20])
def test_the_critical_product_is_where_the_roots_leave_the_unit_circle(delay_samples):
    c = critical_product(delay_samples)
    assert is_stable(c * (1 - 1e-6), delay_samples)
    assert not is_stable(c * (1 + 1e-6), delay_samples)
    # And the largest stable delay for that product is just below.
    assert largest_stable_delay_samples(c * (1 + 1e-9)) == delay_samples - 1
    assert largest_stable_delay_samples(c * (1 - 1e-9)) == delay_samples


def test_the_margins_tend_to_the_continuous_delay_margin():
    # T λ < 2 sin(π / (2(2m + 1))) → λ d < π/2 as T → 0.
    rate, period = 2.0, 1e-4
    m = largest_stable_delay_samples(period * rate)
    assert m * period * rate == pytest.approx(math.pi / 2, abs=2 * period * rate)


def error_while_holding(text, duration=12.0):
    """The run, and its largest error to the goal in the hold's first and last second."""
    result = simulate(
        load_scenario(text=text + f"\nsimulation: {{duration: {duration}, log_period: 0.01}}")
    )
    error = np.linalg.norm(result.ee_position - result.goal, axis=1)
    first = error[(result.time >= PATH_DURATION) & (result.time < PATH_DURATION + 1.0)].max()
    return result, first, error[result.time >= duration - 1.0].max()


def assert_decays(first, last):
    assert last < 0.01 and last < 0.5 * first


def assert_grows(first, last):
    assert last > 0.05 and last > 1.5 * first


def test_the_predicted_delay_boundary_brackets_the_simulated_one():
    # Sampled every 10 ms, the report's loop is stable with a delay just
    # inside the prediction and unstable just outside it.
    schedule = schedule_of(load_scenario(text="controller: {control_period: 0.01}"))
    margins = sampling_margins(schedule, control_period=0.01)
    goal_delay = largest_stable_delay_samples(0.01 * margins.goal_rate) * 0.01
    inside = math.floor(0.9 * margins.largest_stable_delay / 0.01) * 0.01
    outside = math.ceil(1.1 * goal_delay / 0.01) * 0.01
    stable, *stable_error = error_while_holding(
        f"controller: {{control_period: 0.01}}\nsensor: {{delay: {inside:.2f}}}"
    )
    unstable, *unstable_error = error_while_holding(
        f"controller: {{control_period: 0.01}}\nsensor: {{delay: {outside:.2f}}}"
    )
    assert stable.margins.stable and not unstable.margins.goal_stable
    assert_decays(*stable_error)
    assert_grows(*unstable_error)
    assert "predicted unstable" in unstable.convergence_note()


def test_the_predicted_period_boundary_brackets_the_simulated_one():
    # With R = 0.01 I the goal's loop allows T < 2/λ ≈ 0.2 s; a control
    # period equal to the knot period of 5/n s brackets it closely.
    weights = "R: [[0.01, 0], [0, 0.01]]"

    def scenario_text(n):
        period = 5.0 / n
        return (
            f"trajectory: {{knot_period: {period!r}}}\n"
            f"controller: {{control_period: {period!r}, {weights}}}"
        )

    goal_period = (
        2.0
        / sampling_margins(
            schedule_of(load_scenario(text=scenario_text(25))), control_period=0.2
        ).goal_rate
    )
    inside = math.ceil(5.0 / (0.92 * goal_period))
    outside = math.floor(5.0 / (1.08 * goal_period))
    stable, *stable_error = error_while_holding(scenario_text(inside))
    unstable, *unstable_error = error_while_holding(scenario_text(outside))
    assert stable.margins.goal_stable and not unstable.margins.goal_stable
    assert_decays(*stable_error)
    assert_grows(*unstable_error)


def test_the_discrete_design_sampled_at_its_period_lands_on_the_path_at_every_knot():
    result = simulate(load_scenario(name="discrete_sampled"))
    on_knots = np.isclose(result.time / 0.1, np.round(result.time / 0.1), atol=1e-9)
    error = np.linalg.norm(result.ee_position - result.path, axis=1)
    assert error[on_knots].max() < 1e-9
    # Between knots the held joint velocity leaves the tip at most a ripple.
    assert error.max() < 2e-3


@pytest.mark.parametrize(
    "text",
    [
        "controller: {reference: continuous, control_period: 0.02}",
        "controller: {reference: continuous, feedforward: true, design_model: kinematic, "
        "control_period: 0.02}",
        "controller: {reference: continuous, synthesis: finite_horizon, feedforward: true, "
        "design_model: kinematic, control_period: 0.02}",
        "controller: {control_period: 0.02, max_joint_speed: 0.8}\nsensor: {delay: 0.04}",
    ],
)
def test_every_law_is_the_same_sampled_in_either_implementation(text):
    runs = [
        simulate(load_scenario(text=text.replace("{", f"{{implementation: {name}, ", 1)))
        for name in ("leaf_system", "compiled")
    ]
    np.testing.assert_allclose(runs[0].ee_position, runs[1].ee_position, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        runs[0].joint_velocity_commands, runs[1].joint_velocity_commands, rtol=0, atol=1e-8
    )
    assert np.abs(runs[0].joint_velocity_commands).max() <= (
        0.8 + 1e-12 if "max_joint_speed" in text else np.inf
    )


def test_the_spatial_arm_runs_sampled_with_delay_and_noise():
    result = simulate(
        load_scenario(
            name="spatial_3r",
            text="controller: {Q: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "
            "R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], control_period: 0.02}\n"
            "sensor: {delay: 0.04, noise_std: 0.0005}",
        )
    )
    assert result.measurements.shape[1] == 3
    assert result.metrics()["final_error"] < 0.01


def test_torque_limits_bound_the_torques_and_the_run_still_converges():
    result = simulate(load_scenario(name="torque_limited"))
    unlimited = simulate(load_scenario(name="report", text="plant: dynamic"))
    assert np.abs(unlimited.joint_torques[:, 0]).max() > 2.0
    assert np.abs(result.joint_torques).max() <= 2.0 + 1e-12
    assert result.convergence_note() is None


def test_urdf_torque_limits_are_the_models_effort_limits():
    result = simulate(load_scenario(text="plant: dynamic\ndynamics: {torque_limits: urdf}"))
    # rr_arm.urdf gives each joint an effort limit of 50 N·m, which the
    # report's motion stays far below: the run is the unlimited one.
    unlimited = simulate(load_scenario(text="plant: dynamic"))
    np.testing.assert_array_equal(result.ee_position, unlimited.ee_position)
    assert np.abs(result.joint_torques).max() < 50.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("controller: {control_period: 0}", "controller.control_period: must be null or positive"),
        ("controller: {control_period: -0.01}", "controller.control_period: must be null or pos"),
        ("controller: {control_period: 0.03}", "controller.control_period: must divide"),
        ("controller: {control_period: 0.2}", "controller.control_period: must divide"),
        ("controller: {control_period: 1e-6}", "controller.control_period: must be at least"),
        ("sensor: {delay: 0.02}", "sensor.delay: needs controller.control_period"),
        ("sensor: {noise_std: 0.001}", "sensor.noise_std: needs controller.control_period"),
        (
            "controller: {control_period: 0.02}\nsensor: {delay: 0.03}",
            "sensor.delay: must be a whole multiple",
        ),
        ("controller: {control_period: 0.02}\nsensor: {delay: -0.02}", "sensor.delay: must be"),
        (
            "controller: {control_period: 0.02}\nsensor: {noise_std: -1}",
            r"sensor.noise_std: must lie in \[0, 1\] m",
        ),
        ("controller: {control_period: 0.02}\nsensor: {noise_std: .inf}", "sensor.noise_std"),
        ("controller: {control_period: 0.02}\nsensor: {noise_std: 1.5}", "sensor.noise_std"),
        ("controller: {control_period: true}", "controller.control_period: must be a number"),
        ("sensor: {seed: -1}", "sensor.seed: must be a non-negative integer"),
        ("sensor: {seed: 1.5}", "sensor.seed: must be an integer"),
        ("sensor: {seed: true}", "sensor.seed: must be an integer"),
        ("controller: {control_period: 0.0001}\nsensor: {delay: 5}", "sensor.delay: .* at most"),
        (
            "plant: dynamic\ndynamics: {torque_limits: [1, 0]}",
            r"dynamics.torque_limits\[1\]: must be positive",
        ),
        (
            "plant: dynamic\ndynamics: {torque_limits: [1, 2, 3]}",
            "dynamics.torque_limits: must hold one limit per joint",
        ),
        ("plant: dynamic\ndynamics: {torque_limits: lots}", "dynamics.torque_limits: must be"),
        ("dynamics: {torque_limits: [1, 1]}", "dynamics.torque_limits: need plant: dynamic"),
        ("dynamics: {torque_limits: {a: 1}}", "dynamics.torque_limits: must be"),
    ],
)
def test_bad_sampling_input_is_one_line_naming_the_field(text, message, tmp_path, capsys):
    # Refused by the time the diagram is built, before anything runs.
    with pytest.raises(RrArmError, match=message):
        MakeClosedLoop(designed(text=text))
    output = tmp_path / "run.csv"
    assert main(["simulate", "--scenario-text", text, "--output", str(output)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert not output.exists()


def test_a_predicted_unstable_scenario_still_runs_and_says_so(capsys):
    text = "controller: {control_period: 0.01}\nsensor: {delay: 0.8}"
    assert main(["simulate", "--scenario-text", text]) == 0
    out = capsys.readouterr().out
    assert "predicted unstable" in out
    assert main(["margins", "--scenario-text", text]) == 0
    out = capsys.readouterr().out
    assert "UNSTABLE at the goal" in out
    assert "largest stable delay at control period 0.01 s: 0.62 s" in out


@pytest.mark.parametrize(
    "arguments, error, message",
    [
        ({"config": None}, TypeError, "Sensor: config must be a SensorConfig, got NoneType"),
        ({"config": {"delay": 0.02}}, TypeError, "Sensor: config must be a SensorConfig"),
        ({"size": 0}, RrArmError, "Sensor: size must be at least 1 .*, got 0"),
        # Drake's DiscreteTimeDelay asserts on it, which ends the interpreter.
        ({"size": -1}, RrArmError, "Sensor: size must be at least 1 .*, got -1"),
        ({"size": 2.0}, TypeError, "Sensor: size must be a whole number"),
        ({"size": True}, TypeError, "Sensor: size must be a whole number"),
        ({"control_period": math.nan}, RrArmError, "Sensor: control_period must be positive"),
        ({"control_period": math.inf}, RrArmError, "Sensor: control_period must be positive"),
        ({"control_period": -0.01}, RrArmError, "Sensor: control_period must be positive"),
        ({"control_period": None}, TypeError, "Sensor: control_period must be a number"),
        ({"control_period": "0.01"}, TypeError, "Sensor: control_period must be a number"),
    ],
)
def test_a_sensor_refuses_arguments_drake_would_fail_on_naming_them(arguments, error, message):
    from rr_arm.sensor import Sensor, SensorConfig

    given = {"config": SensorConfig(delay=0.02), "control_period": 0.01, "size": 2} | arguments
    with pytest.raises(error, match=message):
        Sensor(**given)


@pytest.mark.parametrize(
    "config, message",
    [
        ({"delay": "0.02"}, r"sensor\.delay: must be a number, got '0\.02'"),
        ({"noise_std": None}, r"sensor\.noise_std: must be a number, got None"),
    ],
)
def test_a_sensor_config_of_the_wrong_types_names_the_field(config, message):
    from rr_arm.sensor import Sensor, SensorConfig

    with pytest.raises(RrArmError, match=message):
        Sensor(config=SensorConfig(**config), control_period=0.01, size=2)
