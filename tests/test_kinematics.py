import math

import numpy as np
import pytest
from independent_loop import fk, jacobian

from rr_arm import ArmKinematics, RrArmError, arm_urdf

LENGTH_CASES = [(0.5, 0.5), (0.55, 0.45), (0.8, 0.3)]


@pytest.fixture(params=LENGTH_CASES, ids=lambda lengths: f"L={lengths}")
def kinematics(request):
    return ArmKinematics(link_lengths=request.param, home_bend=0.1)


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


def test_forward_kinematics_matches_closed_form(kinematics):
    for theta in random_poses(50):
        np.testing.assert_allclose(
            kinematics.forward(theta), fk(theta, kinematics.link_lengths), atol=1e-14
        )


def test_tip_stays_in_the_plane(kinematics):
    kinematics.plant.SetPositions(kinematics._context, [0.3, -1.2])
    p = kinematics.plant.CalcPointsPositions(
        kinematics._context,
        kinematics.plant.GetFrameByName("ee"),
        np.zeros(3),
        kinematics.plant.world_frame(),
    )
    assert p[2, 0] == pytest.approx(0.0, abs=1e-15)


def test_jacobian_matches_closed_form(kinematics):
    for theta in random_poses(50, seed=1):
        np.testing.assert_allclose(
            kinematics.jacobian(theta), jacobian(theta, kinematics.link_lengths), atol=1e-14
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


def test_workspace_radii_are_the_reach_at_the_elbow_limits(kinematics):
    l1, l2 = kinematics.link_lengths
    bend = kinematics.home_bend
    inner = math.sqrt(l1**2 + l2**2 - 2 * l1 * l2 * math.cos(bend))
    outer = math.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * math.cos(bend))
    assert kinematics.workspace.inner_radius == pytest.approx(inner, rel=1e-14)
    assert kinematics.workspace.outer_radius == pytest.approx(outer, rel=1e-14)


def test_ik_round_trip_on_the_home_elbow_branch(kinematics):
    rng = np.random.default_rng(3)
    bend = kinematics.home_bend
    for _ in range(200):
        theta = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(bend, math.pi - bend)])
        p = fk(theta, kinematics.link_lengths)
        solved = kinematics.inverse(p)
        assert bend - 1e-12 <= solved[1] <= math.pi - bend + 1e-12
        np.testing.assert_allclose(kinematics.forward(solved), p, atol=1e-12)
        # Same branch, so the same angles up to a turn of the shoulder.
        np.testing.assert_allclose(np.angle(np.exp(1j * (solved - theta))), 0.0, atol=1e-7)


def test_ik_of_the_home_tip_is_the_home_pose(kinematics):
    home = kinematics.home_joint_positions
    np.testing.assert_allclose(kinematics.inverse(kinematics.forward(home)), home, atol=1e-12)


def test_report_start_point():
    kinematics = ArmKinematics(link_lengths=[0.5, 0.5], home_bend=0.1)
    np.testing.assert_allclose(kinematics.forward([0.1, 0.1]), [0.987, 0.149], atol=1e-3)


@pytest.mark.parametrize("p", [(0.0, 0.0), (0.02, 0.03), (1.0, 0.0), (0.0, -2.0)])
def test_ik_outside_the_workspace_raises(p):
    kinematics = ArmKinematics(link_lengths=[0.5, 0.5], home_bend=0.1)
    with pytest.raises(RrArmError, match="outside the constrained workspace"):
        kinematics.inverse(p)


@pytest.mark.parametrize("lengths", [(0.5, 0.0), (-0.5, 0.5), (0.5,), (0.5, float("nan"))])
def test_bad_link_lengths_raise(lengths):
    with pytest.raises(RrArmError, match="link_lengths"):
        arm_urdf(link_lengths=lengths)


@pytest.mark.parametrize("bend", [0.0, -0.1, math.pi / 2])
def test_bad_home_bend_raises(bend):
    with pytest.raises(RrArmError, match="home_bend"):
        ArmKinematics(link_lengths=[0.5, 0.5], home_bend=bend)
