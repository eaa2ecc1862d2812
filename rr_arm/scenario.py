"""The scenario: one config per component, loaded with Drake's yaml_load_typed, and checked.

Loading checks what needs no model (schema, types, shapes, ranges) and is
cheap; rr_arm.design.make_design builds the design once and checks the rest.

Neither this module nor any that defines a config of a Scenario may use
``from __future__ import annotations``: yaml_load_typed reads the field types
at run time (tests/test_scenario.py checks).
"""

import copy
import dataclasses
import functools
import math
import os
import types
import typing
from importlib import resources
from pathlib import Path

from pydrake.common.yaml import yaml_dump, yaml_load, yaml_load_typed

from rr_arm.arm import ArmConfig, check_arm_config
from rr_arm.arm_models import arm_model_class
from rr_arm.controller import ControllerConfig, check_controller_config
from rr_arm.driver import FaultConfig, check_fault_config
from rr_arm.dynamic_arm import DynamicsConfig, check_dynamics_config
from rr_arm.errors import RrArmError
from rr_arm.laws import check_law_config
from rr_arm.lcm_link import LcmConfig, check_lcm_config
from rr_arm.limits import MAX_SCENARIO_BYTES, MAX_SCENARIO_VALUES, shown, shown_text
from rr_arm.sensor import SensorConfig, check_sensor_config
from rr_arm.simulation import SimulationConfig, check_simulation_config
from rr_arm.task import TaskSpace
from rr_arm.trajectory import TrajectoryConfig, check_trajectory_config

DEFAULT_SCENARIO_NAME = "report"
PLANTS = ("kinematic", "dynamic")


@dataclasses.dataclass
class Scenario:
    # The controller's nominal arm: its model, frames, task and home pose.
    arm: ArmConfig = dataclasses.field(default_factory=ArmConfig)
    # A second model file for the simulated arm, with the same joints; null
    # means arm.model. A difference is the report's "model uncertainty".
    plant_model: str | None = None
    # [L1, L2] of the simulated shipped 2R (m); null means arm.link_lengths.
    plant_link_lengths: list[float] | None = None
    # Added to the home pose where the simulated arm starts, one per joint
    # (rad or m), to start off the path; each within [−π/2, π/2]. null means
    # zeros.
    initial_joint_offset: list[float] | None = None
    # The simulated arm: kinematic (an Integrator turns the commanded joint
    # velocities into joint positions) or dynamic (a MultibodyPlant with mass,
    # torque-controlled by Drake's InverseDynamicsController).
    plant: str = "kinematic"
    # The dynamic arm's gravity and joint-level gains.
    dynamics: DynamicsConfig = dataclasses.field(default_factory=DynamicsConfig)
    trajectory: TrajectoryConfig = dataclasses.field(default_factory=TrajectoryConfig)
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    # The measurement a sampled controller reads: its delay and noise.
    sensor: SensorConfig = dataclasses.field(default_factory=SensorConfig)
    simulation: SimulationConfig = dataclasses.field(default_factory=SimulationConfig)
    # The LCM link of ``rr-arm driver`` and ``rr-arm control``: its URL,
    # channels, status period and timeouts.
    lcm: LcmConfig = dataclasses.field(default_factory=LcmConfig)
    # The faults ``rr-arm driver`` puts on the link, on purpose.
    faults: FaultConfig = dataclasses.field(default_factory=FaultConfig)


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
    for argument, value, kinds in (
        ("name", name, (str,)),
        ("filename", filename, (str, os.PathLike)),
        ("text", text, (str,)),
        ("base", base, (Scenario,)),
    ):
        if value is not None and not isinstance(value, kinds):
            raise TypeError(
                f"load_scenario: {argument} must be "
                f"{' or '.join(kind.__name__ for kind in kinds)} or None, "
                f"got {type(value).__name__}"
            )
    if base is not None:
        if name is not None or filename is not None:
            raise RrArmError("load_scenario: give base, or name/filename, not both")
        # With text, yaml_load_typed makes the copy that it merges into.
        scenario = base if text is not None else copy.deepcopy(base)
    else:
        scenario = _load_named(name=name, filename=filename, has_text=text is not None)
    if text is not None:
        _check_text_size(text, "scenario text")
        if not text.strip():
            raise RrArmError(
                "scenario text: is empty; give the YAML keys to change, "
                "e.g. 'controller: {design_model: kinematic}'"
            )
        raw = _read_yaml(text=text, source="scenario text")
        scenario = _load_typed(
            raw=raw, text=text, child_name=None, defaults=scenario, source="scenario text"
        )
    check_scenario(scenario)
    # What make_design would check again, unless the scenario is changed.
    scenario.__dict__["_checked"] = repr(scenario)
    return scenario


