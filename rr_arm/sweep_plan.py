"""A sweep's plan: its variations, checked once, made into identified cases before any runs.

A case is the base scenario with some dotted keys overridden
(``controller.R``, ``plant_link_lengths`` …): every combination of the grid's
values, each drawn ``samples`` times for the random variations. make_plan
checks the keys, the draws and each grid value against the scenario, and
names each case by a hash of what it runs (case_id): its overrides, the base
and the content of the model files it reads.
"""

import dataclasses
import hashlib
import itertools
import json
import math

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load

from rr_arm.errors import RrArmError
from rr_arm.limits import MAX_CASES, MAX_MODEL_BYTES, shown
from rr_arm.model_includes import files_read
from rr_arm.model_reading import read_bounded
from rr_arm.results import METRIC_NAMES, TORQUE_METRIC_NAMES
from rr_arm.scenario import Scenario, check_field, field_type, load_scenario

# Matrix-valued keys: a number r given for one of them means r · I.
MATRIX_KEYS = {"controller.Q", "controller.R", "controller.Qf"}

# Numeric fields that take only whole multiples of another: no random draw.
WHOLE_MULTIPLES = {
    "trajectory.knot_period": "a whole fraction of trajectory.duration",
    "controller.control_period": "a whole fraction of trajectory.knot_period",
    "sensor.delay": "a whole multiple of controller.control_period",
}


@dataclasses.dataclass(frozen=True)
class UniformRelative:
    """Each entry uniform within ±``fraction`` of the base scenario's value (e.g. 0.1 for ±10%)."""

    fraction: float


@dataclasses.dataclass(frozen=True)
class Uniform:
    """Each entry uniform in [low, high] (same shape as the value it replaces)."""

    low: float
    high: float


@dataclasses.dataclass
class Variations:
    """What a sweep varies.

    Attributes:
        grid: dotted key → list of values; every combination is a case.
        random: dotted key → UniformRelative or Uniform, drawn ``samples``
            times for each grid combination from a generator seeded by the
            sweep's ``seed``.
        samples: random draws per grid combination (0 without ``random``).
    """

    grid: dict = dataclasses.field(default_factory=dict)
    random: dict = dataclasses.field(default_factory=dict)
    samples: int = 0


@dataclasses.dataclass(frozen=True)
class Plan:
    """A sweep's cases, checked and identified: what runs, before anything runs.

    Attributes:
        design: the base scenario's Design (rr_arm.design.make_design).
        base_text: the base scenario as YAML, over which each case is loaded.
        cases: the distinct cases in case order, each {dotted key: value}.
        ids: each case's case_id, in case order.
        keys: the varied keys, the grid's first: a row's parameter columns.
        metrics: the metrics a row holds: METRIC_NAMES, and the
            orientation's for a pose task.
    """

    design: object
    base_text: str
    cases: list
    ids: list
    keys: list
    metrics: tuple


def make_plan(base_scenario, variations, *, seed, design):
    """The Plan of a sweep of ``variations`` over ``base_scenario``, every case checked.

    Args:
        base_scenario: a Scenario.
        variations: Variations that check_variations has accepted.
        seed: the random draws' seed, a whole number ≥ 0.
        design: the base scenario's Design, which gives the matrix sizes,
            the meaning of null keys and the metrics.

    Raises:
        RrArmError: the seed, a key, a draw or a grid value that the sweep
            refuses (check_case_values).
    """
    _check_seed(seed)
    base_text = yaml_dump_typed(base_scenario)
    sizes = matrix_sizes(design)
    cases = _expand(
        base_text, variations, seed=seed, sizes=sizes, null_values=design.arm.null_values()
    )
    check_case_values(base_scenario, variations, sizes=sizes)
    digests = {}
    ids = [case_id(base_text, case, model_digests(base_scenario, case, digests)) for case in cases]
    keys = list(variations.grid) + [k for k in variations.random if k not in variations.grid]
    dynamic = base_scenario.plant == "dynamic" or "plant" in keys
    return Plan(design, base_text, cases, ids, keys, _metrics(design.task, dynamic=dynamic))


