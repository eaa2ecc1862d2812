"""The TVLQR block composed into larger diagrams: a dynamic arm, and a user's own diagram."""

import re
from pathlib import Path

import numpy as np
import pytest
from helpers import designed
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

import rr_arm
from rr_arm import (
    AddClosedLoop,
    ArmConfig,
    MakeClosedLoop,
    RrArmError,
    csv_columns,
    load_scenario,
    make_design,
    simulate,
    simulate_design,
)
from rr_arm.arm_models import make_arm_model
from rr_arm.dynamic_arm import GRAVITY_IN_PLANE, GRAVITY_ORTHOGONAL, inverse_dynamics_gains
from rr_arm.simulation import make_simulator

DYNAMIC = "plant: dynamic"


def test_dynamic_diagram_builds_with_named_ports():
    closed_loop = MakeClosedLoop(make_design(load_scenario(name="report", text=DYNAMIC)))
    diagram = closed_loop.diagram
    names = {system.get_name() for system in diagram.GetSystems()}
    assert {
        "tvlqr_controller",
        "joint_integrator",
        "desired_joint_state",
        "inverse_dynamics_controller",
        "arm_plant",
        "arm_state_split",
        "arm_kinematics",
    } <= names
    plant = closed_loop.dynamic.plant
    assert plant.time_step() == 0.0, "a continuous plant"
    assert plant.num_positions() == 2 and plant.num_actuators() == 2
    inverse_dynamics = closed_loop.dynamic.inverse_dynamics
    assert inverse_dynamics.get_input_port_desired_state().get_name() == "desired_state"
    assert inverse_dynamics.get_input_port_estimated_state().get_name() == "estimated_state"
    # θ and θ̇ of the plant, θ_d of the integrator, the (zero-gain) integral
    # of the inverse-dynamics controller's PID, and the tip kinematics'
    # zero-dynamics state.
    assert diagram.CreateDefaultContext().num_continuous_states() == 2 + 2 + 2 + 2 + 1


def test_plant_has_the_urdf_rod_inertias():
    plant = make_arm_model(ArmConfig()).dynamic_plant(gravity=GRAVITY_ORTHOGONAL)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, [0.0, 0.0])
    M = plant.CalcMassMatrix(context)
    # Two 1 kg uniform rods of 0.5 m, straight arm: closed-form mass matrix.
    m, L = 1.0, 0.5
    I_rod = m * L**2 / 12
    m22 = I_rod + m * (L / 2) ** 2
    m12 = m22 + m * L * (L / 2)
    m11 = I_rod + m * (L / 2) ** 2 + I_rod + m * (L + L / 2) ** 2
    np.testing.assert_allclose(M, [[m11, m12], [m12, m22]], rtol=1e-5)


def test_gains_give_the_documented_joint_error_dynamics():
    kp, ki, kd = inverse_dynamics_gains(natural_frequency=20.0, damping_ratio=1.0, num_joints=2)
    np.testing.assert_allclose(kp, [400.0, 400.0])
    np.testing.assert_allclose(kd, [40.0, 40.0])
    np.testing.assert_allclose(ki, [0.0, 0.0])


def inner_loop_bound(kinematic, *, natural_frequency, lever=1.5):
    """How far the dynamic tip may stray from the kinematic tip (m).

    Under inverse dynamics each joint error e = θ_d − θ obeys
    ë + 2ω ė + ω² e = θ̈_d (critically damped). θ̈_d = u_dot has a smooth part,
    giving |e| ≤ max|u_dot| / ω², and steps Δu at every knot switch, each an
    impulse whose response Δu · t e^(−ωt) peaks at Δu / (e ω); the tails of
    earlier knots (0.1 s apart, ω · 0.1 = 2) at most double that. An error e
    at joint i moves the tip at most r_i |e|, r_i the most the tip can be from
    joint i's axis; ``lever`` is Σ r_i (m): for the 0.5/0.5 m 2R, 1 + 0.5.
    """
    u, t = kinematic.joint_velocity_commands, kinematic.time
    du = np.diff(u, axis=0)
    phase = (t[1:] / 0.1) % 1.0
    at_knot = np.minimum(phase, 1.0 - phase) < 1e-6
    steps = np.abs(du[at_knot]).max()
    smooth = np.abs(du[~at_knot] / np.diff(t)[~at_knot, None]).max()
    omega = natural_frequency
    return lever * (smooth / omega**2 + 2.0 * steps / (np.e * omega))


