"""Pose tasks: the tool's orientation in the task, on the shipped 6R and 7R arms.

Expectations are independent of the code under test: Drake's RotationMatrix
and AngleAxis for the log map, Drake's PiecewiseQuaternionSlerp for the
geodesic, finite differences for the Jacobians and the angular velocity,
and Drake's CalcRelativeTransform of the logged joints for the logged pose.
"""

import dataclasses

import numpy as np
import pytest
from helpers import designed, run_cli
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.trajectories import PiecewiseQuaternionSlerp

from rr_arm import RrArmError, load_scenario, make_design, simulate
from rr_arm.arm import ArmConfig, EndEffectorOffset
from rr_arm.arm_models import make_arm_model
from rr_arm.law_systems import TaskError
from rr_arm.task import TaskSpace, exponential, rotation_vector
from rr_arm.trajectory import quintic_time_scaling

POSE = ("x", "y", "z", "rx", "ry", "rz")
ARMS = ("industrial_6r_pose", "redundant_7r_pose")


def quaternion(R):
    q = R.ToQuaternion()
    return np.array([q.w(), q.x(), q.y(), q.z()])


def rotation(q):
    return RotationMatrix(Quaternion(np.asarray(q) / np.linalg.norm(q)))


def drake_rotation_vector(R):
    angle_axis = R.ToAngleAxis()
    return angle_axis.angle() * angle_axis.axis()


# 1. The orientation error: the log map, against Drake's angle-axis.


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 0.4, 2.5, np.pi - 1e-6])
def test_the_rotation_error_is_drakes_angle_axis_of_the_relative_rotation(angle):
    rng = np.random.default_rng(int(1e3 * angle) + 1)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R_ref = RotationMatrix(RollPitchYaw(rng.uniform(-3, 3, size=3)))
    R_tool = RotationMatrix(AngleAxis(angle, axis)) @ R_ref
    task = TaskSpace(POSE)
    measured = np.concatenate([[0.1, 0.2, 0.3], quaternion(R_tool)])
    reference = np.concatenate([[0.0, 0.2, 0.5], -quaternion(R_ref)])  # either sign
    expected = angle * axis
    if angle > 1e-3:
        expected = drake_rotation_vector(R_tool @ R_ref.inverse())
    error = task.error(measured, reference)
    np.testing.assert_allclose(error[:3], [0.1, 0.0, -0.2], atol=1e-15)
    np.testing.assert_allclose(error[3:], expected, rtol=0, atol=1e-9)
    # Vectorized, the same to rounding.
    batch = task.error(np.array([measured, measured]), np.array([reference, reference]))
    np.testing.assert_allclose(batch, [error, error], rtol=0, atol=1e-14)
    assert np.isclose(task.angle(measured, reference), angle, rtol=0, atol=1e-9)


def test_a_subset_of_rotations_tracks_those_world_components():
    R_ref = RotationMatrix(RollPitchYaw([0.2, -0.1, 0.3]))
    R_tool = RotationMatrix(AngleAxis(0.3, [0.6, 0.0, 0.8])) @ R_ref
    task = TaskSpace(("x", "z", "rz"))
    error = task.error(
        np.concatenate([[0.0, 0.0], quaternion(R_tool)]),
        np.concatenate([[0.0, 0.0], quaternion(R_ref)]),
    )
    np.testing.assert_allclose(error, [0.0, 0.0, 0.3 * 0.8], atol=1e-12)


def test_one_pair_and_a_batch_give_the_same_error_to_the_last_bit():
    # Floats for one pair, numpy for many: one log map, so the same numbers.
    task = TaskSpace(("x", "y", "rx", "rz"))
    rng = np.random.default_rng(3)
    references = np.hstack([rng.normal(size=(50, 2)), exponential(rng.normal(size=(50, 3)))])
    turns = exponential(np.geomspace(1e-14, 3.1, 50)[:, None] * [0.6, 0.0, -0.8])
    measured = references.copy()
    measured[:, 2:] = [
        quaternion(rotation(turn) @ rotation(reference[2:]))
        for turn, reference in zip(turns, references, strict=True)
    ]
    measured[::2, 2:] *= -1.0
    batch = task.error(measured, references)
    for i in range(len(measured)):
        np.testing.assert_array_equal(task.error(measured[i], references[i]), batch[i])


