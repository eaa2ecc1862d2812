"""The TVLQR block in a user's own diagram, on a MultibodyPlant the user built."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame
from pydrake.symbolic import Variable, cos, sin
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, SymbolicVectorSystem
from pydrake.trajectories import PiecewisePolynomial

from rr_arm import AddTvlqrController, ControllerConfig, RrArmError, load_scenario, simulate
from rr_arm.arm import models_directory


def quintic_path(start, goal, duration):
    """p(t) from start to goal, rest to rest, written here with Drake's polynomials."""
    from pydrake.polynomial import Polynomial

    delta = np.asarray(goal) - np.asarray(start)
    rows = [
        [
            Polynomial(
                [a, 0.0, 0.0, 10 * d / duration**3, -15 * d / duration**4, 6 * d / duration**5]
            )
        ]
        for a, d in zip(start, delta, strict=True)
    ]
    return PiecewisePolynomial([np.array(rows, dtype=object)], [0.0, duration])


def simulate_kinematic_arm(controller, builder, *, output, home, duration):
    """A user's kinematic arm: a SymbolicVectorSystem θ̇ = u with its own FK as output."""
    theta = [Variable(f"theta{i + 1}") for i in range(len(home))]
    u = [Variable(f"u{i + 1}") for i in range(len(home))]
    arm = builder.AddSystem(
        SymbolicVectorSystem(state=theta, input=u, dynamics=u, output=output(theta))
    )
    builder.Connect(controller.GetOutputPort("joint_velocity_command"), arm.get_input_port())
    builder.Connect(arm.get_output_port(), controller.GetInputPort("ee_position"))
    logger = LogVectorOutput(arm.get_output_port(), builder, 0.05)
    simulator = Simulator(builder.Build())
    simulator.get_mutable_context().SetContinuousState(home)
    simulator.AdvanceTo(duration)
    return logger.FindLog(simulator.get_context())


def test_drakes_acrobot_tracks_a_path_in_its_x_z_plane():
    # Drake's own acrobot model (two continuous joints about y, welded to the
    # world by its file), with a tip frame the user adds at the lower link's end.
    plant = MultibodyPlant(time_step=0.0)
    Parser(plant).AddModels(url="package://drake/examples/acrobot/Acrobot.urdf")
    lower = plant.GetBodyByName("lower_link")
    tip = plant.AddFrame(
        FixedOffsetFrame("tip", lower.body_frame(), RigidTransform([0.0, 0.0, -2.0]))
    )
    plant.Finalize()

    def fk(theta):
        # R_y(θ) takes the links' −z direction to (−sin θ, ·, −cos θ).
        return [
            -sin(theta[0]) - 2.0 * sin(theta[0] + theta[1]),
            -cos(theta[0]) - 2.0 * cos(theta[0] + theta[1]),
        ]

    home = np.array([0.3, 1.2])
    start = np.array([-np.sin(0.3) - 2 * np.sin(1.5), -np.cos(0.3) - 2 * np.cos(1.5)])
    goal = start + [0.6, 0.4]
    builder = DiagramBuilder()
    controller = AddTvlqrController(
        builder=builder,
        plant=plant,
        end_effector_frame=tip,
        task_coordinates=["x", "z"],
        path=quintic_path(start, goal, 4.0),
        config=ControllerConfig(),
        knot_period=0.1,
        home=home,
    )
    log = simulate_kinematic_arm(controller, builder, output=fk, home=home, duration=5.0)
    tip_path = log.data()
    # Held knots 0.1 s ahead, as in the report: the tip lags the moving path
    # and closes on the goal once it stops (the goal's loop closes at ≥ 2 /s).
    assert np.linalg.norm(tip_path[:, -1] - goal) < 0.01
    errors = np.linalg.norm(tip_path - goal[:, None], axis=0)
    assert errors[-1] < 0.2 * errors[log.sample_times() <= 4.0][-1]
    assert controller.schedule.gains.shape == (41, 2, 2)