@pytest.mark.parametrize("name", ["report", "report_low_r"])
def test_stiff_inner_loop_keeps_the_tip_near_the_kinematic_tip(name):
    kinematic = simulate(load_scenario(name=name))
    dynamic = simulate(load_scenario(name=name, text=DYNAMIC))
    deviation = np.linalg.norm(dynamic.ee_position - kinematic.ee_position, axis=1).max()
    assert deviation <= inner_loop_bound(kinematic, natural_frequency=20.0)
    assert deviation < 5e-3


def test_a_stiffer_inner_loop_comes_closer():
    kinematic = simulate(load_scenario(name="report"))
    deviations = []
    for omega in (10.0, 20.0, 40.0):
        text = f"{DYNAMIC}\ndynamics: {{natural_frequency: {omega}}}"
        dynamic = simulate(load_scenario(name="report", text=text))
        deviations.append(np.linalg.norm(dynamic.ee_position - kinematic.ee_position, axis=1).max())
    assert deviations[0] > deviations[1] > deviations[2]


@pytest.mark.parametrize("name", ["report", "model_uncertainty"])
def test_gravity_in_the_plane_still_converges_to_the_goal(name):
    text = f"{DYNAMIC}\ndynamics: {{gravity_in_plane: true}}"
    result = simulate(load_scenario(name=name, text=text))
    errors = np.linalg.norm(result.ee_position - result.goal, axis=1)
    assert errors[-1] < 5e-3
    assert errors[-1] < 0.2 * errors[result.time == 5.0][0]
    # Gravity is really on: held still, the arm would fall.
    plant = make_arm_model(ArmConfig()).dynamic_plant(gravity=GRAVITY_IN_PLANE)
    context = plant.CreateDefaultContext()
    assert np.abs(plant.CalcGravityGeneralizedForces(context)).max() > 1.0


@pytest.mark.parametrize("name", ["planar_3r", "spatial_3r"])
def test_the_new_arms_converge_on_the_dynamic_plant(name):
    # spatial_3r's gravity along −z pulls on its pitch joints; the nominal
    # inverse dynamics cancels it.
    kinematic = simulate(load_scenario(name=name))
    dynamic = simulate(load_scenario(name=name, text=DYNAMIC))
    deviation = np.linalg.norm(dynamic.ee_position - kinematic.ee_position, axis=1).max()
    # Both arms: r_i ≤ 1.0, 0.6 and 0.25 m (planar), 0.75, 0.75 and 0.35 m (spatial).
    assert deviation <= inner_loop_bound(kinematic, natural_frequency=20.0, lever=1.85)
    assert dynamic.metrics()["final_error"] < 5e-3


def test_dynamic_plant_through_the_cli(tmp_path, capsys):
    from rr_arm.cli import main

    output = tmp_path / "run.csv"
    text = f"{DYNAMIC}\nsimulation: {{duration: 1.0}}"
    assert main(["simulate", "--scenario-text", text, "--output", str(output)]) == 0
    header = output.read_text().splitlines()[0]
    assert header == (
        "time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2,tau1_cmd,tau2_cmd,tau1,tau2"
    )
    printed = capsys.readouterr().out
    assert "tau1_cmd…tau2_cmd and tau1…tau2: joint1, joint2" in printed
    assert re.search(r"peak \|τ\| +\d+\.\d{3} N·m\n  peak \|τ\| of its limit +\d+\.\d %", printed)


