import numpy as np
import pytest
from independent_loop import gain, jacobian
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from rr_arm import ArmKinematics, RrArmError, TvlqrController, knot_gain, make_cartesian_path
from rr_arm.controller import check_weights

KINEMATICS = ArmKinematics(link_lengths=[0.5, 0.5], home_bend=0.1)
START = KINEMATICS.forward([0.1, 0.1])
GOAL = np.array([-0.5, 0.6])
PATH = make_cartesian_path(points=[START, GOAL], duration=5.0)


def make_controller(R=None, design_model="report"):
    R = np.eye(2) if R is None else R
    return TvlqrController(
        path=PATH,
        kinematics=KINEMATICS,
        Q=np.eye(2),
        R=R,
        knot_period=0.1,
        design_model=design_model,
    )


@pytest.mark.parametrize("r", [1.0, 0.1, 4.0])
def test_kinematic_gains_match_the_closed_form(r):
    # With A = 0, Q = I and R = r I the Riccati solution gives K = V Uᵀ / √r
    # for J = U Σ Vᵀ: the command undoes J's rotation, whatever Σ is.
    controller = make_controller(R=r * np.eye(2), design_model="kinematic")
    assert controller.gains.shape == (51, 2, 2)
    for theta, K in zip(controller.knot_joint_positions, controller.gains, strict=True):
        U, _, Vt = np.linalg.svd(jacobian(theta, (0.5, 0.5)))
        np.testing.assert_allclose(K, Vt.T @ U.T / np.sqrt(r), atol=1e-9)


@pytest.mark.parametrize("design_model", ["report", "discrete"])
@pytest.mark.parametrize("r", [1.0, 0.1])
def test_gains_match_scipy_riccati_solutions(design_model, r):
    controller = make_controller(R=r * np.eye(2), design_model=design_model)
    for theta, K in zip(controller.knot_joint_positions, controller.gains, strict=True):
        expected = gain(jacobian(theta, (0.5, 0.5)), np.eye(2), r * np.eye(2), design_model, 0.1)
        np.testing.assert_allclose(K, expected, rtol=1e-8, atol=1e-10)


def test_knots_are_the_path_at_knot_times_and_their_ik():
    controller = make_controller()
    np.testing.assert_allclose(controller.knot_times, 0.1 * np.arange(51), atol=1e-12)
    for t, x_bar, theta in zip(
        controller.knot_times,
        controller.fixed_points,
        controller.knot_joint_positions,
        strict=True,
    ):
        np.testing.assert_array_equal(x_bar, PATH.value(t).ravel())
        np.testing.assert_allclose(KINEMATICS.forward(theta), x_bar, atol=1e-12)
    np.testing.assert_allclose(controller.knot_joint_positions[0], [0.1, 0.1], atol=1e-12)


def test_ports_are_named_and_only_the_command_is_feedthrough():
    controller = make_controller()
    assert controller.num_input_ports() == 1
    assert controller.num_output_ports() == 2
    ee = controller.GetInputPort("ee_position")
    command = controller.GetOutputPort("joint_velocity_command")
    fixed_point = controller.GetOutputPort("fixed_point")
    assert (ee.size(), command.size(), fixed_point.size()) == (2, 2, 2)
    assert controller.HasDirectFeedthrough(ee.get_index(), command.get_index())
    assert not controller.HasDirectFeedthrough(ee.get_index(), fixed_point.get_index())


def held_after_events(simulator, controller, time):
    simulator.AdvanceTo(time)
    simulator.AdvancePendingEvents()
    context = controller.GetMyContextFromRoot(simulator.get_context())
    return (
        controller.get_fixed_point_output_port().Eval(context),
        controller.get_joint_velocity_command_output_port().Eval(context),
    )


def test_holds_the_next_knot_over_each_interval_and_the_goal_after():
    x = np.array([0.3, 0.4])
    builder = DiagramBuilder()
    controller = builder.AddSystem(make_controller())
    source = builder.AddSystem(ConstantVectorSource(x))
    builder.Connect(source.get_output_port(), controller.get_ee_position_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    # (time, index of the knot held): over [t_k, t_{k+1}) it is k + 1. Knot
    # times are k·h as floats (3 · 0.1 is just above 0.3).
    t = controller.knot_times
    for time, index in [
        (0.0, 1),
        (0.05, 1),
        (t[1], 2),
        (0.25, 3),
        (t[3], 4),
        (4.95, 50),
        (5.5, 50),
    ]:
        x_bar, u = held_after_events(simulator, controller, time)
        np.testing.assert_array_equal(x_bar, controller.fixed_points[index])
        np.testing.assert_allclose(u, -controller.gains[index] @ (x - x_bar), rtol=1e-14)
    np.testing.assert_allclose(controller.fixed_points[50], GOAL, atol=1e-15)


def test_initialization_picks_the_knot_of_the_start_time():
    builder = DiagramBuilder()
    controller = builder.AddSystem(make_controller())
    source = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
    builder.Connect(source.get_output_port(), controller.get_ee_position_input_port())
    simulator = Simulator(builder.Build())
    simulator.get_mutable_context().SetTime(1.23)
    simulator.Initialize()
    x_bar, _ = held_after_events(simulator, controller, 1.23)
    np.testing.assert_array_equal(x_bar, controller.fixed_points[13])


@pytest.mark.parametrize(
    "Q, R, match",
    [
        ([[1, 0], [0, 1], [0, 0]], np.eye(2), r"controller\.Q: must be 2×2"),
        ([[1, 0.5], [0, 1]], np.eye(2), r"controller\.Q: must be symmetric"),
        ([[1, 0], [0, -1]], np.eye(2), r"controller\.Q: must be positive semidefinite"),
        (np.eye(2), [[1, 0], [0, 0]], r"controller\.R: must be positive definite"),
        (np.eye(2), [[1.0]], r"controller\.R: must be 2×2"),
        (np.eye(2), [[1, 0], [0, np.inf]], r"controller\.R: must be finite"),
    ],
)
def test_bad_weights_name_the_matrix(Q, R, match):
    with pytest.raises(RrArmError, match=match):
        check_weights(Q=Q, R=R)


@pytest.mark.parametrize("design_model", ["report", "kinematic", "discrete"])
def test_semidefinite_q_is_refused_before_drake_is_called(design_model):
    # Drake's discrete Riccati solver aborts the process on this input.
    with pytest.raises(RrArmError, match=r"controller\.Q: must be positive definite"):
        knot_gain(
            jacobian=np.eye(2),
            Q=np.diag([1.0, 0.0]),
            R=np.eye(2),
            design_model=design_model,
            knot_period=0.1,
        )


def test_unknown_design_model_is_refused():
    with pytest.raises(RrArmError, match="controller.design_model: must be one of"):
        make_controller(design_model="continuous")