def test_a_users_2r_reproduces_the_report_with_numeric_ik():
    # The shipped URDF file read by the user's own Parser: the controller
    # finds the nominal joint path with Drake's InverseKinematics rather than
    # rr_arm's analytic 2R IK, and must give the report's closed loop.
    plant = MultibodyPlant(time_step=0.0)
    Parser(plant).AddModels(str(models_directory() / "rr_arm.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    scenario = load_scenario(name="report")
    home = np.array([0.1, 0.1])
    start = np.array([0.5 * np.cos(0.1) + 0.5 * np.cos(0.2), 0.5 * np.sin(0.1) + 0.5 * np.sin(0.2)])
    builder = DiagramBuilder()
    controller = AddTvlqrController(
        builder=builder,
        plant=plant,
        end_effector_frame=plant.GetFrameByName("ee"),
        task_coordinates=["x", "y"],
        path=quintic_path(start, [-0.5, 0.6], 5.0),
        config=ControllerConfig(),
        knot_period=0.1,
        home=home,
    )

    def fk(theta):
        return [
            0.5 * cos(theta[0]) + 0.5 * cos(theta[0] + theta[1]),
            0.5 * sin(theta[0]) + 0.5 * sin(theta[0] + theta[1]),
        ]

    log = simulate_kinematic_arm(controller, builder, output=fk, home=home, duration=6.0)
    # The same closed loop as rr_arm's own report scenario, to its accuracy.
    np.testing.assert_allclose(log.data()[:, -1], simulate(scenario).ee_position[-1], atol=1e-4)


def test_a_path_that_does_not_start_at_home_is_refused():
    plant = _report_plant()
    with pytest.raises(RrArmError, match=r"path: must start at the home pose's tracked point"):
        AddTvlqrController(
            builder=DiagramBuilder(),
            plant=plant,
            end_effector_frame=plant.GetFrameByName("ee"),
            task_coordinates=["x", "y"],
            path=quintic_path([0.5, 0.5], [-0.5, 0.6], 5.0),
            config=ControllerConfig(),
            knot_period=0.1,
            home=[0.1, 0.1],
        )


def _report_plant():
    plant = MultibodyPlant(time_step=0.0)
    Parser(plant).AddModels(str(models_directory() / "rr_arm.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    return plant


def _add(builder, plant, **changes):
    home = np.array([0.1, 0.1])
    start = [0.5 * np.cos(0.1) + 0.5 * np.cos(0.2), 0.5 * np.sin(0.1) + 0.5 * np.sin(0.2)]
    arguments = dict(
        builder=builder,
        plant=plant,
        end_effector_frame=plant.GetFrameByName("ee"),
        task_coordinates=["x", "y"],
        path=quintic_path(start, [-0.5, 0.6], 5.0),
        config=ControllerConfig(),
        knot_period=0.1,
        home=home,
    )
    return AddTvlqrController(**{**arguments, **changes})


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"knot_period": 1e-5}, r"knot_period: must be at least 0\.001 s"),
        (
            {"path": quintic_path([0.9, 0.1], [-0.5, 0.6], 1e5)},
            r"path's duration: must be at most 120 s",
        ),
        ({"home": [float("nan"), 0.1]}, r"home: must be finite"),
        ({"min_singular_value": float("nan")}, r"min_singular_value: must lie in \(0, 1000\]"),
        ({"min_singular_value": -1.0}, r"min_singular_value: must lie in \(0, 1000\]"),
    ],
)
def test_the_api_enforces_a_scenarios_bounds_before_drake_is_asked(changes, message):
    with pytest.raises(RrArmError, match=message):
        _add(DiagramBuilder(), _report_plant(), **changes)


def test_two_controllers_in_one_builder_get_names_of_their_own():
    builder, plant = DiagramBuilder(), _report_plant()
    first, second = _add(builder, plant), _add(builder, plant)
    assert (first.get_name(), second.get_name()) == ("tvlqr_controller", "tvlqr_controller_2")
    builder.Build()
    with pytest.raises(RrArmError, match=r"name: the builder already has a system named 'arm'"):
        builder = DiagramBuilder()
        _add(builder, plant, name="arm")
        _add(builder, plant, name="arm")


def test_the_sensor_checks_its_config_as_a_scenario_does():
    from rr_arm.sensor import Sensor, SensorConfig

    for config, message in [
        (SensorConfig(delay=0.015), r"sensor.delay: must be a whole multiple"),
        (SensorConfig(noise_std=-0.1), r"sensor.noise_std: must lie in \[0, 1\] m"),
        (SensorConfig(seed=-1), r"sensor.seed: must be a non-negative integer"),
    ]:
        with pytest.raises(RrArmError, match=message):
            Sensor(config=config, control_period=0.01, size=2)


def test_simulate_checks_a_scenario_changed_after_it_was_loaded():
    import dataclasses

    from rr_arm import load_scenario, simulate

    report = load_scenario(name="report")
    for changed, message in [
        (
            dataclasses.replace(
                report,
                controller=dataclasses.replace(report.controller, control_period=0.01),
                sensor=dataclasses.replace(report.sensor, delay=0.015),
            ),
            r"sensor\.delay: must be a whole multiple",
        ),
        (
            dataclasses.replace(
                report, controller=dataclasses.replace(report.controller, control_period=0.03)
            ),
            r"controller\.control_period: must divide trajectory\.knot_period",
        ),
        (
            dataclasses.replace(
                report, dynamics=dataclasses.replace(report.dynamics, torque_limits=[1.0, 1.0])
            ),
            r"dynamics\.torque_limits: need plant: dynamic",
        ),
    ]:
        with pytest.raises(RrArmError, match=message):
            simulate(changed)