@pytest.mark.parametrize("coordinates", [("x", "z"), POSE])
def test_the_pose_of_a_signal_is_drakes(coordinates):
    task = TaskSpace(coordinates)
    R = RotationMatrix(RollPitchYaw([0.3, -0.2, 1.1]))
    signal = task.from_pose([0.1, 0.2, 0.3], 2.0 * quaternion(R))  # need not be unit
    X = task.pose(signal)
    np.testing.assert_array_equal(X.translation(), task.to_world(signal))
    expected = R if task.rotations else RotationMatrix()
    np.testing.assert_allclose(X.rotation().matrix(), expected.matrix(), rtol=0, atol=1e-15)


def test_the_velocity_flags_are_the_tasks_rows_of_omega_and_v():
    assert TaskSpace(("x", "z", "ry")).velocity_flags == [False, True, False] + [True, False, True]
    assert TaskSpace(POSE).velocity_flags == [True] * 6


def test_the_angle_metrics_are_the_results_orientation_metrics():
    from rr_arm.results import METRIC_NAMES, ORIENTATION_METRIC_NAMES

    assert TaskSpace(("x", "y")).angle_metric_names == ()
    assert TaskSpace(("x", "y")).angle_metrics(np.zeros((3, 2)), np.ones((3, 2)), [0, 0]) == {}
    task = TaskSpace(("x", "y", "z", "rz"))
    assert task.angle_metric_names == ORIENTATION_METRIC_NAMES
    assert not set(task.angle_metric_names) & set(METRIC_NAMES)
    turned = np.array([[0, 0, 0, np.cos(a / 2), 0, 0, np.sin(a / 2)] for a in (0.1, 0.3, 0.2)])
    metrics = task.angle_metrics(turned, np.array([[0, 0, 0, 1, 0, 0, 0.0]] * 3), turned[-1])
    assert list(metrics) == list(ORIENTATION_METRIC_NAMES)
    expected = np.degrees([np.sqrt((0.01 + 0.09 + 0.04) / 3), 0.3, 0.0])
    np.testing.assert_allclose(list(metrics.values()), expected, rtol=0, atol=1e-12)


def test_the_ik_constraints_put_the_tool_at_a_pose_signal():
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    kinematics = designed(name="industrial_6r_pose").kinematics
    task, plant = kinematics.task, kinematics.plant
    home = kinematics.home_joint_positions
    signal = kinematics.forward(home + 0.2)
    ik = InverseKinematics(plant)
    task.add_ik_constraints(ik, plant=plant, frame=kinematics.end_effector_frame, signal=signal)
    result = Solve(ik.prog(), home)
    assert result.is_success()
    error = task.error(kinematics.forward(result.GetSolution(ik.q())), signal)
    # To the solver's tolerances: rr_arm.joint_path refines with Gauss–Newton steps.
    np.testing.assert_allclose(error[:3], np.zeros(3), rtol=0, atol=1e-8)
    np.testing.assert_allclose(error[3:], np.zeros(3), rtol=0, atol=1e-3)


def test_the_exponential_inverts_the_log_map_and_matches_drakes_angle_axis():
    rng = np.random.default_rng(3)
    for rotation_vector_in in [np.zeros(3), 1e-10 * np.ones(3), *rng.normal(size=(5, 3))]:
        q = exponential(rotation_vector_in)
        angle = np.linalg.norm(rotation_vector_in)
        if angle > 0.0:
            expected = RotationMatrix(AngleAxis(angle, rotation_vector_in / angle))
            np.testing.assert_allclose(rotation(q).matrix(), expected.matrix(), atol=1e-14)
        wrapped = rotation_vector_in
        if angle > np.pi:
            wrapped = rotation_vector_in * (1.0 - 2.0 * np.pi / angle)
        np.testing.assert_allclose(rotation_vector(q), wrapped, atol=1e-12)