def is_checked(scenario):
    """Whether ``scenario`` is as load_scenario checked it (a copy of it, or changed, is not)."""
    return scenario.__dict__.get("_checked") == repr(scenario)


def _load_named(*, name, filename, has_text):
    """The named or file scenario, or the defaults when there is text alone."""
    if filename is None:
        source, base_text = "rr_arm/scenarios.yaml", _packaged_scenarios_text()
        if name is None and not has_text:
            name = DEFAULT_SCENARIO_NAME
    else:
        source = f"scenario file {filename}"
        base_text = _read_scenario_file(filename)
    if filename is None and name is None:
        return Scenario()
    raw = _read_yaml(text=base_text, source=source)
    if not raw:
        raise RrArmError(f"{source}: is empty; it must hold a scenario or named scenarios")
    child_name = None
    if not _is_single_scenario(raw):
        child_name = _pick_name(raw, name=name, source=source)
        raw = raw[child_name]
    scenario = _load_typed(
        raw=raw, text=base_text, child_name=child_name, defaults=Scenario(), source=source
    )
    if filename is not None:
        _paths_from(scenario, Path(filename).absolute().parent)
    return scenario


def _paths_from(scenario, folder):
    """Makes the scenario's relative file paths absolute from ``folder``, in place.

    A scenario file's relative paths (arm.model, plant_model, arm.packages'
    folders) are from the file's folder, as Drake and ROS resolve a path
    from the file that names it; a path in scenario text is from the
    working folder.
    """

    def absolute(path):
        if path is None or "://" in path or not path or Path(path).is_absolute():
            return path
        return os.path.normpath(folder / path)

    scenario.arm.model = absolute(scenario.arm.model)
    scenario.plant_model = absolute(scenario.plant_model)
    scenario.arm.packages = {
        package: absolute(path) for package, path in scenario.arm.packages.items()
    }


