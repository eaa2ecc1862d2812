"""Scenario configs (dataclasses loaded with Drake's yaml_load_typed) and their checks.

This module must not use ``from __future__ import annotations``: yaml_load_typed
reads the field types at run time.
"""

import copy
import dataclasses
import math
import types
import typing
from importlib import resources
from pathlib import Path

from pydrake.common.yaml import yaml_load, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from rr_arm.controller import check_design, check_options, check_weights
from rr_arm.errors import RrArmError
from rr_arm.kinematics import ArmKinematics
from rr_arm.trajectory import check_path_in_workspace, knot_times, make_cartesian_path

DEFAULT_SCENARIO_NAME = "report"
PLANTS = ("kinematic", "dynamic")
# Bounds that keep a run's memory and time finite: each knot solves an LQR,
# each sample stops the integrator and is kept in memory.
MAX_KNOTS = 10_000
MAX_SAMPLES = 1_000_000


@dataclasses.dataclass
class ArmConfig:
    # [L1, L2]: the link lengths of the controller's nominal model (m).
    link_lengths: list[float] = dataclasses.field(default_factory=lambda: [0.5, 0.5])
    # δθ (rad): the home pose θ1 = θ2 = δθ, and the workspace limit: the elbow
    # angle stays in [δθ, π − δθ]. Allowed range (0, π/2).
    home_bend: float = 0.1


@dataclasses.dataclass
class TrajectoryConfig:
    # The goal [x, y] (m); the path starts at the tip of the home pose.
    goal: list[float] = dataclasses.field(default_factory=lambda: [-0.5, 0.6])
    # Intermediate points [[x, y], ...] (m), visited in order. Each segment is a
    # rest-to-rest quintic; durations are in proportion to segment length.
    waypoints: list[list[float]] = dataclasses.field(default_factory=list)
    # The time from the start to the goal (s).
    duration: float = 5.0
    # The time between knots (s); must divide duration.
    knot_period: float = 0.1


@dataclasses.dataclass
class ControllerConfig:
    # The 2×2 state weight, symmetric positive semidefinite (1/m²). The report
    # does not give Q; I is our choice.
    Q: list[list[float]] = dataclasses.field(default_factory=lambda: [[1.0, 0.0], [0.0, 1.0]])
    # The 2×2 command weight, symmetric positive definite (s²/rad²).
    R: list[list[float]] = dataclasses.field(default_factory=lambda: [[1.0, 0.0], [0.0, 1.0]])
    # The linear model the gains design for: report, kinematic or discrete
    # (see rr_arm.controller.knot_lqr).
    design_model: str = "report"
    # What the controller tracks: knots (hold the next knot, the report) or
    # continuous (the path p(t) itself).
    reference: str = "knots"
    # Add the nominal joint velocity u_ff(t) = J(IK(p(t)))⁻¹ ṗ(t); needs
    # reference: continuous.
    feedforward: bool = False
    # How the gains are made: knot_lqr (Drake's LQR at every knot, held over
    # each knot interval) or finite_horizon (Drake's finite-horizon LQR along
    # p(t); needs reference: continuous).
    synthesis: str = "knot_lqr"
    # The finite-horizon final cost, 2×2 symmetric positive semidefinite
    # (1/m²); null means the goal's infinite-horizon cost-to-go.
    Qf: list[list[float]] | None = None
    # The largest joint speed |u_i| the arm accepts (rad/s), applied by a Drake
    # Saturation block; null means unlimited.
    max_joint_speed: float | None = None


@dataclasses.dataclass
class DynamicsConfig:
    # Whether gravity acts in the arm's plane of motion (along −y). False is a
    # horizontal arm: gravity along the joint axes makes no torque.
    gravity_in_plane: bool = False
    # ω (rad/s) of each joint's error under inverse dynamics: kp = ω², well
    # above the TVLQR loop's 2–12 /s so the joints follow θ_d closely.
    # Allowed range (0, 1000].
    natural_frequency: float = 20.0
    # ζ of each joint's error: kd = 2 ζ ω; 1 is critically damped. Allowed
    # range (0, 10].
    damping_ratio: float = 1.0


def _default_simulator_config():
    # Steps are cut at every knot and log sample anyway; max_step_size only
    # stops error control from stepping past a change it cannot see.
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        use_error_control=True,
        accuracy=1e-6,
        max_step_size=0.01,
    )


@dataclasses.dataclass
class SimulationConfig:
    # The simulated time (s): by default the trajectory plus 1 s at the goal.
    duration: float = 6.0
    # The time between logged samples (s).
    log_period: float = 0.01
    # Drake's integrator settings; start_time must stay 0.
    simulator: SimulatorConfig = dataclasses.field(default_factory=_default_simulator_config)