@pytest.mark.parametrize("rotations", [("rx", "ry", "rz"), ("ry",), ("rx", "rz")])
def test_the_compiled_task_error_is_the_numpy_one(rotations):
    task = TaskSpace(("x", "y", "z", *rotations))
    system = TaskError(task=task)
    context = system.CreateDefaultContext()
    rng = np.random.default_rng(len(rotations))
    for angle in [0.0, 1e-11, 1e-5, 0.7, 3.1]:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        reference = np.concatenate([rng.normal(size=3), exponential(rng.normal(size=3))])
        turned = exponential(angle * axis)
        q = np.array(
            [
                *RotationMatrix(Quaternion(turned))
                .multiply(rotation(reference[3:]))
                .ToQuaternion()
                .wxyz()
            ]
        )
        measured = np.concatenate([rng.normal(size=3), -q if angle > 3 else q])
        system.get_input_port().FixValue(context, np.concatenate([measured, reference]))
        np.testing.assert_allclose(
            system.get_output_port().Eval(context),
            task.error(measured, reference),
            rtol=0,
            atol=1e-13,
        )


# 2. The reference: along the geodesic with the quintic time scaling.


def test_the_reference_orientation_is_the_geodesic_under_the_quintic_time_scaling():
    design = designed(name="redundant_7r_pose")
    task, path, trajectory = design.task, design.path, design.scenario.trajectory
    home = path.value(0.0)[:, 0]
    goal_rotation = RotationMatrix(RollPitchYaw(trajectory.goal_orientation))
    slerp = PiecewiseQuaternionSlerp(
        [0.0, 1.0], [Quaternion(task.quaternion(home)), goal_rotation.ToQuaternion()]
    )
    duration = trajectory.duration
    for t in [0.0, 0.37, 1.0, 2.5, 3.9, duration]:
        s, _, _ = quintic_time_scaling(t / duration)
        expected = slerp.orientation(float(s)).rotation()
        actual = rotation(task.quaternion(path.value(t)[:, 0]))
        np.testing.assert_allclose(actual.matrix(), expected, rtol=0, atol=1e-12)
    # Halfway the tool has turned half of the way, about the same axis.
    half = rotation(task.quaternion(path.value(duration / 2)[:, 0]))
    whole = drake_rotation_vector(goal_rotation @ rotation(task.quaternion(home)).inverse())
    np.testing.assert_allclose(
        drake_rotation_vector(half @ rotation(task.quaternion(home)).inverse()),
        0.5 * whole,
        atol=1e-12,
    )
    assert np.isclose(np.linalg.norm(whole), np.pi / 4, atol=1e-9)


def test_the_design_path_turns_at_the_references_angular_velocity():
    design = designed(name="industrial_6r_pose")
    task, path, rates = design.task, design.path, design.design_path.derivative(1)
    h = 1e-6
    for t in [0.3, 1.7, 2.5, 4.2]:
        before = rotation(task.quaternion(path.value(t - h)[:, 0]))
        after = rotation(task.quaternion(path.value(t + h)[:, 0]))
        omega = drake_rotation_vector(after @ before.inverse()) / (2 * h)
        np.testing.assert_allclose(rates.value(t)[3:, 0], omega, rtol=0, atol=1e-7)
        signal_rate = path.derivative(1).value(t)[:, 0]
        np.testing.assert_allclose(
            task.rate(path.value(t)[:, 0], signal_rate)[3:], omega, rtol=0, atol=1e-7
        )


# 3. The new arms' kinematics: forward kinematics and the spatial Jacobian.