@pytest.mark.parametrize(
    "text, match",
    [
        ("plant: rigid", r"plant: must be one of kinematic, dynamic"),
        ("dynamics: {natural_frequency: 0}", r"dynamics\.natural_frequency: must be positive"),
        ("dynamics: {natural_frequency: 2000}", r"dynamics\.natural_frequency: .* at most 1000"),
        ("dynamics: {damping_ratio: -1}", r"dynamics\.damping_ratio: must be positive"),
        ("dynamics: {gravity: true}", r"dynamics\.gravity: unknown key"),
    ],
)
def test_bad_dynamics_keys_are_refused(text, match):
    from rr_arm import RrArmError

    with pytest.raises(RrArmError, match=match):
        designed(text=text)


def _logged_torques(design):
    """The torques the dynamic arm's controller commands and its plant applies, logged by Drake.

    The closed loop is built with two of Drake's loggers at the log period,
    one on the inverse-dynamics controller's output, one on the plant's net
    actuation (which clamps to the model's effort limits), and simulated as
    rr_arm simulates it.
    """
    builder = DiagramBuilder()
    closed_loop = AddClosedLoop(builder, design)
    period = design.scenario.simulation.log_period
    dynamic = closed_loop.dynamic
    commanded = LogVectorOutput(dynamic.inverse_dynamics.get_output_port_control(), builder, period)
    applied = LogVectorOutput(dynamic.plant.get_net_actuation_output_port(), builder, period)
    diagram = builder.Build()
    simulator = make_simulator(diagram, design.scenario.simulation.simulator)
    simulator.AdvanceTo(design.scenario.simulation.duration)
    context = simulator.get_context()
    logs = [log.FindLog(context) for log in (commanded, applied)]
    return logs[0].sample_times(), logs[0].data().T, logs[1].data().T


def _away_from_knots(design, times, result_times):
    """The result's samples at ``times`` more than a millisecond from a knot (a knot's sample
    holds the new knot's command, which a logger at the same time has not yet seen)."""
    knots = design.law.schedule.times
    keep = np.abs(times[:, None] - knots[None, :]).min(axis=1) > 1e-3
    return keep, np.searchsorted(result_times, times[keep] - 1e-9)


@pytest.mark.parametrize("limit", ["torque_limits: [2.0, 2.0]", "effort"])
def test_a_dynamic_run_records_the_torques_its_plant_commanded_and_received(limit, tmp_path):
    text = f"plant: dynamic\ndynamics: {{{limit}}}"
    if limit == "effort":
        # The model itself limits each joint to 2 N·m, which the plant enforces.
        model = (Path(rr_arm.__file__).parent / "models" / "rr_arm.urdf").read_text()
        (tmp_path / "arm.urdf").write_text(model.replace('effort="50"', 'effort="2"'))
        text = f"plant: dynamic\narm: {{model: {tmp_path / 'arm.urdf'}, home: [0.1, 0.1]}}"
    design = make_design(load_scenario(name="report", text=text))
    result = simulate_design(design)
    times, commanded, applied = _logged_torques(design)
    keep, rows = _away_from_knots(design, times, result.time)
    np.testing.assert_allclose(result.time[rows], times[keep], atol=1e-9)
    # Drake's own loggers, on a run whose steps end at each sample: equal
    # within the integrator's accuracy.
    np.testing.assert_allclose(result.commanded_joint_torques[rows], commanded[keep], atol=1e-4)
    np.testing.assert_allclose(result.joint_torques[rows], applied[keep], atol=1e-4)
    np.testing.assert_array_equal(result.torque_limits, [2.0, 2.0])
    assert np.abs(commanded).max() > 2.5 and np.abs(applied).max() <= 2.0 + 1e-12
    metrics = result.metrics()
    assert metrics["peak_joint_torque"] == np.abs(result.joint_torques).max() == 2.0
    assert metrics["peak_torque_to_limit"] == 1.0
    over = np.abs(result.commanded_joint_torques) > 2.0 * (1 + 1e-9)
    first = result.time[np.flatnonzero(over.any(axis=1))[0]]
    note = result.torque_note()
    assert note.startswith(
        f"1 joint was held at the torque limit, joint1 first at t = {first:.3g} s"
    )
    assert note in result.notes()


