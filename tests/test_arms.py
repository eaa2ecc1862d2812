"""The shipped 3R arms against closed forms derived by hand, and every shipped URDF's validity.

The closed forms here share no code with rr_arm: planar_3r is a chain of three
revolute joints about +z with links along each frame's +x; spatial_3r turns a
column about +z and pitches two links about +y (Ry(θ) takes +x to
(cos θ, 0, −sin θ), so a positive pitch points the arm down).
"""

import csv
import functools
import math
import shutil
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_are

from rr_arm import (
    ArmConfig,
    MakeClosedLoop,
    TrajectoryConfig,
    load_scenario,
    make_arm_kinematics,
    make_design,
    make_joint_path,
    make_path,
    simulate,
    solve_joint_path,
)
from rr_arm.arm import models_directory
from rr_arm.scipy_loop import fk as rr_fk

PLANAR_LENGTHS = (0.4, 0.35, 0.25)
# spatial_3r: joint2 sits this high above joint1; then the upper arm and the forearm.
COLUMN_HEIGHT, UPPER_ARM, FOREARM = 0.3, 0.4, 0.35
ARMS = ("planar_3r", "spatial_3r")
URDFS = tuple(sorted(path.name for path in models_directory().glob("*.urdf")))
MOVING_JOINT_TYPES = ("revolute", "continuous", "prismatic")
# The IK check grid's spacing (s), and the knot period of both scenarios (s).
GRID = 1e-3
KNOT_PERIOD = 0.1
# rr_arm polishes each IK solution to the exact minimum-motion point (FK(θ) = p
# with the step in J's row space), to rounding: this allows 1e-12 rad per step
# along the redundant direction.
IK_NULL_SLACK = 1e-12


# Closed forms, vectorized over any leading axes of theta (…×n).


def planar_fk(theta):
    """[x, y] of planar_3r's tip: Σ L_i (cos φ_i, sin φ_i), φ_i = θ_1 + … + θ_i."""
    phi = np.cumsum(theta, axis=-1)
    lengths = np.array(PLANAR_LENGTHS)
    return np.stack(
        [np.sum(lengths * np.cos(phi), axis=-1), np.sum(lengths * np.sin(phi), axis=-1)], axis=-1
    )


def planar_jacobian(theta):
    """∂p/∂θ_j = Σ_{i ≥ j} L_i (−sin φ_i, cos φ_i): joint j turns every link from j on."""
    phi = np.cumsum(theta, axis=-1)
    lengths = np.array(PLANAR_LENGTHS)
    # Reverse cumulative sums over the links i ≥ j.
    dx = np.flip(np.cumsum(np.flip(-lengths * np.sin(phi), -1), -1), -1)
    dy = np.flip(np.cumsum(np.flip(lengths * np.cos(phi), -1), -1), -1)
    return np.stack([dx, dy], axis=-2)


def planar_joint_points(theta):
    """Joint 1, 2, 3 and the tip of planar_3r in the world (4×3, z = 0)."""
    phi = np.cumsum(theta)
    points = [np.zeros(3)]
    for length, angle in zip(PLANAR_LENGTHS, phi, strict=True):
        points.append(points[-1] + length * np.array([math.cos(angle), math.sin(angle), 0.0]))
    return np.array(points)


def spatial_fk(theta):
    """[x, y, z] of spatial_3r's tip: reach r = L2 cos θ2 + L3 cos(θ2 + θ3) turned by θ1.

    z = H − L2 sin θ2 − L3 sin(θ2 + θ3): a positive pitch lowers the arm.
    """
    t1, t2, t3 = theta[..., 0], theta[..., 1], theta[..., 2]
    r = UPPER_ARM * np.cos(t2) + FOREARM * np.cos(t2 + t3)
    z = COLUMN_HEIGHT - UPPER_ARM * np.sin(t2) - FOREARM * np.sin(t2 + t3)
    return np.stack([r * np.cos(t1), r * np.sin(t1), z], axis=-1)