@pytest.mark.parametrize("name", ARMS)
def test_the_task_jacobian_is_the_derivative_of_the_pose(name):
    kinematics = make_design(load_scenario(name=name)).kinematics
    rng = np.random.default_rng(7)
    theta = kinematics.home_joint_positions + rng.uniform(-0.3, 0.3, kinematics.num_joints)
    J = kinematics.jacobian(theta)
    signal = kinematics.forward(theta)
    h = 1e-6
    for j in range(kinematics.num_joints):
        step = np.zeros(kinematics.num_joints)
        step[j] = h
        plus, minus = kinematics.forward(theta + step), kinematics.forward(theta - step)
        np.testing.assert_allclose(J[:3, j], (plus[:3] - minus[:3]) / (2 * h), atol=1e-8)
        turn = rotation(plus[3:]) @ rotation(minus[3:]).inverse()
        np.testing.assert_allclose(J[3:, j], drake_rotation_vector(turn) / (2 * h), atol=1e-8)
    # The signal's quaternion is the tool frame's orientation from the plant.
    plant = kinematics.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, theta)
    X_WT = plant.CalcRelativeTransform(context, plant.world_frame(), plant.GetFrameByName("tool0"))
    np.testing.assert_allclose(signal[:3], X_WT.translation(), atol=1e-15)
    np.testing.assert_allclose(rotation(signal[3:]).matrix(), X_WT.rotation().matrix(), atol=1e-15)


def test_the_six_joint_arms_forward_kinematics_in_closed_form():
    # joint1 about z, joint2 and joint3 pitching about y, joint4 rolling about
    # x, joint5 pitching, joint6 rolling: the flange 0.1 m past joint5.
    kinematics = make_design(load_scenario(name="industrial_6r_pose")).kinematics
    theta = np.array([0.3, -0.5, 1.2, 0.4, 0.7, -0.2])

    def Rz(a):
        return RotationMatrix.MakeZRotation(a)

    def Ry(a):
        return RotationMatrix.MakeYRotation(a)

    def Rx(a):
        return RotationMatrix.MakeXRotation(a)

    X = RigidTransform(Rz(theta[0]), [0, 0, 0])
    for R, offset in [
        (Ry(theta[1]), [0, 0, 0.3]),
        (Ry(theta[2]), [0.4, 0, 0]),
        (Rx(theta[3]), [0.15, 0, 0]),
        (Ry(theta[4]), [0.2, 0, 0]),
        (Rx(theta[5]), [0.08, 0, 0]),
    ]:
        X = X @ RigidTransform(R, offset)
    X = X @ RigidTransform([0.02, 0, 0])
    signal = kinematics.forward(theta)
    np.testing.assert_allclose(signal[:3], X.translation(), atol=1e-14)
    np.testing.assert_allclose(rotation(signal[3:]).matrix(), X.rotation().matrix(), atol=1e-14)


# 4. Diagram level: the shipped arms track a pose.


@pytest.fixture(scope="module", params=ARMS)
def pose_runs(request):
    scenario = load_scenario(name=request.param)
    runs = {}
    for implementation in ("leaf_system", "compiled"):
        controller = dataclasses.replace(scenario.controller, implementation=implementation)
        design = make_design(dataclasses.replace(scenario, controller=controller))
        runs[implementation] = (design, simulate(design.scenario))
    return runs


def test_each_arm_holds_the_tools_pose_along_the_path_and_reaches_the_goal(pose_runs):
    design, result = pose_runs["leaf_system"]
    metrics = result.metrics()
    # Path law and feedforward: within a micrometre and a thousandth of a
    # degree of the moving pose, while the tool turns 45°.
    assert metrics["max_error_to_path"] < 1e-6
    assert metrics["max_orientation_error_to_path"] < 1e-3
    assert metrics["final_error"] < 1e-6
    assert metrics["final_orientation_error"] < 1e-3
    start, goal = result.path[0], result.path[-1]
    assert np.degrees(design.task.angle(goal, start)) == pytest.approx(45.0, abs=1e-6)
    assert np.linalg.norm(goal[:3] - start[:3]) > 0.35


def test_the_logged_pose_is_the_plants_pose_of_the_logged_joints(pose_runs):
    design, result = pose_runs["leaf_system"]
    plant = design.kinematics.plant
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName("tool0")
    for i in range(0, len(result.time), 37):
        plant.SetPositions(context, result.joint_positions[i])
        X_WT = plant.CalcRelativeTransform(context, plant.world_frame(), frame)
        np.testing.assert_allclose(result.ee_position[i, :3], X_WT.translation(), atol=1e-14)
        np.testing.assert_allclose(
            rotation(result.ee_position[i, 3:]).matrix(), X_WT.rotation().matrix(), atol=1e-14
        )


