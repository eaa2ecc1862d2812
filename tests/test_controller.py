import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from rr_arm import (
    LAWS,
    ArmConfig,
    ControllerConfig,
    RrArmError,
    TrajectoryConfig,
    TvlqrController,
    TvlqrLaw,
    make_arm_kinematics,
    make_joint_path,
    make_path,
    synthesize,
)
from rr_arm.controller import check_controller_config
from rr_arm.gains import check_design
from rr_arm.laws import check_law_config, finite_horizon_law, held_knot_law, path_law
from rr_arm.scipy_loop import gain, jacobian

ARM = ArmConfig()
TRAJECTORY = TrajectoryConfig()
KINEMATICS = make_arm_kinematics(ARM)
START = KINEMATICS.forward([0.1, 0.1])
GOAL = np.array([-0.5, 0.6])
PATH = make_path(TRAJECTORY, start=START)
JOINT_PATH = make_joint_path(ARM, TRAJECTORY)


def make_config(R=None, design_model="report", **options):
    config = ControllerConfig(
        R=None if R is None else np.asarray(R).tolist(), design_model=design_model, **options
    )
    check_controller_config(config, knot_period=0.1)
    check_law_config(config, num_task_coordinates=2, num_joints=2)
    return config


def make_law(config):
    return synthesize(
        config, path=PATH, kinematics=KINEMATICS, joint_path=JOINT_PATH, knot_period=0.1
    )


def make_controller(R=None, design_model="report", **options):
    config = make_config(R, design_model, **options)
    return TvlqrController(law=make_law(config), config=config)


@pytest.mark.parametrize("r", [1.0, 0.1, 4.0])
def test_kinematic_gains_match_the_closed_form(r):
    # With A = 0, Q = I and R = r I the Riccati solution gives K = V Uᵀ / √r
    # for J = U Σ Vᵀ: the command undoes J's rotation, whatever Σ is.
    schedule = make_controller(R=r * np.eye(2), design_model="kinematic").schedule
    assert schedule.gains.shape == (51, 2, 2)
    for theta, K in zip(schedule.joint_positions, schedule.gains, strict=True):
        U, _, Vt = np.linalg.svd(jacobian(theta, (0.5, 0.5)))
        np.testing.assert_allclose(K, Vt.T @ U.T / np.sqrt(r), atol=1e-9)


@pytest.mark.parametrize("design_model", ["report", "discrete"])
@pytest.mark.parametrize("r", [1.0, 0.1])
def test_gains_match_scipy_riccati_solutions(design_model, r):
    schedule = make_controller(R=r * np.eye(2), design_model=design_model).schedule
    for theta, K in zip(schedule.joint_positions, schedule.gains, strict=True):
        expected = gain(jacobian(theta, (0.5, 0.5)), np.eye(2), r * np.eye(2), design_model, 0.1)
        np.testing.assert_allclose(K, expected, rtol=1e-8, atol=1e-10)


def test_knots_are_the_path_at_knot_times_and_their_ik():
    schedule = make_controller().schedule
    np.testing.assert_allclose(schedule.times, 0.1 * np.arange(51), atol=1e-12)
    for t, x_bar, theta in zip(
        schedule.times, schedule.points, schedule.joint_positions, strict=True
    ):
        np.testing.assert_array_equal(x_bar, PATH.value(t).ravel())
        np.testing.assert_allclose(KINEMATICS.forward(theta), x_bar, atol=1e-12)
    np.testing.assert_allclose(schedule.joint_positions[0], [0.1, 0.1], atol=1e-12)


@pytest.mark.parametrize(
    "options",
    [{}, {"reference": "continuous"}, {"reference": "continuous", "synthesis": "finite_horizon"}],
)
def test_ports_are_named_and_only_the_command_is_feedthrough(options):
    controller = make_controller(**options)
    for system in (controller, TvlqrLaw(law=controller.law)):
        assert system.num_input_ports() == 1
        assert system.num_output_ports() == 2
        ee = system.GetInputPort("ee_position")
        command = system.GetOutputPort("joint_velocity_command")
        reference = system.GetOutputPort("reference")
        assert (ee.size(), command.size(), reference.size()) == (2, 2, 2)
        assert system.HasDirectFeedthrough(ee.get_index(), command.get_index())
        assert not system.HasDirectFeedthrough(ee.get_index(), reference.get_index())


@pytest.mark.parametrize(
    "options, synthesis",
    [
        ({}, held_knot_law),
        ({"reference": "continuous"}, path_law),
        ({"reference": "continuous", "feedforward": True}, path_law),
        ({"reference": "continuous", "synthesis": "finite_horizon"}, finite_horizon_law),
        (
            {"reference": "continuous", "feedforward": True, "synthesis": "finite_horizon"},
            finite_horizon_law,
        ),
    ],
)
def test_each_valid_combination_is_one_synthesis(options, synthesis):
    config = ControllerConfig(**options)
    assert LAWS[(config.reference, config.feedforward, config.synthesis)] is synthesis