def _metrics(task, *, dynamic):
    """The metrics a sweep's rows hold: METRIC_NAMES, the orientation's for a pose task, and
    the torques' where a case may run on the dynamic plant (empty for a kinematic case)."""
    return METRIC_NAMES + task.angle_metric_names + (TORQUE_METRIC_NAMES if dynamic else ())


def _get(scenario_dict, key):
    """The value of a dotted key in a dumped scenario; None where the dump leaves it out."""
    check_field(key, what="sweep key")
    value = scenario_dict
    for part in key.split("."):
        value = value.get(part) if isinstance(value, dict) else None
    return value


def matrix_sizes(design):
    """The size of each of MATRIX_KEYS for a Design's arm: m for Q and Qf, n for R."""
    m, n = design.kinematics.num_task_coordinates, design.kinematics.num_joints
    return {"controller.Q": m, "controller.R": n, "controller.Qf": m}


def _plain(value):
    """Plain Python numbers and lists, which YAML and CSV can carry."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value


def count_cases(variations):
    """How many cases ``variations`` makes, without making them."""
    count = max(variations.samples, 1) if variations.random else 1
    for values in variations.grid.values():
        count *= len(values)
    return count


def check_variations(variations):
    """Raises RrArmError for variations that are malformed or make too many cases."""
    if not isinstance(variations, Variations):
        raise TypeError(f"sweep: variations must be a Variations, got {type(variations).__name__}")
    samples = variations.samples
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 0:
        raise RrArmError(f"sweep samples: must be a whole number ≥ 0, got {shown(samples)}")
    if variations.random and samples < 1:
        raise RrArmError("sweep samples: random variations need samples ≥ 1")
    if samples and not variations.random:
        raise RrArmError("sweep samples: given without random variations")
    for key, values in variations.grid.items():
        if not isinstance(values, (list, tuple)) or not values:
            raise RrArmError(f"sweep grid {key}: needs a list of at least one value", field=key)
    for key, distribution in variations.random.items():
        if isinstance(distribution, UniformRelative):
            fraction = distribution.fraction
            if not (isinstance(fraction, (int, float)) and 0.0 <= fraction < 1.0):
                raise RrArmError(
                    f"sweep random {key}: the fraction of ±P% must lie in [0, 1), "
                    f"got {shown(fraction)}",
                    field=key,
                )
        elif isinstance(distribution, Uniform):
            low, high = distribution.low, distribution.high
            numbers = all(isinstance(v, (int, float)) and math.isfinite(v) for v in (low, high))
            if not numbers or not low < high:
                raise RrArmError(
                    f"sweep random {key}: U(low, high) needs finite numbers with low < high, "
                    f"got U({shown(low)}, {shown(high)})",
                    field=key,
                )
        else:
            raise RrArmError(f"sweep random {key}: needs UniformRelative or Uniform", field=key)
    count = count_cases(variations)
    if count > MAX_CASES:
        raise RrArmError(
            f"sweep: {count:.3g} cases (grid values × samples); at most {MAX_CASES} are allowed"
        )


def _check_seed(seed):
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise RrArmError(f"sweep seed: must be a whole number ≥ 0, got {shown(seed)}")


def expand_cases(base_text, variations, *, seed=0, sizes=None, null_values=None):
    """The sweep's distinct cases, in a fixed order: a list of {dotted key: value}.

    Grid values for Q, R or Qf may be numbers r, meaning r · I of the size
    ``sizes`` gives (see matrix_sizes; 2 each when None). Random draws come
    from ``numpy.random.default_rng(seed)``, in case order, so the same call
    gives the same cases. A case that repeats an earlier one (the same grid
    value twice, or a ±0% draw) is left out: each distinct case runs once.
    ``null_values`` says what a key the base leaves null means, for a random
    draw around it (ArmModel.null_values).
    """
    check_variations(variations)
    _check_seed(seed)
    return _expand(base_text, variations, seed=seed, sizes=sizes, null_values=null_values)


def _expand(base_text, variations, *, seed, sizes, null_values):
    """expand_cases, of variations and a seed already checked."""
    sizes = sizes or dict.fromkeys(MATRIX_KEYS, 2)
    base = yaml_load(data=base_text)
    for key in list(variations.grid) + list(variations.random):
        _get(base, key)
    grid_keys = list(variations.grid)
    grid_values = [_grid_values(key, variations.grid[key], sizes) for key in grid_keys]
    rng = np.random.default_rng(seed)
    cases, seen = [], set()
    for combination in itertools.product(*grid_values):
        fixed = dict(zip(grid_keys, combination, strict=True))
        for _ in range(max(variations.samples, 1) if variations.random else 1):
            case = dict(fixed)
            for key, distribution in variations.random.items():
                nominal = _numeric_base_value(base, key, case, sizes, null_values or {})
                if isinstance(distribution, UniformRelative):
                    draw = nominal * (
                        1.0 + rng.uniform(-1, 1, nominal.shape) * distribution.fraction
                    )
                else:
                    draw = rng.uniform(distribution.low, distribution.high, nominal.shape)
                case[key] = _plain(draw)
            identity = _identity(case)
            if identity not in seen:
                seen.add(identity)
                cases.append(case)
    return cases


def _grid_values(key, values, sizes):
    """A grid key's values as plain numbers and lists; r · I for a number r given for a matrix."""
    if key in MATRIX_KEYS:
        values = [
            (float(v) * np.eye(sizes[key])).tolist()
            if isinstance(v, (int, float)) and not isinstance(v, bool)
            else v
            for v in values
        ]
    return [_plain(v) for v in values]