def test_both_implementations_track_the_same_pose(pose_runs):
    _, leaf = pose_runs["leaf_system"]
    _, compiled = pose_runs["compiled"]
    task = leaf.task
    assert task.distance(leaf.ee_position, compiled.ee_position).max() < 1e-9
    assert task.angle(leaf.ee_position, compiled.ee_position).max() < 1e-9
    np.testing.assert_allclose(
        leaf.joint_velocity_commands, compiled.joint_velocity_commands, rtol=0, atol=1e-8
    )


def test_the_reports_law_on_a_pose_task_trails_the_path_and_then_reaches_the_goal():
    scenario = load_scenario(
        name="industrial_6r_pose",
        text="controller: {design_model: report, reference: knots, feedforward: false}",
    )
    result = simulate(scenario)
    metrics = result.metrics()
    # It holds the next knot, 5% of the path ahead: it lags by design.
    assert 0.02 < metrics["max_error_to_path"] < 0.1
    assert metrics["final_error"] < 2e-3
    assert metrics["final_orientation_error"] < 0.1


def test_a_pose_runs_csv_holds_the_tools_quaternion(tmp_path):
    result = simulate(load_scenario(name="industrial_6r_pose"))
    result.to_csv(tmp_path / "run.csv")
    header = (tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    assert header[:8] == ["time", "x", "y", "z", "qw", "qx", "qy", "qz"]
    assert header[8:15] == ["x_ref", "y_ref", "z_ref", "qw_ref", "qx_ref", "qy_ref", "qz_ref"]
    data = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(np.linalg.norm(data[:, 4:8], axis=1), 1.0, atol=1e-10)


# 5. The tool offset and locked joints.


def test_the_tool_offset_is_the_end_effector_frame_moved_by_it():
    base = dict(
        model="package://rr_arm/models/redundant_7r.urdf",
        end_effector_frame="tool0",
        task_coordinates=list(POSE),
        home=[0.1, 0.8, 0.2, 1.4, -0.3, 0.94, 0.5],
    )
    offset = EndEffectorOffset(xyz=[0.01, -0.02, 0.1], rpy=[0.1, 0.2, 0.5])
    plain = make_arm_model(ArmConfig(**base)).kinematics()
    tool = make_arm_model(ArmConfig(**base, end_effector_offset=offset)).kinematics()
    theta = plain.home_joint_positions
    flange = plain.forward(theta)
    X_WE = RigidTransform(rotation(flange[3:]), flange[:3])
    expected = X_WE @ RigidTransform(RollPitchYaw(offset.rpy), offset.xyz)
    signal = tool.forward(theta)
    np.testing.assert_allclose(signal[:3], expected.translation(), atol=1e-15)
    np.testing.assert_allclose(
        rotation(signal[3:]).matrix(), expected.rotation().matrix(), atol=1e-15
    )


def test_a_locked_joint_is_held_out_of_the_task_at_its_position():
    base = dict(
        model="package://rr_arm/models/redundant_7r.urdf",
        end_effector_frame="tool0",
        task_coordinates=list(POSE),
    )
    full = make_arm_model(ArmConfig(**base, home=[0, 0.8, 0, 1.4, 0, 0.94, 0])).kinematics()
    locked = make_arm_model(
        ArmConfig(**base, locked_joints={"joint3": 0.3}, home=[0, 0.8, 1.4, 0, 0.94, 0])
    ).kinematics()
    assert locked.joint_names == ("joint1", "joint2", "joint4", "joint5", "joint6", "joint7")
    rng = np.random.default_rng(5)
    for _ in range(3):
        theta = rng.uniform(-1, 1, 6)
        np.testing.assert_allclose(
            locked.forward(theta), full.forward(np.insert(theta, 2, 0.3)), atol=1e-15
        )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "arm: {home: [0, 1]}",
            "arm.home: must hold one position per joint, 7 for "
            "package://rr_arm/models/redundant_7r.urdf in this order: joint1, joint2, joint3, "
            "joint4, joint5, joint6, joint7; got 2",
        ),
        (
            "arm: {locked_joints: {elbow: 0.1}}",
            "arm.locked_joints: package://rr_arm/models/redundant_7r.urdf has no joint 'elbow'",
        ),
        (
            "arm: {locked_joints: {joint2: 3.0}}",
            "arm.locked_joints.joint2: must lie within the joint's limits [-2.09, 2.09], got 3.0",
        ),
        (
            "arm: {end_effector_offset: {xyz: [0, 0]}}",
            "arm.end_effector_offset.xyz: must be 3 numbers",
        ),
        (
            "trajectory: {goal_orientation: [0, 1]}",
            "trajectory.goal_orientation: must be [roll, pitch, yaw] in rad",
        ),
        (
            "trajectory: {waypoints: [[0.5, 0.1, 0.4]], waypoint_orientations: [[0, 0, 0], "
            "[0, 0, 1]]}",
            "trajectory.waypoint_orientations: must hold one orientation per waypoint (1)",
        ),
        (
            "arm: {task_coordinates: [rx, ry]}",
            "arm.task_coordinates: must be a subset of x, y, z, rx, ry, rz in that order with "
            "at least one of x, y, z",
        ),
    ],
)
def test_bad_pose_fields_are_one_line_each(text, message):
    result = run_cli("simulate", "--scenario-name", "redundant_7r_pose", "--scenario-text", text)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert message in result.stderr