def test_the_held_knot_law_is_the_next_knot_held_and_nothing_else():
    law = make_controller().law
    schedule = law.schedule
    for k in range(len(schedule.times) - 1):
        t = schedule.times[k]
        np.testing.assert_array_equal(law.x0.value(t)[:, 0], schedule.points[k + 1])
        np.testing.assert_array_equal(law.K.value(t), schedule.gains[k + 1])
    np.testing.assert_array_equal(law.x0.value(9.0)[:, 0], schedule.points[-1])
    for part in (law.u0, law.k0):
        assert not part.value(1.0).any()
    assert law.switch_period == 0.1


def test_the_path_law_tracks_the_path_with_the_nominal_velocity():
    law = make_controller(reference="continuous", feedforward=True).law
    velocity = PATH.derivative(1)
    for t in (0.3, 2.5, 4.71):
        np.testing.assert_array_equal(law.x0.value(t), PATH.value(t))
        theta = JOINT_PATH.value(t)
        np.testing.assert_allclose(
            law.u0.value(t)[:, 0],
            np.linalg.solve(jacobian(theta, (0.5, 0.5)), velocity.value(t)[:, 0]),
            atol=1e-9,
        )


def test_the_joint_speed_limit_is_drakes_saturation_after_the_law():
    controller = make_controller(max_joint_speed=0.3)
    names = {system.get_name() for system in controller.GetSystems()}
    assert names == {"law", "law_joint_speed_limit"}
    assert {system.get_name() for system in make_controller().GetSystems()} == {"law"}


def held_after_events(simulator, controller, time):
    simulator.AdvanceTo(time)
    simulator.AdvancePendingEvents()
    context = controller.GetMyContextFromRoot(simulator.get_context())
    return (
        controller.get_reference_output_port().Eval(context),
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
    schedule = controller.schedule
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
        np.testing.assert_array_equal(x_bar, schedule.points[index])
        np.testing.assert_allclose(u, -schedule.gains[index] @ (x - x_bar), rtol=1e-14)
    np.testing.assert_allclose(schedule.points[50], GOAL, atol=1e-15)


def test_initialization_picks_the_knot_of_the_start_time():
    builder = DiagramBuilder()
    controller = builder.AddSystem(make_controller())
    source = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
    builder.Connect(source.get_output_port(), controller.get_ee_position_input_port())
    simulator = Simulator(builder.Build())
    simulator.get_mutable_context().SetTime(1.23)
    simulator.Initialize()
    x_bar, _ = held_after_events(simulator, controller, 1.23)
    np.testing.assert_array_equal(x_bar, controller.schedule.points[13])


@pytest.mark.parametrize(
    "Q, R, match",
    [
        ([[1, 0], [0, 1], [0, 0]], None, r"controller\.Q: must be 2×2"),
        ([[1, 0.5], [0, 1]], None, r"controller\.Q: must be symmetric"),
        ([[1, 0], [0, -1]], None, r"controller\.Q: must be positive semidefinite"),
        (None, [[1, 0], [0, 0]], r"controller\.R: must be positive definite"),
        (None, [[1.0]], r"controller\.R: must be 2×2"),
        (None, [[1, 0], [0, np.inf]], r"controller\.R: must be finite"),
        (None, np.eye(3).tolist(), r"controller\.R: must be 2×2 \(one row and column per joint"),
    ],
)
def test_bad_weights_name_the_matrix(Q, R, match):
    with pytest.raises(RrArmError, match=match):
        check_law_config(ControllerConfig(Q=Q, R=R), num_task_coordinates=2, num_joints=2)


@pytest.mark.parametrize("design_model", ["report", "kinematic", "discrete"])
def test_semidefinite_q_is_refused_before_drake_is_called(design_model):
    # Drake's discrete Riccati solver aborts the process on this input.
    with pytest.raises(RrArmError, match=r"controller\.Q: must be positive definite"):
        check_design(Q=np.diag([1.0, 0.0]), design_model=design_model)


def test_unknown_design_model_is_refused():
    with pytest.raises(RrArmError, match="controller.design_model: must be one of"):
        make_controller(design_model="continuous")


@pytest.mark.parametrize(
    "argument, match",
    [
        ("law", r"TvlqrController: law must be a TrackingLaw .*, got NoneType"),
        ("config", r"TvlqrController: config must be a ControllerConfig .*, got NoneType"),
    ],
)
def test_the_block_refuses_a_missing_law_or_config_naming_it(argument, match):
    config = make_config()
    arguments = {"law": make_law(config), "config": config, argument: None}
    with pytest.raises(TypeError, match=match):
        TvlqrController(**arguments)