def check_scenario(scenario):
    """Raises RrArmError naming the first field whose type, shape or range is wrong.

    Only what needs no model: the arm's model file is not read, the path not
    built. Each component checks its own config (its module's ``check_…``),
    once: load_scenario checks a scenario it loads, make_design one it did
    not (or that was changed since: is_checked), and then checks what needs
    the model: the shapes that follow its joints, and the path's geometry.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(
            f"scenario must be a Scenario (from load_scenario), got {type(scenario).__name__}"
        )
    _check_finite(scenario, "")
    check_scenario_fields(scenario)
    # Then each component's config, by its own module.
    arm, trajectory, controller = scenario.arm, scenario.trajectory, scenario.controller
    # The controller first: the simulation's step bound depends on its period.
    check_controller_config(controller, knot_period=trajectory.knot_period)
    check_law_config(controller, num_task_coordinates=len(arm.task_coordinates))
    check_simulation_config(
        scenario.simulation,
        knot_period=trajectory.knot_period,
        control_period=controller.control_period,
    )
    # Any arm's ranges first, then what the arm's model takes of them.
    check_arm_config(arm)
    arm_model_class(arm).check_config(arm, plant_link_lengths=scenario.plant_link_lengths)
    check_trajectory_config(trajectory, task=TaskSpace(arm.task_coordinates))
    check_fault_config(scenario.faults)
    check_dynamics_config(scenario.dynamics, plant_name=scenario.plant)
    check_sensor_config(scenario.sensor, control_period=controller.control_period)
    check_lcm_config(scenario.lcm)


def check_scenario_fields(scenario, *, num_joints=None):
    """Raises RrArmError for the Scenario's own fields: the simulated arm, its start, the plant.

    ``num_joints``: the arm's, to check the initial joint offset's length.
    """
    if scenario.plant_model is not None and scenario.plant_link_lengths is not None:
        raise RrArmError("plant_model: give plant_model or plant_link_lengths, not both")
    offset = scenario.initial_joint_offset or ()
    if num_joints is not None and offset and len(offset) != num_joints:
        raise RrArmError(
            f"initial_joint_offset: must hold one offset per joint ({num_joints}), "
            f"got {len(offset)}"
        )
    for i, value in enumerate(offset):
        if not -math.pi / 2 <= value <= math.pi / 2:
            raise RrArmError(f"initial_joint_offset[{i}]: must lie in [−π/2, π/2], got {value}")
    if not isinstance(scenario.plant, str) or scenario.plant not in PLANTS:
        raise RrArmError(f"plant: must be one of {', '.join(PLANTS)}, got {shown(scenario.plant)}")


def _check_finite(value, path):
    if dataclasses.is_dataclass(value) or hasattr(value, "__fields__"):
        for name in _fields_of(type(value)):
            _check_finite(getattr(value, name), f"{path}.{name}" if path else name)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _check_finite(item, f"{path}[{i}]")
    elif isinstance(value, dict):
        for key, item in value.items():
            _check_finite(item, f"{path}.{key}")
    elif isinstance(value, float) and not math.isfinite(value):
        raise RrArmError(f"{path}: must be a finite number, got {shown(value)}")


def check_field(key, *, what="key"):
    """Raises unless ``key`` (dotted, e.g. ``controller.R``) names a scenario field."""
    if field_type(Scenario, key) is None:
        raise RrArmError(f"{what} {key}: not a scenario field")


def _key_name(key):
    """A YAML key for a message: as it is, or cut short if it is long or not a string."""
    text = str(key)
    return text if isinstance(key, str) and len(text) <= 40 else shown(key)


def field_type(schema, key):
    """The type of the field ``key`` (dotted) of a config ``schema``, or None if it has none."""
    for part in key.split("."):
        while _is_optional(schema) and len(_alternatives(schema)) == 1:
            (schema,) = _alternatives(schema)
        if not _is_config(schema) or part not in _fields_of(schema):
            return None
        schema = _fields_of(schema)[part]
    return schema


def _is_config(schema):
    return dataclasses.is_dataclass(schema) or hasattr(schema, "__fields__")


def _check_text_size(text, source):
    if len(text) > MAX_SCENARIO_BYTES:
        raise RrArmError(
            f"{source}: holds {len(text)} characters; at most {MAX_SCENARIO_BYTES} are allowed"
        )


def _read_scenario_file(filename):
    """The file's text: at most MAX_SCENARIO_BYTES, UTF-8, from a file rather than a device."""
    path = Path(filename)
    try:
        # Opened without blocking, so that a named pipe with no writer reads
        # as empty instead of waiting for one for ever; then read as usual
        # (a pipe with a writer, e.g. a shell's <(…), waits for its text).
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        os.set_blocking(descriptor, True)
        with os.fdopen(descriptor, "rb") as f:
            content = f.read(MAX_SCENARIO_BYTES + 1)
    except OSError as e:
        raise RrArmError(f"scenario file {filename}: cannot be read ({e.strerror})") from None
    if len(content) > MAX_SCENARIO_BYTES:
        raise RrArmError(
            f"scenario file {filename}: is larger than {MAX_SCENARIO_BYTES} bytes, "
            f"the most a scenario file may hold"
        )
    if not content.strip():
        raise RrArmError(
            f"scenario file {filename}: is empty; it must hold a scenario or named scenarios"
        )
    try:
        return content.decode("utf-8")
    except UnicodeDecodeError as e:
        raise RrArmError(
            f"scenario file {filename}: is not UTF-8 text (byte {e.start} is {content[e.start]:#x})"
        ) from None