def test_an_orientation_for_a_position_task_is_refused():
    with pytest.raises(RrArmError, match="trajectory.goal_orientation: needs a task that tracks"):
        load_scenario(name="spatial_3r", text="trajectory: {goal_orientation: [0, 0, 0]}")


def test_a_waypoint_orientation_is_visited():
    scenario = load_scenario(
        name="redundant_7r_pose",
        text=(
            "trajectory: {waypoints: [[0.6, 0.15, 0.35]], waypoint_orientations: [[3.0, 0.2, 3.1]]}"
        ),
    )
    design = make_design(scenario)
    breaks = design.design_path.get_segment_times()
    at_waypoint = design.path.value(breaks[1])[:, 0]
    np.testing.assert_allclose(at_waypoint[:3], [0.6, 0.15, 0.35], atol=1e-12)
    np.testing.assert_allclose(
        rotation(at_waypoint[3:]).matrix(),
        RotationMatrix(RollPitchYaw([3.0, 0.2, 3.1])).matrix(),
        atol=1e-12,
    )


def test_a_pose_task_is_refused_by_the_position_only_api():
    from rr_arm import AddTvlqrController, ControllerConfig

    design = designed(name="industrial_6r_pose")
    with pytest.raises(RrArmError, match="for a pose task make a Design"):
        AddTvlqrController(
            builder=DiagramBuilder(),
            plant=design.kinematics.plant,
            end_effector_frame=design.kinematics.end_effector_frame,
            task_coordinates=list(POSE),
            path=design.path,
            config=ControllerConfig(),
            knot_period=0.1,
        )


# 6. The model's joint speed limits.

FAST = "trajectory: {duration: 0.5, knot_period: 0.1}\nsimulation: {duration: 1.5}"


def test_urdf_speed_limits_saturate_each_joint_at_its_models_limit():
    scenario = load_scenario(
        name="industrial_6r_pose", text=FAST + "\ncontroller: {max_joint_speed: urdf}"
    )
    design = make_design(scenario)
    limits = design.kinematics.plant.GetVelocityUpperLimits()
    assert design.controller.max_joint_speed == list(limits)
    result = simulate(scenario)
    peaks = np.abs(result.joint_velocity_commands).max(axis=0)
    assert (peaks <= limits + 1e-12).all()
    assert np.isclose(peaks[0], limits[0])  # joint1 (2.5 rad/s) would need 2.7
    assert result.speed_note() is None