def spatial_jacobian(theta):
    """Column 1 = r (−sin θ1, cos θ1, 0); columns 2, 3 = (∂r cos θ1, ∂r sin θ1, ∂z)."""
    t1, t2, t3 = theta[..., 0], theta[..., 1], theta[..., 2]
    c1, s1 = np.cos(t1), np.sin(t1)
    r = UPPER_ARM * np.cos(t2) + FOREARM * np.cos(t2 + t3)
    dr2 = -UPPER_ARM * np.sin(t2) - FOREARM * np.sin(t2 + t3)
    dz2 = -UPPER_ARM * np.cos(t2) - FOREARM * np.cos(t2 + t3)
    dr3 = -FOREARM * np.sin(t2 + t3)
    dz3 = -FOREARM * np.cos(t2 + t3)
    zero = np.zeros_like(t1)
    return np.stack(
        [
            np.stack([-r * s1, dr2 * c1, dr3 * c1], axis=-1),
            np.stack([r * c1, dr2 * s1, dr3 * s1], axis=-1),
            np.stack([zero, dz2, dz3], axis=-1),
        ],
        axis=-2,
    )


def spatial_joint_points(theta):
    """Joint 1 (base), joint 2 (column top), joint 3 (elbow) and the tip of spatial_3r."""
    t1, t2 = theta[0], theta[1]
    shoulder = np.array([0.0, 0.0, COLUMN_HEIGHT])
    elbow = shoulder + UPPER_ARM * np.array(
        [math.cos(t2) * math.cos(t1), math.cos(t2) * math.sin(t1), -math.sin(t2)]
    )
    return np.array([np.zeros(3), shoulder, elbow, spatial_fk(np.asarray(theta))])


CLOSED_FORMS = {
    "planar_3r": (planar_fk, planar_jacobian, planar_joint_points),
    "spatial_3r": (spatial_fk, spatial_jacobian, spatial_joint_points),
}


def urdf_tree(filename):
    return ET.parse(models_directory() / filename).getroot()


def urdf_limits(filename):
    """{joint name: (lower, upper)} of the URDF's moving joints, in document order."""
    return {
        joint.get("name"): (
            float(joint.find("limit").get("lower")),
            float(joint.find("limit").get("upper")),
        )
        for joint in urdf_tree(filename).findall("joint")
        if joint.get("type") in MOVING_JOINT_TYPES
    }


def random_poses(name, count, seed):
    lower, upper = np.array(list(urdf_limits(f"{name}.urdf").values())).T
    return np.random.default_rng(seed).uniform(lower, upper, size=(count, len(lower)))


def quintic_path(t, start, goal, duration):
    """p(t) and ṗ(t) of the rest-to-rest quintic s = 10τ³ − 15τ⁴ + 6τ⁵, τ = t / T."""
    tau = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)[..., None]
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    s_dot = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
    return start + (goal - start) * s, (goal - start) * s_dot


@functools.cache
def nominal(name):
    """The scenario, its kinematics and joint path, and θ̄ on the 1 ms grid and a finer one."""
    scenario = load_scenario(name=name)
    kinematics = make_arm_kinematics(scenario.arm)
    joint_path = make_joint_path(scenario.arm, scenario.trajectory)
    fk_of, _, _ = CLOSED_FORMS[name]
    home = np.array(scenario.arm.home, dtype=float)
    duration = scenario.trajectory.duration
    grid = np.arange(round(duration / GRID) + 1) * GRID
    # A finer grid, with most of its times between the IK's grid points.
    fine = np.linspace(0.0, duration, 20_011)
    return {
        "scenario": scenario,
        "kinematics": kinematics,
        "joint_path": joint_path,
        "home": home,
        "start": fk_of(home),
        "goal": np.array(scenario.trajectory.goal, dtype=float),
        "duration": duration,
        "grid": grid,
        "theta_grid": np.array([joint_path.value(t) for t in grid]),
        "fine": fine,
        "theta_fine": np.array([joint_path.value(t) for t in fine]),
    }


def path_of(arm, t):
    return quintic_path(t, arm["start"], arm["goal"], arm["duration"])


# 1. Forward kinematics and the task Jacobian.