def _count_values(raw, counts=None):
    """How many values ``raw`` holds once its shared parts (YAML aliases) are expanded."""
    counts = {} if counts is None else counts
    if id(raw) in counts:
        return counts[id(raw)]
    children = raw.values() if isinstance(raw, dict) else raw if isinstance(raw, list) else ()
    count = 1 + sum(_count_values(child, counts) for child in children)
    counts[id(raw)] = count
    return count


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
        raise RrArmError(f"{source}: must be a YAML mapping of keys to values, got {shown(raw)}")
    _check_unique_keys(text, source)
    count = _count_values(raw)
    if count > MAX_SCENARIO_VALUES:
        raise RrArmError(
            f"{source}: expands to {count:.3g} values (YAML aliases?); "
            f"at most {MAX_SCENARIO_VALUES} are allowed"
        )
    return raw


def _check_unique_keys(text, source):
    """Raises if a mapping of the YAML gives a key twice (YAML would keep the last silently)."""
    import yaml

    seen, stack = set(), [yaml.compose(text, Loader=yaml.SafeLoader)]
    while stack:
        node = stack.pop()
        # An alias is the node it names: each is looked at once.
        if node is None or id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            keys = {}
            for key, value in node.value:
                name = key.value if isinstance(key, yaml.ScalarNode) else None
                if name is not None and name != "<<" and name in keys:
                    raise RrArmError(
                        f"{source}: key {shown(name)} is given twice in one mapping (lines "
                        f"{keys[name] + 1} and {key.start_mark.line + 1}); give it once"
                    )
                keys[name] = key.start_mark.line
                stack.append(value)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)


def _is_single_scenario(raw):
    names = {field.name for field in dataclasses.fields(Scenario)}
    return bool(raw) and set(raw) <= names


def _names(raw, count=20):
    """The scenario names of ``raw`` for a message: the first ``count``, each cut short."""
    names = [shown_text(key) for key in raw]
    more = f", … ({len(names)} in all)" if len(names) > count else ""
    return ", ".join(names[:count]) + more


def _pick_name(raw, *, name, source):
    if name is None:
        if len(raw) == 1:
            return next(iter(raw))
        raise RrArmError(f"{source}: holds several scenarios; pick one of {_names(raw)}")
    if name not in raw:
        raise RrArmError(f"scenario name {shown(name)}: not in {source}; pick one of {_names(raw)}")
    if not isinstance(raw[name], dict):
        raise RrArmError(f"{source}: scenario {name!r} must be a mapping, got {shown(raw[name])}")
    return name


def _load_typed(*, raw, text, child_name, defaults, source):
    _check_schema(raw, Scenario, "")
    if _floats_in_unions(raw, Scenario):
        # Drake's loader takes an integer for a float field, but not for a
        # float in a union (max_joint_speed: 1); the schema allows it. raw
        # is the one scenario, its YAML merges resolved.
        text, child_name = yaml_dump(raw), None
    try:
        return yaml_load_typed(schema=Scenario, data=text, child_name=child_name, defaults=defaults)
    except Exception as e:  # The schema check above should leave nothing here.
        raise RrArmError(f"{source}: {str(e).splitlines()[0]}") from None


def _floats_in_unions(value, schema):
    """Makes float every integer that ``schema`` reads as a float of a union; whether any was.

    ``value`` is raw YAML that passed _check_schema, changed in place.
    """
    if _is_optional(schema):
        alternatives = _alternatives(schema)
        if float in alternatives and isinstance(value, int) and not isinstance(value, bool):
            return True
        for inner in alternatives:
            kind = _KINDS.get(typing.get_origin(inner) or inner, dict)
            if isinstance(value, kind) and not isinstance(value, (bool, str, int, float)):
                return _floats_in_unions(value, inner)
        return False
    origin = typing.get_origin(schema)
    changed = False
    if origin is list and isinstance(value, list):
        for item in value:
            changed |= _floats_in_unions(item, typing.get_args(schema)[0])
    elif isinstance(value, dict) and origin is not dict and schema not in _KINDS:
        fields = _fields_of(schema)
        for key, item in value.items():
            if key in fields:
                if _floats_in_unions(item, fields[key]):
                    changed = True
                    if isinstance(item, int) and not isinstance(item, bool):
                        value[key] = float(item)
    return changed