def test_a_run_past_the_models_speed_limits_says_so():
    result = simulate(load_scenario(name="industrial_6r_pose", text=FAST))
    assert result.speed_note() == (
        "1 joint was commanded faster than the model's velocity limits, joint1 at 2.71 "
        "against 2.5; controller.max_joint_speed: urdf saturates the command at them"
    )
    assert simulate(load_scenario(name="industrial_6r_pose")).speed_note() is None


def test_per_joint_speed_limits_must_be_one_per_joint():
    with pytest.raises(RrArmError, match=r"must hold one limit per joint \(6\), got 2"):
        make_design(
            load_scenario(name="industrial_6r_pose", text="controller: {max_joint_speed: [1, 1]}")
        )


def test_an_integer_speed_limit_reads_as_a_number_in_text_and_in_a_file(tmp_path):
    assert load_scenario(text="controller: {max_joint_speed: 1}").controller.max_joint_speed == 1.0
    scenarios = tmp_path / "scenarios.yaml"
    scenarios.write_text(
        "base: &base\n  controller: {max_joint_speed: 1}\n"
        "other:\n  <<: *base\n  controller: {max_joint_speed: [2, 3]}\n"
    )
    assert load_scenario(filename=scenarios, name="base").controller.max_joint_speed == 1.0
    assert load_scenario(filename=scenarios, name="other").controller.max_joint_speed == [2, 3]


# 7. Studies on a pose task.


def test_a_sweep_of_a_pose_task_records_its_orientation_errors_and_resumes(tmp_path):
    from rr_arm.executors import InlineExecutor
    from rr_arm.sweep import Variations, sweep

    base = load_scenario(name="industrial_6r_pose")
    variations = Variations(grid={"controller.R": [1.0, 4.0]})
    results = tmp_path / "sweep.csv"
    rows = sweep(base, variations, executor=InlineExecutor(), results=results)
    header = results.read_text().splitlines()[0].split(",")
    assert header[-4:-1] == [
        "rms_orientation_error_to_path",
        "max_orientation_error_to_path",
        "final_orientation_error",
    ]
    # Each row is the run's own metrics.
    for row, scale in zip(rows, (1.0, 4.0), strict=True):
        R = (scale * np.eye(6)).tolist()
        direct = simulate(load_scenario(name="industrial_6r_pose", text=f"controller: {{R: {R}}}"))
        for name in ("max_orientation_error_to_path", "final_orientation_error"):
            assert row[name] == pytest.approx(direct.metrics()[name], rel=1e-6)
    again = sweep(base, variations, executor=InlineExecutor(), results=results)
    assert again == rows


# The 7R's flange turned 1 rad about its own axis at the start, with rotations
# weighed a hundred millionth of positions: the position reaches the goal and
# the orientation stays about 57° off it.
OFF_ORIENTATION = (
    "controller: {Q: [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 1, 0, 0, 0], "
    "[0, 0, 0, 1.0e-8, 0, 0], [0, 0, 0, 0, 1.0e-8, 0], [0, 0, 0, 0, 0, 1.0e-8]]}\n"
    "initial_joint_offset: [0, 0, 0, 0, 0, 0, 1.0]\n"
    "trajectory: {duration: 1.0}\nsimulation: {duration: 2.0}"
)


def test_a_pose_run_off_its_goal_orientation_has_not_converged_and_its_sweep_row_agrees():
    from rr_arm.executors import InlineExecutor
    from rr_arm.outcomes import ORIENTATION_TOLERANCE, POSITION_TOLERANCE
    from rr_arm.sweep import Variations, sweep

    base = load_scenario(name="redundant_7r_pose", text=OFF_ORIENTATION)
    result = simulate(base)
    metrics = result.metrics()
    assert metrics["final_error"] < 1e-3 * POSITION_TOLERANCE
    assert metrics["final_orientation_error"] == pytest.approx(57.3, abs=0.5)
    assert result.outcome() == "not converged: too slow (orientation)"
    note = result.convergence_note()
    assert note.startswith(f"final orientation error 57.3° > {ORIENTATION_TOLERANCE:g}°: ")
    assert "raise controller.Q's rotation weights" in note
    # Within a tolerance of 60°, it has.
    assert result.outcome(orientation_tolerance=60.0) == "converged"
    assert result.convergence_note(orientation_tolerance=60.0) is None
    (row,) = sweep(base, Variations(grid={"simulation.duration": [2.0]}), executor=InlineExecutor())
    assert row["outcome"] == result.outcome()
    assert row["final_orientation_error"] == pytest.approx(metrics["final_orientation_error"])