def test_a_run_within_its_torque_limits_says_how_close_it_came():
    result = simulate(load_scenario(name="report", text=DYNAMIC))
    peaks = np.abs(result.joint_torques).max(axis=0)
    # rr_arm.urdf's effort limits, 50 N·m a joint, bound the torques.
    np.testing.assert_array_equal(result.torque_limits, [50.0, 50.0])
    np.testing.assert_array_equal(result.joint_torques, result.commanded_joint_torques)
    metrics = result.metrics()
    assert metrics["peak_joint_torque"] == peaks.max()
    assert metrics["peak_torque_to_limit"] == pytest.approx(peaks.max() / 50.0, rel=1e-15)
    assert result.torque_note() is None
    kinematic = simulate(load_scenario(name="report"))
    assert kinematic.joint_torques is kinematic.torque_limits is None
    assert "peak_joint_torque" not in kinematic.metrics() and kinematic.torque_note() is None


def test_a_dynamic_runs_csv_has_its_torques(tmp_path):
    result = simulate(load_scenario(name="torque_limited"))
    result.to_csv(tmp_path / "run.csv")
    with open(tmp_path / "run.csv") as f:
        header = f.readline().strip().split(",")
    table = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1)
    assert header == list(csv_columns(("x", "y"), 2, torques=True))
    assert header[-4:] == ["tau1_cmd", "tau2_cmd", "tau1", "tau2"]
    np.testing.assert_allclose(table[:, -4:-2], result.commanded_joint_torques, rtol=1e-11)
    np.testing.assert_allclose(table[:, -2:], result.joint_torques, rtol=1e-11)
    kinematic = simulate(load_scenario(name="report"))
    kinematic.to_csv(tmp_path / "kinematic.csv")
    with open(tmp_path / "kinematic.csv") as f:
        assert f.readline().strip().split(",") == list(csv_columns())


# The shipped 7R's pose task under the report's law, on the dynamic plant.
REPORT_LAW_7R = (
    "plant: dynamic\ncontroller: {design_model: report, reference: knots, feedforward: false}\n"
)


def test_a_stiffly_damped_arm_is_named_and_an_implicit_scheme_runs_it(tmp_path):
    # Real arms declare joint damping (an xArm's wrist: 2 N·m·s/rad on a link
    # of 1e-4 kg·m²); on a light link it is a mode far faster than the loop.
    model = (Path(rr_arm.__file__).parent / "models" / "redundant_7r.urdf").read_text()
    damped = re.sub(r"(<limit [^>]*/>)", r'\1<dynamics damping="10"/>', model)
    assert damped.count("damping") == 7
    (tmp_path / "damped.urdf").write_text(damped)
    text = REPORT_LAW_7R + f"arm: {{model: {tmp_path / 'damped.urdf'}}}\n"
    with pytest.raises(RrArmError) as error:
        simulate(load_scenario(name="redundant_7r_pose", text=text))
    message = str(error.value)
    assert re.match(
        r"simulation failed at t = [0-9.]+ s: the arm's joint damping makes it too stiff for "
        r"runge_kutta3: joint7 damps 10 N·m·s/rad on 0\.00018 kg·m², a mode at 5\.56e\+04/s; "
        r"simulation\.simulator\.integration_scheme: radau3 \(implicit\) steps over it$",
        message,
    )
    implicit = simulate(
        load_scenario(
            name="redundant_7r_pose",
            text=text + "simulation: {simulator: {integration_scheme: radau3}}",
        )
    )
    # The inverse dynamics, on the same damped model, cancels the damping.
    undamped = simulate(load_scenario(name="redundant_7r_pose", text=REPORT_LAW_7R))
    for key in ("rms_error_to_path", "final_error"):
        assert implicit.metrics()[key] == pytest.approx(undamped.metrics()[key], rel=1e-3)