def _identity(case):
    """What makes two cases one: their values, with 1, 1.0 and [[1, 0], [0, 1]] alike."""
    return json.dumps(_as_floats(case), sort_keys=True)


def _as_floats(value):
    """``value`` with whole numbers as floats, so that 1, 1.0 and [[1, 0], [0, 1]] are one case.

    Every numeric scenario field is a float.
    """
    if isinstance(value, dict):
        return {key: _as_floats(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_as_floats(item) for item in value]
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _numeric_base_value(base, key, case, sizes, null_values):
    value = _base_value(base, key, case, sizes, null_values)
    if key in WHOLE_MULTIPLES:
        raise RrArmError(
            f"sweep random {key}: draws real numbers, and {key} must be {WHOLE_MULTIPLES[key]}, "
            f"which a draw almost never is; give its values with a grid",
            field=key,
        )
    if isinstance(value, bool) or isinstance(value, int) and _is_integer_field(key):
        raise RrArmError(
            f"sweep random {key}: draws real numbers, and {key} is "
            f"{'true/false' if isinstance(value, bool) else 'an integer'}; give its values "
            f"with a grid",
            field=key,
        )
    try:
        nominal = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RrArmError(
            f"sweep random {key}: varies numbers only, and the base scenario's value is "
            f"{shown(value)}",
            field=key,
        ) from None
    return nominal


def _is_integer_field(key):
    """Whether the scenario field ``key`` (dotted) holds an integer, e.g. sensor.seed."""
    return field_type(Scenario, key) is int


def _base_value(base, key, case, sizes, null_values):
    """The value a random draw varies: the case's, else the base's, with null's meaning."""
    if key in case:
        return case[key]
    value = _get(base, key)
    if value is not None:
        return value
    defaults = {
        **null_values,
        **{k: np.eye(size).tolist() for k, size in sizes.items() if k != "controller.Qf"},
    }
    if key not in defaults:
        raise RrArmError(
            f"sweep random {key}: the base scenario leaves it null; give a value", field=key
        )
    return defaults[key]


def overrides_text(case):
    """A case's keys as the YAML text that load_scenario merges over a base; None for none."""
    nested = {}
    for key, value in case.items():
        target = nested
        *parents, last = key.split(".")
        for part in parents:
            target = target.setdefault(part, {})
        target[last] = value
    return yaml_dump(nested) if nested else None


def check_case_values(base_scenario, variations, *, sizes):
    """Raises RrArmError naming a grid value that the scenario refuses, before any case runs.

    Each distinct grid value is loaded over the base scenario on its own
    (load_scenario's checks of types, shapes and ranges; the design of each
    case, its geometry and gains, is checked when the case runs, and a case
    that fails there is a failed row), and refused when the error is about
    that key alone. An error about another grid key too (a control period
    that the base's delay does not fit, say) may not hold in combination
    with that key's values: such cases run, and fail one by one if they
    must. Random draws are numbers of the base value's shape and need no
    check.
    """
    for key, values in variations.grid.items():
        others = [other for other in variations.grid if other != key]
        seen = set()
        for value in _grid_values(key, values, sizes):
            if _identity({key: value}) in seen:
                continue
            seen.add(_identity({key: value}))
            try:
                load_scenario(base=base_scenario, text=overrides_text({key: value}))
            except RrArmError as e:
                if _is_about_any(e, others):
                    continue
                raise RrArmError(f"sweep grid {key} = {shown(value)}: {e}", field=key) from None


def _is_about_any(error, keys):
    """Whether ``error`` is about any of ``keys``, by its field.

    An error raised without a field is taken to be about each key its
    message names.
    """
    if error.field is None:
        return any(key in str(error) for key in keys)
    fields = (error.field,) if isinstance(error.field, str) else error.field
    return any(key in fields for key in keys)


def case_id(base_text, case, models=""):
    """A stable id of a case: what identifies it in a results file.

    ``models`` is the content hash of the model files the case reads
    (model_digests): a case of a changed model file is another case.
    """
    text = base_text + "\n#\n" + json.dumps(case, sort_keys=True) + "\n#\n" + models
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def model_digests(base_scenario, case, _digests=None):
    """The content hashes of the models a case reads (arm.model, plant_model), as text.

    Each is the hash of the model's content and of every file it includes
    (files_read): a case whose model includes a changed file is another
    case too.
    """
    from rr_arm.arm_models import make_arm_model

    digests = {} if _digests is None else _digests
    arm = dataclasses.replace(
        base_scenario.arm,
        model=case.get("arm.model", base_scenario.arm.model),
        packages=case.get("arm.packages", base_scenario.arm.packages),
    )
    models = [(arm, arm.model), (arm, case.get("plant_model", base_scenario.plant_model))]
    parts = []
    for config, model in models:
        if model is None:
            continue
        if model not in digests:
            try:
                source = make_arm_model(dataclasses.replace(config, model=model)).source
                digests[model] = _model_digest(source)
            except RrArmError:
                # The case itself will fail and say why.
                digests[model] = "unreadable"
        parts.append(digests[model])
    return ",".join(parts)


def _model_digest(source):
    """A hash of a ModelSource's content and of each file Drake reads to parse it (files_read).

    Meshes are left out: the plants a sweep simulates register no geometry,
    so a mesh changes no run.
    """
    digest = hashlib.sha1(source.digest.encode())
    # Each file once, though several may include it.
    for path in dict.fromkeys(files_read(source)):
        try:
            content = read_bounded(
                path, bound=MAX_MODEL_BYTES, field_name="arm.model", what="an included file"
            )
            file_digest = hashlib.sha1(content).hexdigest()
        except RrArmError:
            file_digest = "missing"
        digest.update(f"\n{path}\n{file_digest}".encode())
    return digest.hexdigest()