@functools.cache
def _fields_of(schema):
    """The (name, type) fields of a dataclass or of a pydrake config struct."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {field.name: hints[field.name] for field in dataclasses.fields(schema)}
    return {field.name: field.type for field in schema.__fields__}


def _is_optional(schema):
    return typing.get_origin(schema) in (typing.Union, types.UnionType)


def _alternatives(schema):
    """The types a union admits besides None."""
    return [arg for arg in typing.get_args(schema) if arg is not type(None)]


def _type_name(schema):
    origin = typing.get_origin(schema)
    if _is_optional(schema):
        names = " or ".join(_type_name(inner) for inner in _alternatives(schema))
        return f"null or {names}" if type(None) in typing.get_args(schema) else names
    if origin is list:
        return f"a list of {_plural(typing.get_args(schema)[0])}"
    return {float: "number", int: "integer", str: "string", bool: "true/false"}.get(
        schema, "mapping"
    )


def _plural(schema):
    """What a list of ``schema`` holds, for a message: "numbers", "lists of numbers"."""
    if typing.get_origin(schema) is list:
        return f"lists of {_plural(typing.get_args(schema)[0])}"
    return {float: "numbers", int: "integers", str: "strings", bool: "true/false values"}.get(
        schema, "mappings"
    )


_KINDS = {str: str, list: list, float: (int, float), int: int, bool: bool}


def _check_schema(value, schema, path):
    """Checks raw YAML against the config schema, naming the first key or type at fault."""
    where = path or "scenario"
    origin = typing.get_origin(schema)
    if _is_optional(schema):
        if value is None:
            return
        alternatives = _alternatives(schema)
        if len(alternatives) > 1:
            # A union of kinds (e.g. a list or a string): the value's own kind picks one.
            for inner in alternatives:
                kind = _KINDS.get(typing.get_origin(inner) or inner, dict)
                if isinstance(value, kind) and (kind is bool or not isinstance(value, bool)):
                    return _check_schema(value, inner, path)
            raise RrArmError(f"{where}: must be {_type_name(schema)}, got {shown(value)}")
        _check_schema(value, alternatives[0], path)
    elif origin is dict:
        if not isinstance(value, dict):
            raise RrArmError(f"{where}: must be a mapping of names to values, got {shown(value)}")
        for key, item in value.items():
            if not isinstance(key, str):
                raise RrArmError(f"{where}: its keys must be names (strings), got {shown(key)}")
            _check_schema(item, typing.get_args(schema)[1], f"{path}.{key}")
    elif origin is list:
        if not isinstance(value, list):
            raise RrArmError(f"{where}: must be {_type_name(schema)}, got {shown(value)}")
        for i, item in enumerate(value):
            _check_schema(item, typing.get_args(schema)[0], f"{path}[{i}]")
    elif schema is float:
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise RrArmError(f"{where}: must be a number, got {shown(value)}")
        try:
            float(value)
        except ValueError:
            raise RrArmError(f"{where}: must be a number, got {shown(value)}") from None
        except OverflowError:
            raise RrArmError(
                f"{where}: must be a number of at most ±1.8e308, got {shown(value)}"
            ) from None
    elif schema is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise RrArmError(f"{where}: must be an integer, got {shown(value)}")
    elif schema is bool:
        if not isinstance(value, bool):
            raise RrArmError(f"{where}: must be true or false, got {shown(value)}")
    elif schema is str:
        if not isinstance(value, str):
            raise RrArmError(f"{where}: must be a string, got {shown(value)}")
    else:
        if not isinstance(value, dict):
            raise RrArmError(f"{where}: must be a mapping of keys to values, got {shown(value)}")
        fields = _fields_of(schema)
        for key, item in value.items():
            if key not in fields:
                raise RrArmError(
                    f"{path + '.' if path else ''}{_key_name(key)}: unknown key; "
                    f"allowed keys here are {', '.join(fields)}"
                )
            _check_schema(item, fields[key], f"{path + '.' if path else ''}{key}")
