import math

import numpy as np
import pytest

from rr_arm import ArmConfig, RrArmError, arm_urdf, make_arm_kinematics
from rr_arm.arm_models import make_arm_model
from rr_arm.planar_2r import rr_inverse
from rr_arm.scipy_loop import fk, jacobian

LENGTH_CASES = [(0.5, 0.5), (0.55, 0.45), (0.8, 0.3)]
BEND = 0.1


@pytest.fixture(params=LENGTH_CASES, ids=lambda lengths: f"L={lengths}")
def config(request):
    return ArmConfig(link_lengths=list(request.param), home_bend=BEND)


@pytest.fixture
def kinematics(config):
    return make_arm_kinematics(config)


def inverse(p, config):
    return rr_inverse(p, link_lengths=config.link_lengths, home_bend=config.home_bend)


def random_poses(count, seed=0):
    return np.random.default_rng(seed).uniform(-math.pi, math.pi, size=(count, 2))


def test_plant_is_welded_two_joint_arm(kinematics):
    plant = kinematics.plant
    assert plant.num_positions() == 2
    assert plant.num_velocities() == 2
    assert plant.HasFrameNamed("ee")
    for name in ("joint1", "joint2"):
        axis = plant.GetJointByName(name).revolute_axis()
        np.testing.assert_array_equal(axis, [0, 0, 1])


def test_forward_kinematics_matches_closed_form(kinematics, config):
    for theta in random_poses(50):
        np.testing.assert_allclose(
            kinematics.forward(theta), fk(theta, config.link_lengths), atol=1e-14
        )


def test_tip_stays_in_the_plane(kinematics):
    assert kinematics.world_position([0.3, -1.2])[2] == pytest.approx(0.0, abs=1e-15)


def test_jacobian_matches_closed_form(kinematics, config):
    for theta in random_poses(50, seed=1):
        np.testing.assert_allclose(
            kinematics.jacobian(theta), jacobian(theta, config.link_lengths), atol=1e-14
        )


def test_jacobian_matches_central_differences(kinematics):
    step = 1e-6
    for theta in random_poses(20, seed=2):
        columns = [
            (kinematics.forward(theta + step * e) - kinematics.forward(theta - step * e))
            / (2 * step)
            for e in np.eye(2)
        ]
        np.testing.assert_allclose(kinematics.jacobian(theta), np.column_stack(columns), atol=1e-8)


def test_workspace_radii_are_the_reach_at_the_elbow_limits(config):
    l1, l2 = config.link_lengths
    inner = math.sqrt(l1**2 + l2**2 - 2 * l1 * l2 * math.cos(BEND))
    outer = math.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * math.cos(BEND))
    workspace = make_arm_model(config).workspace
    assert workspace.inner_radius == pytest.approx(inner, rel=1e-14)
    assert workspace.outer_radius == pytest.approx(outer, rel=1e-14)


def test_ik_round_trip_on_the_home_elbow_branch(kinematics, config):
    rng = np.random.default_rng(3)
    for _ in range(200):
        theta = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(BEND, math.pi - BEND)])
        p = fk(theta, config.link_lengths)
        solved = inverse(p, config)
        assert BEND - 1e-12 <= solved[1] <= math.pi - BEND + 1e-12
        np.testing.assert_allclose(kinematics.forward(solved), p, atol=1e-12)
        # Same branch, so the same angles up to a turn of the shoulder.
        np.testing.assert_allclose(np.angle(np.exp(1j * (solved - theta))), 0.0, atol=1e-7)


def test_ik_of_the_home_tip_is_the_home_pose(kinematics, config):
    home = kinematics.home_joint_positions
    np.testing.assert_allclose(home, [BEND, BEND])
    np.testing.assert_allclose(inverse(kinematics.forward(home), config), home, atol=1e-12)


def test_report_start_point():
    kinematics = make_arm_kinematics(ArmConfig())
    np.testing.assert_allclose(kinematics.forward([0.1, 0.1]), [0.987, 0.149], atol=1e-3)


def test_link_points_are_the_base_the_elbow_and_the_tip(kinematics, config):
    theta = np.array([0.4, 1.1])
    l1, _ = config.link_lengths
    elbow = l1 * np.array([math.cos(0.4), math.sin(0.4), 0.0])
    tip = np.append(fk(theta, config.link_lengths), 0.0)
    np.testing.assert_allclose(kinematics.link_points(theta), [np.zeros(3), elbow, tip], atol=1e-14)


@pytest.mark.parametrize("lengths", [(0.5, 0.0), (-0.5, 0.5), (0.5,), (0.5, float("nan"))])
def test_bad_link_lengths_raise(lengths):
    with pytest.raises(RrArmError, match="link_lengths"):
        arm_urdf(link_lengths=lengths)