@dataclasses.dataclass
class Scenario:
    # The controller's nominal arm.
    arm: ArmConfig = dataclasses.field(default_factory=ArmConfig)
    # [L1, L2] of the simulated arm (m); null means arm.link_lengths. A
    # difference is the report's "model uncertainty".
    plant_link_lengths: list[float] | None = None
    # [Δθ1, Δθ2] (rad) added to the home pose where the simulated arm starts,
    # to start off the path. Each within [−π/2, π/2].
    initial_joint_offset: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    # The simulated arm: kinematic (an Integrator turns the commanded joint
    # velocities into joint angles) or dynamic (a MultibodyPlant with mass,
    # torque-controlled by Drake's InverseDynamicsController).
    plant: str = "kinematic"
    # The dynamic arm's gravity and joint-level gains.
    dynamics: DynamicsConfig = dataclasses.field(default_factory=DynamicsConfig)
    trajectory: TrajectoryConfig = dataclasses.field(default_factory=TrajectoryConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    simulation: SimulationConfig = dataclasses.field(default_factory=SimulationConfig)


def scenario_names():
    """The names of the scenarios shipped in ``rr_arm/scenarios.yaml``."""
    return list(_read_yaml(text=_packaged_scenarios_text(), source="rr_arm/scenarios.yaml"))


def load_scenario(*, name=None, filename=None, text=None, base=None):
    """Loads a scenario, checks it, and returns it.

    Args:
        name: a scenario name in ``filename`` or, without a filename, in the
            shipped ``rr_arm/scenarios.yaml``.
        filename: a YAML file of named scenarios (``name`` picks one; it may be
            left out when there is only one), or of a single scenario.
        text: YAML merged over the named or file scenario (or over the
            defaults, which are the ``report`` scenario), e.g.
            ``"controller: {R: [[0.1, 0], [0, 0.1]]}"``.
        base: a Scenario to merge ``text`` over, instead of a named or file
            scenario.

    Raises:
        RrArmError: naming the field at fault, for malformed YAML, an unknown
            key, a wrong type or a value out of range.
    """
    if base is not None:
        if name is not None or filename is not None:
            raise RrArmError("load_scenario: give base, or name/filename, not both")
        scenario = copy.deepcopy(base)
    else:
        scenario = _load_named(name=name, filename=filename, has_text=text is not None)
    if text is not None:
        raw = _read_yaml(text=text, source="scenario text")
        scenario = _load_typed(
            raw=raw, text=text, child_name=None, defaults=scenario, source="scenario text"
        )
    validate_scenario(scenario)
    return scenario


def _load_named(*, name, filename, has_text):
    """The named or file scenario, or the defaults when there is text alone."""
    if filename is None:
        source, base_text = "rr_arm/scenarios.yaml", _packaged_scenarios_text()
        if name is None and not has_text:
            name = DEFAULT_SCENARIO_NAME
    else:
        source = str(filename)
        try:
            base_text = Path(filename).read_text()
        except OSError as e:
            raise RrArmError(f"scenario file {filename}: cannot be read ({e.strerror})") from None
    if filename is None and name is None:
        return Scenario()
    raw = _read_yaml(text=base_text, source=source)
    child_name = None
    if not _is_single_scenario(raw):
        child_name = _pick_name(raw, name=name, source=source)
        raw = raw[child_name]
    return _load_typed(
        raw=raw, text=base_text, child_name=child_name, defaults=Scenario(), source=source
    )


def make_kinematics(scenario):
    """The controller's nominal ArmKinematics and the simulated arm's, in that order."""
    nominal = ArmKinematics(
        link_lengths=scenario.arm.link_lengths, home_bend=scenario.arm.home_bend
    )
    if scenario.plant_link_lengths is None:
        return nominal, nominal
    plant = ArmKinematics(
        link_lengths=scenario.plant_link_lengths, home_bend=scenario.arm.home_bend
    )
    return nominal, plant


def make_path(scenario, kinematics):
    """The scenario's PiecewisePolynomial path, from the nominal home pose's tip to the goal."""
    config = scenario.trajectory
    points = [kinematics.forward(kinematics.home_joint_positions), *config.waypoints, config.goal]
    return make_cartesian_path(points=points, duration=config.duration)


def validate_scenario(scenario):
    """Raises RrArmError naming the first field that is out of range."""
    _check_finite(scenario, "")
    _check_lengths("arm.link_lengths", scenario.arm.link_lengths)
    if scenario.plant_link_lengths is not None:
        _check_lengths("plant_link_lengths", scenario.plant_link_lengths)
    if not 0.0 < scenario.arm.home_bend < math.pi / 2:
        raise RrArmError(
            f"arm.home_bend: must lie in (0, π/2) = (0, 1.5708) rad, got {scenario.arm.home_bend}"
        )
    trajectory = scenario.trajectory
    _check_positive("trajectory.duration", trajectory.duration)
    _check_positive("trajectory.knot_period", trajectory.knot_period)
    knots = trajectory.duration / trajectory.knot_period
    if knots > MAX_KNOTS:
        raise RrArmError(
            f"trajectory.knot_period: {trajectory.knot_period} s gives {knots:.3g} knots over "
            f"trajectory.duration {trajectory.duration} s; at most {MAX_KNOTS:g} are allowed, "
            f"so knot_period ≥ {trajectory.duration / MAX_KNOTS:.3g} s"
        )
    knot_times(duration=trajectory.duration, knot_period=trajectory.knot_period)
    _check_point("trajectory.goal", trajectory.goal)
    for i, waypoint in enumerate(trajectory.waypoints):
        _check_point(f"trajectory.waypoints[{i}]", waypoint)
    controller = scenario.controller
    Q, _ = check_weights(Q=controller.Q, R=controller.R)
    check_design(Q=Q, design_model=controller.design_model)
    check_options(
        reference=controller.reference,
        feedforward=controller.feedforward,
        synthesis=controller.synthesis,
    )
    if controller.Qf is not None:
        check_weights(Q=controller.Qf, R=controller.R, q_name="controller.Qf")
    if controller.max_joint_speed is not None:
        _check_positive("controller.max_joint_speed", controller.max_joint_speed)
    if scenario.plant not in PLANTS:
        raise RrArmError(f"plant: must be one of {', '.join(PLANTS)}, got {scenario.plant!r}")
    for field_name, value, top in (
        ("dynamics.natural_frequency", scenario.dynamics.natural_frequency, 1000.0),
        ("dynamics.damping_ratio", scenario.dynamics.damping_ratio, 10.0),
    ):
        if not 0.0 < value <= top:
            raise RrArmError(f"{field_name}: must be positive and at most {top:g}, got {value}")
    offset = scenario.initial_joint_offset
    if len(offset) != 2:
        raise RrArmError(f"initial_joint_offset: must be [Δθ1, Δθ2] in rad, got {offset}")
    for i, value in enumerate(offset):
        if not -math.pi / 2 <= value <= math.pi / 2:
            raise RrArmError(f"initial_joint_offset[{i}]: must lie in [−π/2, π/2] rad, got {value}")
    simulation = scenario.simulation
    _check_positive("simulation.duration", simulation.duration)
    _check_positive("simulation.log_period", simulation.log_period)
    if simulation.log_period > simulation.duration:
        raise RrArmError(
            f"simulation.log_period: must be at most simulation.duration "
            f"({simulation.duration} s), got {simulation.log_period}"
        )
    samples = simulation.duration / simulation.log_period
    if samples > MAX_SAMPLES:
        raise RrArmError(
            f"simulation.log_period: {simulation.log_period} s gives {samples:.3g} samples over "
            f"simulation.duration {simulation.duration} s; at most {MAX_SAMPLES:g} are allowed, "
            f"so log_period ≥ {simulation.duration / MAX_SAMPLES:.3g} s"
        )
    _check_simulator_config(simulation.simulator)

    nominal, _ = make_kinematics(scenario)
    workspace = nominal.workspace
    named_points = [("trajectory.goal", trajectory.goal)] + [
        (f"trajectory.waypoints[{i}]", p) for i, p in enumerate(trajectory.waypoints)
    ]
    for field_name, p in named_points:
        if not workspace.contains(p):
            raise RrArmError(
                f"{field_name}: ({p[0]:.6g}, {p[1]:.6g}) has radius {math.hypot(*p):.6g} m, "
                f"outside the constrained workspace: allowed radius {workspace.describe()}"
            )
    check_path_in_workspace(path=make_path(scenario, nominal), workspace=workspace)


def _check_simulator_config(config):
    schemes = GetIntegrationSchemes()
    if config.integration_scheme not in schemes:
        raise RrArmError(
            f"simulation.simulator.integration_scheme: must be one of {', '.join(schemes)}, "
            f"got {config.integration_scheme!r}"
        )
    _check_positive("simulation.simulator.max_step_size", config.max_step_size)
    if not 0.0 < config.accuracy <= 1.0:
        raise RrArmError(
            f"simulation.simulator.accuracy: must lie in (0, 1], got {config.accuracy}"
        )
    if config.start_time != 0.0:
        raise RrArmError(
            f"simulation.simulator.start_time: must be 0 (the path starts at t = 0), "
            f"got {config.start_time}"
        )
    if config.target_realtime_rate < 0.0:
        raise RrArmError(
            f"simulation.simulator.target_realtime_rate: must be ≥ 0, "
            f"got {config.target_realtime_rate}"
        )


def _check_positive(field_name, value):
    if not value > 0.0:
        raise RrArmError(f"{field_name}: must be positive (> 0), got {value}")


def _check_lengths(field_name, lengths):
    if len(lengths) != 2:
        raise RrArmError(f"{field_name}: must hold two link lengths [L1, L2], got {lengths}")
    for i, length in enumerate(lengths):
        if not length > 0.0:
            raise RrArmError(f"{field_name}[{i}]: must be positive (> 0 m), got {length}")


def _check_point(field_name, point):
    if len(point) != 2:
        raise RrArmError(f"{field_name}: must be a point [x, y] in metres, got {point}")


def _check_finite(value, path):
    if dataclasses.is_dataclass(value) or hasattr(value, "__fields__"):
        for name in _fields_of(type(value)):
            _check_finite(getattr(value, name), f"{path}.{name}" if path else name)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _check_finite(item, f"{path}[{i}]")
    elif isinstance(value, float) and not math.isfinite(value):
        raise RrArmError(f"{path}: must be a finite number, got {value}")


def _packaged_scenarios_text():
    return (resources.files("rr_arm") / "scenarios.yaml").read_text()


def _read_yaml(*, text, source):
    try:
        raw = yaml_load(data=text)
    except Exception as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise RrArmError(f"{source}: malformed YAML{where}: {problem}") from None
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise RrArmError(f"{source}: must be a YAML mapping of keys to values, got {raw!r}")
    return raw


def _is_single_scenario(raw):
    names = {field.name for field in dataclasses.fields(Scenario)}
    return bool(raw) and set(raw) <= names


def _pick_name(raw, *, name, source):
    if name is None:
        if len(raw) == 1:
            return next(iter(raw))
        raise RrArmError(f"{source}: holds several scenarios; pick one of {', '.join(raw)}")
    if name not in raw:
        raise RrArmError(f"scenario name {name!r}: not in {source}; pick one of {', '.join(raw)}")
    if not isinstance(raw[name], dict):
        raise RrArmError(f"{source}: scenario {name!r} must be a mapping, got {raw[name]!r}")
    return name


def _load_typed(*, raw, text, child_name, defaults, source):
    _check_schema(raw, Scenario, "")
    try:
        return yaml_load_typed(schema=Scenario, data=text, child_name=child_name, defaults=defaults)
    except Exception as e:  # The schema check above should leave nothing here.
        raise RrArmError(f"{source}: {str(e).splitlines()[0]}") from None


def _fields_of(schema):
    """The (name, type) fields of a dataclass or of a pydrake config struct."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {field.name: hints[field.name] for field in dataclasses.fields(schema)}
    return {field.name: field.type for field in schema.__fields__}


def _is_optional(schema):
    return typing.get_origin(schema) in (typing.Union, types.UnionType)


def _type_name(schema):
    origin = typing.get_origin(schema)
    if _is_optional(schema):
        (inner,) = [arg for arg in typing.get_args(schema) if arg is not type(None)]
        return f"null or {_type_name(inner)}"
    if origin is list:
        return f"a list of {_type_name(typing.get_args(schema)[0])}s"
    return {float: "number", str: "string", bool: "true/false"}.get(schema, "mapping")


def _check_schema(value, schema, path):
    """Checks raw YAML against the config schema, naming the first key or type at fault."""
    where = path or "scenario"
    origin = typing.get_origin(schema)
    if _is_optional(schema):
        if value is None:
            return
        (inner,) = [arg for arg in typing.get_args(schema) if arg is not type(None)]
        _check_schema(value, inner, path)
    elif origin is list:
        if not isinstance(value, list):
            raise RrArmError(f"{where}: must be {_type_name(schema)}, got {value!r}")
        for i, item in enumerate(value):
            _check_schema(item, typing.get_args(schema)[0], f"{path}[{i}]")
    elif schema is float:
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise RrArmError(f"{where}: must be a number, got {value!r}")
        if isinstance(value, str):
            try:
                float(value)
            except ValueError:
                raise RrArmError(f"{where}: must be a number, got {value!r}") from None
    elif schema is bool:
        if not isinstance(value, bool):
            raise RrArmError(f"{where}: must be true or false, got {value!r}")
    elif schema is str:
        if not isinstance(value, str):
            raise RrArmError(f"{where}: must be a string, got {value!r}")
    else:
        if not isinstance(value, dict):
            raise RrArmError(f"{where}: must be a mapping of keys to values, got {value!r}")
        fields = _fields_of(schema)
        for key, item in value.items():
            if key not in fields:
                raise RrArmError(
                    f"{path + '.' if path else ''}{key}: unknown key; "
                    f"allowed keys here are {', '.join(fields)}"
                )
            _check_schema(item, fields[key], f"{path + '.' if path else ''}{key}")