def test_drakes_differential_ik_in_compare_tracks_the_pose_with_its_rotation_flags():
    from rr_arm.compare import ORIENTATION_COLUMNS, _row, simulate_differential_ik

    result = simulate_differential_ik(designed(name="industrial_6r_pose"))
    row = _row(result, arm="nominal")
    # Open loop at the log period, it lags the turning tool a little and
    # reaches the goal pose; without its rotation flags it would not turn.
    assert row["max_orientation_error_to_path"] < 0.5
    assert row["final_orientation_error"] < 1e-3
    assert row["final_error"] < 1e-6
    assert set(ORIENTATION_COLUMNS) <= set(row)


# 8. Segments timed by their turn, notes that fit the run, quaternions on one side.

HOME_6R = [0.5740612269064527, 0.0, 0.17478238924999773]


def test_the_tool_turns_in_place():
    result = simulate(
        load_scenario(
            name="industrial_6r_pose",
            text=f"trajectory: {{goal: {HOME_6R}, goal_orientation: [0, 1.57, 0.785]}}",
        )
    )
    metrics = result.metrics()
    assert metrics["max_error_to_path"] < 1e-6
    assert metrics["max_orientation_error_to_path"] < 1e-3
    assert np.degrees(result.task.angle(result.path[-1], result.path[0])) == pytest.approx(
        np.degrees(0.785), abs=1e-6
    )


def test_a_short_segment_with_a_large_turn_takes_its_share_of_the_time():
    # 10 µm to the waypoint while the tool turns 29°: timed by |Δp| alone it
    # would take a fraction of a millisecond.
    scenario = load_scenario(
        name="industrial_6r_pose",
        text=(
            "trajectory: {waypoints: [[0.57407, 0, 0.17478238925]], "
            "waypoint_orientations: [[0, 1.57, 0.5]]}"
        ),
    )
    design = make_design(scenario)
    breaks = design.design_path.get_segment_times()
    turn, move = 0.5, np.linalg.norm(np.subtract([0.42, 0.35, 0.27], [0.57407, 0, 0.17478]))
    second_turn = np.radians(45) - 0.5
    lengths = [np.hypot(1e-5, turn), np.hypot(move, abs(second_turn))]
    assert breaks[1] == pytest.approx(5.0 * lengths[0] / sum(lengths), rel=1e-3)
    metrics = simulate(scenario).metrics()
    assert metrics["max_orientation_error_to_path"] < 1e-3


def test_the_notes_advise_what_would_change_the_run():
    saturated = simulate(
        load_scenario(name="industrial_6r_pose", text="controller: {max_joint_speed: 0.05}")
    )
    note = saturated.convergence_note()
    assert "the joint speed limit (controller.max_joint_speed) held the command back" in note
    assert "feedforward" not in note
    slow = simulate(
        load_scenario(text="controller: {R: [[10, 0], [0, 10]]}\nsimulation: {duration: 5.5}")
    )
    note = slow.convergence_note()
    # The report's design model is already in use; feedforward is not.
    assert note.endswith("lower controller.R or use feedforward so the tip keeps up with the path")
    assert "report design model" not in note


def test_the_logged_quaternion_stays_on_the_references_side_through_a_half_turn():
    result = simulate(
        load_scenario(
            name="industrial_6r_pose", text="trajectory: {goal_orientation: [0, 1.57, 3.14159]}"
        )
    )
    task = result.task
    dots = np.sum(task.quaternion(result.ee_position) * task.quaternion(result.reference), axis=1)
    assert (dots > 0.999).all()
    steps = np.linalg.norm(np.diff(task.quaternion(result.ee_position), axis=0), axis=1)
    assert steps.max() < 0.05