@pytest.mark.parametrize("name", ARMS)
def test_forward_kinematics_matches_the_closed_form(name):
    kinematics = nominal(name)["kinematics"]
    fk_of, _, _ = CLOSED_FORMS[name]
    for theta in random_poses(name, 50, seed=10):
        np.testing.assert_allclose(kinematics.forward(theta), fk_of(theta), rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", ARMS)
def test_planar_tip_stays_in_the_plane_and_spatial_world_position_is_the_task(name):
    kinematics = nominal(name)["kinematics"]
    fk_of, _, _ = CLOSED_FORMS[name]
    for theta in random_poses(name, 10, seed=11):
        expected = fk_of(theta)
        # planar_3r's z is untracked but must be 0: every axis is +z, every offset along x.
        world = np.append(expected, 0.0) if name == "planar_3r" else expected
        np.testing.assert_allclose(kinematics.world_position(theta), world, rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", ARMS)
def test_jacobian_matches_the_closed_form(name):
    kinematics = nominal(name)["kinematics"]
    _, jacobian_of, _ = CLOSED_FORMS[name]
    for theta in random_poses(name, 50, seed=12):
        np.testing.assert_allclose(
            kinematics.jacobian(theta), jacobian_of(theta), rtol=0, atol=1e-13
        )


@pytest.mark.parametrize("name", ARMS)
def test_jacobian_matches_central_differences_of_forward(name):
    kinematics = nominal(name)["kinematics"]
    step = 1e-6
    for theta in random_poses(name, 20, seed=13):
        columns = [
            (kinematics.forward(theta + step * e) - kinematics.forward(theta - step * e))
            / (2 * step)
            for e in np.eye(len(theta))
        ]
        # O(step²) truncation plus ~eps/step rounding: well under 1e-8.
        np.testing.assert_allclose(
            kinematics.jacobian(theta), np.column_stack(columns), rtol=0, atol=1e-8
        )


# 2. Link points.


@pytest.mark.parametrize("name", ARMS)
def test_link_points_are_the_joints_and_the_tip(name):
    kinematics = nominal(name)["kinematics"]
    _, _, joint_points_of = CLOSED_FORMS[name]
    poses = [nominal(name)["home"], np.zeros(3), np.array([0.7, -1.1, 2.0])]
    poses += list(random_poses(name, 3, seed=14))
    for theta in poses:
        np.testing.assert_allclose(
            kinematics.link_points(theta), joint_points_of(theta), rtol=0, atol=1e-13
        )


# 3. Joint limits.


@pytest.mark.parametrize(
    "filename, config",
    [
        ("rr_arm.urdf", ArmConfig()),
        ("planar_3r.urdf", None),
        ("spatial_3r.urdf", None),
    ],
)
def test_joint_limits_are_the_urdf_limits(filename, config):
    if config is None:
        config = load_scenario(name=filename.removesuffix(".urdf")).arm
    kinematics = make_arm_kinematics(config)
    limits = urdf_limits(filename)
    # A serial chain: the plant's position order is the URDF's joint order, as
    # the closed forms assume.
    assert kinematics.joint_names == tuple(limits)
    lower, upper = np.array(list(limits.values())).T
    np.testing.assert_array_equal(kinematics.lower_limits, lower)
    np.testing.assert_array_equal(kinematics.upper_limits, upper)


# 4. The nominal joint path.


@pytest.mark.parametrize("name", ARMS)
def test_joint_path_starts_at_home(name):
    arm = nominal(name)
    np.testing.assert_allclose(arm["joint_path"].value(0.0), arm["home"], rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", ARMS)
def test_joint_path_puts_the_tip_on_the_path(name):
    arm = nominal(name)
    fk_of, _, _ = CLOSED_FORMS[name]
    knots = np.arange(round(arm["duration"] / KNOT_PERIOD) + 1) * KNOT_PERIOD
    theta_knots = np.array([arm["joint_path"].value(t) for t in knots])
    np.testing.assert_allclose(fk_of(theta_knots), path_of(arm, knots)[0], rtol=0, atol=1e-9)
    # Between the 1 ms IK points θ̄ is a cubic Hermite spline; its error is
    # O(GRID⁴ · |θ̄⁗|), far below 1e-9.
    p_fine = path_of(arm, arm["fine"])[0]
    np.testing.assert_allclose(fk_of(arm["theta_fine"]), p_fine, rtol=0, atol=1e-9)


def max_joint_speed(arm, jacobian_of):
    """max ‖J⁺ ṗ‖ along the path (rad/s), the speed of the minimum-norm joint motion."""
    J = jacobian_of(arm["theta_fine"])
    p_dot = path_of(arm, arm["fine"])[1]
    return np.linalg.norm(np.einsum("kij,kj->ki", np.linalg.pinv(J), p_dot), axis=1).max()


@pytest.mark.parametrize("name", ARMS)
def test_joint_path_is_continuous(name):
    """|θ̄(t + h) − θ̄(t)| ≤ ∫ ‖θ̄'‖ ≤ (max ‖J⁺ ṗ‖) h: no jump to another IK branch.

    θ̄' = J⁺ ṗ along a minimum-motion path (J⁻¹ ṗ for the square spatial_3r).
    The maximum is taken on the 0.25 ms fine grid; between its points the speed
    changes by far under 1% (|θ̄''| is a few rad/s²), and the IK's redundant
    direction may add IK_NULL_SLACK per step. A branch jump would be ≥ 0.1 rad,
    a hundred times this bound.
    """
    arm = nominal(name)
    _, jacobian_of, _ = CLOSED_FORMS[name]
    bound = 1.01 * max_joint_speed(arm, jacobian_of) * GRID + IK_NULL_SLACK
    steps = np.linalg.norm(np.diff(arm["theta_grid"], axis=0), axis=1)
    assert steps.max() <= bound
    # And the bound is not vacuous: the fastest step nearly reaches it.
    assert steps.max() >= 0.9 * bound


@pytest.mark.parametrize("name", ARMS)
def test_joint_path_stays_within_the_urdf_limits(name):
    arm = nominal(name)
    lower, upper = np.array(list(urdf_limits(f"{name}.urdf").values())).T
    for theta in (arm["theta_grid"], arm["theta_fine"]):
        assert (theta >= lower).all() and (theta <= upper).all()


def test_redundant_joint_path_moves_the_least():
    """planar_3r's dθ̄/dt (central differences of the IK points) ≈ J⁺ ṗ, ⊥ null(J).

    Each IK step minimizes ‖θ_k − θ_{k−1}‖² subject to FK(θ_k) = p(t_k), so it
    lies in range(J(θ_k)ᵀ): n_kᵀ(θ_k − θ_{k−1}) = 0 for the unit null vector n_k.
    The forward step is orthogonal to n_{k+1} instead, so
    |n_kᵀ(θ_{k+1} − θ_k)| ≤ |n_{k+1} − n_k| |θ_{k+1} − θ_k| ≤ h² max|ṅ| max‖θ̄'‖,
    and the central difference D_k has |n_kᵀ D_k| ≤ (h/2) max|ṅ| max‖θ̄'‖, plus
    IK_NULL_SLACK / h for rounding in the IK polish. In range(Jᵀ),
    J D_k = (p_{k+1} − p_{k−1}) / 2h + O(h²) = ṗ + O(h²): 1e-6 m/s allows for
    it. A path that resolved the redundancy any other way (e.g. holding a joint)
    would have a null-space speed of order ‖θ̄'‖ ≈ 0.8 rad/s.
    """
    arm = nominal("planar_3r")
    theta, times, h = arm["theta_grid"], arm["grid"], GRID
    D = (theta[2:] - theta[:-2]) / (2 * h)
    inner = theta[1:-1]
    J = planar_jacobian(inner)
    p_dot = path_of(arm, times[1:-1])[1]
    # The unit null vector of each 2×3 J, its sign kept continuous along the path.
    null = np.linalg.svd(J)[2][:, -1, :]
    for k in range(1, len(null)):
        if null[k] @ null[k - 1] < 0.0:
            null[k] = -null[k]
    null_rate = np.linalg.norm(np.diff(null, axis=0), axis=1).max() / h
    speed = max_joint_speed(arm, planar_jacobian)
    null_tolerance = 0.5 * h * null_rate * speed + IK_NULL_SLACK / h
    range_tolerance = 1e-6

    np.testing.assert_allclose(np.einsum("ki,ki->k", null, D), 0.0, rtol=0, atol=null_tolerance)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", J, D), p_dot, rtol=0, atol=range_tolerance)
    # Together: D − J⁺ṗ = J⁺(J D − ṗ) + n nᵀ D.
    pinv = np.linalg.pinv(J)
    pinv_norm = np.linalg.norm(pinv, ord=2, axis=(1, 2)).max()
    np.testing.assert_allclose(
        D,
        np.einsum("kij,kj->ki", pinv, p_dot),
        rtol=0,
        atol=null_tolerance + pinv_norm * range_tolerance,
    )


# 5. Drake's IK against the law of cosines on the report's 2R.


def test_numeric_ik_matches_the_analytic_two_link_path():
    config, trajectory = ArmConfig(), TrajectoryConfig()
    kinematics = make_arm_kinematics(config)
    home = kinematics.home_joint_positions
    path = make_path(trajectory, start=rr_fk(home, (0.5, 0.5)))
    numeric = solve_joint_path(
        kinematics=kinematics, path=path, knot_period=0.1, min_singular_value=0.01, analytic=None
    )
    analytic = make_joint_path(config, trajectory)
    assert type(numeric).__name__ == "SampledJointPath"
    assert type(analytic).__name__ == "AnalyticJointPath"
    # The solved points every SOLVE_SPACING and, between them, the Hermite
    # spline (O(SOLVE_SPACING⁴) error).
    for t in np.linspace(0.0, trajectory.duration, 5_003):
        np.testing.assert_allclose(numeric.value(t), analytic.value(t), rtol=0, atol=1e-9)


# 6. The simulated closed loop.


@pytest.fixture(scope="module")
def results():
    return {name: simulate(load_scenario(name=name)) for name in ARMS}


@pytest.mark.parametrize("name", ARMS)
def test_logged_tip_is_the_forward_kinematics_of_the_logged_joints(results, name):
    result = results[name]
    fk_of, _, _ = CLOSED_FORMS[name]
    np.testing.assert_allclose(
        result.ee_position, fk_of(result.joint_positions), rtol=0, atol=1e-12
    )


@pytest.mark.parametrize("name", ARMS)
def test_logged_reference_is_the_held_next_knot(results, name):
    """Over [t_k, t_{k+1}) the reference is p(t_{k+1}); from 4.9 s on, the goal."""
    result, arm = results[name], nominal(name)
    samples = np.arange(len(result.time))
    np.testing.assert_allclose(result.time, 0.01 * samples, rtol=0, atol=1e-12)
    # Ten 10 ms samples per 0.1 s knot: sample i lies in [t_k, t_{k+1}), k = i // 10.
    last = round(arm["duration"] / KNOT_PERIOD)
    held = np.minimum(samples // 10 + 1, last)
    expected = path_of(arm, held * KNOT_PERIOD)[0]
    np.testing.assert_allclose(result.reference, expected, rtol=0, atol=1e-14)


@pytest.mark.parametrize("name", ARMS)
def test_arm_converges_to_its_goal_as_the_closed_loop_predicts(results, name):
    """|e(6 s)| ≤ 1.1 ‖expm(−J K · 1 s)‖₂ |e(5 s)|.

    From 4.9 s on the block holds the last knot, the goal, with the last gain
    K (designed at J = J(θ̄(5 s))). The reference is constant, so the tip's
    error e = x − goal obeys ė = J(θ) u = −J(θ) K e; linearized at the goal,
    ė = −J K e and e(6) = expm(−J K) e(5). The 10% covers J(θ) ≠ J(θ̄(5)) over
    the few millimetres (and milliradians) of error left at 5 s.
    """
    result, arm = results[name], nominal(name)
    schedule = MakeClosedLoop(make_design(arm["scenario"])).controller.schedule
    J, K = schedule.jacobians[-1], schedule.gains[-1]
    _, jacobian_of, _ = CLOSED_FORMS[name]
    # The model behind the bound: J at the goal's nominal pose, and K the
    # report design's LQR (A = I, B = J, Q = I, R = I): K = R⁻¹ Jᵀ P.
    np.testing.assert_allclose(J, jacobian_of(schedule.joint_positions[-1]), rtol=0, atol=1e-13)
    m, n = J.shape
    P = solve_continuous_are(np.eye(m), J, np.eye(m), np.eye(n))
    np.testing.assert_allclose(K, J.T @ P, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.goal, arm["goal"], rtol=0, atol=1e-14)

    e5 = result.ee_position[np.isclose(result.time, 5.0, rtol=0, atol=1e-12)][0] - arm["goal"]
    final = np.linalg.norm(result.ee_position[-1] - arm["goal"])
    assert final <= 1.1 * np.linalg.norm(expm(-J @ K * 1.0), 2) * np.linalg.norm(e5)
    # It converges: far below the error left when the path ended.
    assert final < 0.2 * np.linalg.norm(e5)


@pytest.mark.parametrize(
    "name, header",
    [
        ("planar_3r", "time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,theta3,u1,u2,u3"),
        (
            "spatial_3r",
            "time,x,y,z,x_ref,y_ref,z_ref,x_path,y_path,z_path,theta1,theta2,theta3,u1,u2,u3",
        ),
    ],
)
def test_csv_header_names_the_task_coordinates_and_the_three_joints(
    results, name, header, tmp_path
):
    path = tmp_path / f"{name}.csv"
    results[name].to_csv(path)
    with open(path) as f:
        rows = list(csv.reader(f))
    assert rows[0] == header.split(",")
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (len(results[name].time), len(rows[0]))


# 7. The shipped URDFs.


@pytest.mark.parametrize("filename", URDFS)
def test_urdf_passes_urdfdom_check_urdf(filename):
    check_urdf = shutil.which("check_urdf")
    if check_urdf is None:
        pytest.skip(
            "check_urdf not found: install urdfdom's tools (apt-get install liburdfdom-tools)"
        )
    completed = subprocess.run(
        [check_urdf, str(models_directory() / filename)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert "Successfully Parsed XML" in completed.stdout


def moved_links(robot):
    """The links that some moving joint moves: below a moving joint in the tree."""
    children = {}
    for joint in robot.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(joint)
    moved, stack = set(), [(robot_root(robot), False)]
    while stack:
        link, is_moved = stack.pop()
        if is_moved:
            moved.add(link)
        for joint in children.get(link, []):
            stack.append(
                (joint.find("child").get("link"), is_moved or joint.get("type") != "fixed")
            )
    return moved


def robot_root(robot):
    child_links = {joint.find("child").get("link") for joint in robot.findall("joint")}
    (root,) = [
        link.get("name") for link in robot.findall("link") if link.get("name") not in child_links
    ]
    return root


@pytest.mark.parametrize("filename", URDFS)
def test_urdf_has_limits_inertias_and_no_world_link(filename):
    robot = urdf_tree(filename)
    for joint in robot.findall("joint"):
        if joint.get("type") == "revolute":
            limit = joint.find("limit")
            assert limit is not None, f"{joint.get('name')} has no <limit>"
            assert float(limit.get("lower")) < float(limit.get("upper"))
    links = {link.get("name"): link for link in robot.findall("link")}
    assert "world" not in links, "rr_arm welds the base to the world itself"
    # Frames on a fixed joint (the tracked point, a flange) need no mass.
    moved = moved_links(robot) - {"ee", "tool0"}
    # Every shipped arm has at least its joints' child links to carry mass.
    assert len(moved) >= sum(j.get("type") == "revolute" for j in robot.findall("joint"))
    for name in moved:
        inertial = links[name].find("inertial")
        assert inertial is not None, f"{name} is moved by a joint but has no <inertial>"
        assert float(inertial.find("mass").get("value")) > 0.0
