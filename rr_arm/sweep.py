"""Parameter sweeps and Monte Carlo studies on any ``concurrent.futures.Executor``.

A sweep is a list of cases, each the base scenario with some dotted keys
overridden (``controller.R``, ``plant_link_lengths`` …). Cases run on an
executor: by default a process pool with one worker per core; a
``dask.distributed`` Client's ``get_executor()`` runs the same call on a
cluster. Each case gives the metrics of ``SimulationResult.metrics()`` and its
parameters, or the error that stopped it.
"""

import collections
import concurrent.futures
import concurrent.futures.process
import contextlib
import csv
import dataclasses
import fcntl
import hashlib
import itertools
import json
import math
import multiprocessing
import xml.etree.ElementTree as ElementTree
import zlib
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load

from rr_arm.design import make_design
from rr_arm.errors import RrArmError
from rr_arm.executors import default_executor, shut_down, stop_executor
from rr_arm.files import OutputError
from rr_arm.limits import MAX_CASES, MAX_MODEL_BYTES, shown
from rr_arm.model_files import model_text, read_bounded, resolve_url
from rr_arm.results import METRIC_NAMES as METRIC_COLUMNS
from rr_arm.results import ORIENTATION_METRIC_NAMES
from rr_arm.scenario import Scenario, check_field, field_type, load_scenario
from rr_arm.simulation import simulate_design

# Matrix-valued keys: a number r given for one of them means r · I.
MATRIX_KEYS = {"controller.Q", "controller.R", "controller.Qf"}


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
            raise RrArmError(f"sweep grid {key}: needs a list of at least one value")
    for key, distribution in variations.random.items():
        if isinstance(distribution, UniformRelative):
            fraction = distribution.fraction
            if not (isinstance(fraction, (int, float)) and 0.0 <= fraction < 1.0):
                raise RrArmError(
                    f"sweep random {key}: the fraction of ±P% must lie in [0, 1), "
                    f"got {shown(fraction)}"
                )
        elif isinstance(distribution, Uniform):
            low, high = distribution.low, distribution.high
            numbers = all(isinstance(v, (int, float)) and math.isfinite(v) for v in (low, high))
            if not numbers or not low < high:
                raise RrArmError(
                    f"sweep random {key}: U(low, high) needs finite numbers with low < high, "
                    f"got U({shown(low)}, {shown(high)})"
                )
        else:
            raise RrArmError(f"sweep random {key}: needs UniformRelative or Uniform")
    count = count_cases(variations)
    if count > MAX_CASES:
        raise RrArmError(
            f"sweep: {count:.3g} cases (grid values × samples); at most {MAX_CASES} are allowed"
        )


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
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise RrArmError(f"sweep seed: must be a whole number ≥ 0, got {shown(seed)}")
    sizes = sizes or dict.fromkeys(MATRIX_KEYS, 2)
    base = yaml_load(data=base_text)
    for key in list(variations.grid) + list(variations.random):
        _get(base, key)
    grid_keys = list(variations.grid)
    grid_values = []
    for key in grid_keys:
        values = list(variations.grid[key])
        if key in MATRIX_KEYS:
            values = [
                (float(v) * np.eye(sizes[key])).tolist()
                if isinstance(v, (int, float)) and not isinstance(v, bool)
                else _plain(v)
                for v in values
            ]
        grid_values.append([_plain(v) for v in values])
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
            identity = json.dumps(_as_floats(case), sort_keys=True)
            if identity not in seen:
                seen.add(identity)
                cases.append(case)
    return cases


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


# Numeric fields that take only whole multiples of another: no random draw.
WHOLE_MULTIPLES = {
    "trajectory.knot_period": "a whole fraction of trajectory.duration",
    "controller.control_period": "a whole fraction of trajectory.knot_period",
    "sensor.delay": "a whole multiple of controller.control_period",
}


def _numeric_base_value(base, key, case, sizes, null_values):
    value = _base_value(base, key, case, sizes, null_values)
    if key in WHOLE_MULTIPLES:
        raise RrArmError(
            f"sweep random {key}: draws real numbers, and {key} must be {WHOLE_MULTIPLES[key]}, "
            f"which a draw almost never is; give its values with a grid"
        )
    if isinstance(value, bool) or isinstance(value, int) and _is_integer_field(key):
        raise RrArmError(
            f"sweep random {key}: draws real numbers, and {key} is "
            f"{'true/false' if isinstance(value, bool) else 'an integer'}; give its values "
            f"with a grid"
        )
    try:
        nominal = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RrArmError(
            f"sweep random {key}: varies numbers only, and the base scenario's value is "
            f"{shown(value)}"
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
        raise RrArmError(f"sweep random {key}: the base scenario leaves it null; give a value")
    return defaults[key]


def _overrides_text(case):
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
    that key alone. An error that names another grid key (a control period
    that the base's delay does not fit, say) may not hold in combination
    with that key's values: such cases run, and fail one by one if they
    must. Random draws are numbers of the base value's shape and need no
    check.
    """
    text = yaml_dump_typed(base_scenario)
    others = {key: [k for k in variations.grid if k != key] for key in variations.grid}
    for key, values in variations.grid.items():
        single = Variations(grid={key: list(values)})
        for case in expand_cases(text, single, sizes=sizes):
            try:
                load_scenario(base=base_scenario, text=_overrides_text(case))
            except RrArmError as e:
                message = str(e)
                if any(other in message for other in others[key]):
                    continue
                raise RrArmError(f"sweep grid {key} = {shown(case[key])}: {e}") from None


def check_sweep(base_scenario, variations, *, seed=0):
    """Raises for what sweep() would refuse, without running a case: keys, counts, values.

    Returns:
        The base scenario's Design (rr_arm.design.make_design).
    """
    design = make_design(base_scenario, where="sweep")
    sizes = matrix_sizes(design)
    expand_cases(
        yaml_dump_typed(base_scenario),
        variations,
        seed=seed,
        sizes=sizes,
        null_values=design.arm.null_values(),
    )
    check_case_values(base_scenario, variations, sizes=sizes)
    return design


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
    (included_files): a case whose model includes a changed file is another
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
    """A hash of a ModelSource's content and of each file it includes, with the URI naming it."""
    digest = hashlib.sha1(source.digest.encode())
    for uri, content in included_files(source):
        file_digest = "missing" if content is None else hashlib.sha1(content).hexdigest()
        digest.update(f"\n{uri}\n{file_digest}".encode())
    return digest.hexdigest()


def included_files(source):
    """The files a model includes, directly or through another: (URI, bytes), in a fixed order.

    SDFormat's ``<include><uri>`` as Drake's parser finds it: package://,
    model:// and file:// URIs through the model's package map, a path from
    the working folder; for a model folder, its model.config and the files
    its ``<sdf>`` entries name. The bytes are None for a file that cannot be
    found or read: the case that needs it fails and says why. Meshes are
    left out: the plants a sweep simulates register no geometry, so a mesh
    changes no run.

    Raises:
        RrArmError: the model's own file cannot be read (model_text).
    """
    package_map = source.package_map()
    pending = [(model_text(source), None)]
    found, seen = [], set()
    while pending:
        text, folder = pending.pop()
        for uri, base in _included_uris(text, folder):
            path = _included_path(uri, package_map=package_map, base=base)
            if path is None:
                found.append((uri, None))
                continue
            if path.is_dir():
                path = path / "model.config"
            # Each file once: an include may come back to a file met before.
            if path in seen:
                continue
            seen.add(path)
            try:
                content = read_bounded(
                    path, bound=MAX_MODEL_BYTES, field_name="arm.model", what="an included file"
                )
            except RrArmError:
                found.append((uri, None))
                continue
            found.append((uri, content))
            pending.append((content, path.parent))
    return found


def _included_uris(text, folder):
    """(URI, the folder a relative one is from) of what an SDFormat file or model.config names.

    An SDFormat file's <include>s, from the working folder, as Drake looks
    for them; a model.config's <sdf> entries, from its ``folder``.
    """
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError:
        # Drake refuses it when the case runs.
        return []
    if root.tag == "model":
        entries, base = root.findall("sdf"), folder
    else:
        entries = [uri for include in root.iter("include") for uri in include.findall("uri")]
        base = Path.cwd()
    return [(entry.text.strip(), base) for entry in entries if entry.text and entry.text.strip()]


def _included_path(uri, *, package_map, base):
    """The file (or model folder) an include's URI names, or None where none can be found."""
    if "://" in uri:
        try:
            return Path(resolve_url(package_map, uri))
        except RrArmError:
            return None
    return base / uri


_base_scenarios = {}


def load_case(base_text, case):
    """The scenario of one case: the base (parsed once per process) with the case's keys."""
    if base_text not in _base_scenarios:
        if len(_base_scenarios) >= 8:
            _base_scenarios.pop(next(iter(_base_scenarios)))
        _base_scenarios[base_text] = load_scenario(text=base_text)
    return load_scenario(base=_base_scenarios[base_text], text=_overrides_text(case))


def run_case(base_text, case):
    """Runs one case (in a worker); returns its row: metrics, or the error that stopped it.

    The case is designed as a sweep's (make_design, where="sweep"): the
    compiled law unless the scenario names an implementation.
    """
    row = {"status": "ok", "error": ""}
    try:
        design = make_design(load_case(base_text, case), where="sweep")
        result = simulate_design(design)
        row.update(result.metrics(), outcome=result.outcome())
    except RrArmError as e:
        row.update(status="failed", error=str(e))
    except (Exception, SystemExit) as e:
        # A bug, or an assertion inside Drake (which ends in SystemExit): one
        # case must not stop the sweep.
        first = str(e).strip().splitlines()[0] if str(e).strip() else ""
        row.update(status="failed", error=f"internal error: {type(e).__name__}: {first}")
    return row


def _metric_columns(task):
    """The metrics a sweep's rows hold: METRIC_COLUMNS, and the orientation's for a pose task."""
    return METRIC_COLUMNS + (ORIENTATION_METRIC_NAMES if task.has_orientation else ())


def _columns(keys, metrics=METRIC_COLUMNS):
    # The last column is a checksum of the others: a line cut short by an
    # interrupted write fails it, whatever it was cut in.
    return ("case", "case_id", *keys, "status", "outcome", "error", *metrics, "check")


def _checksum(fields):
    return f"{zlib.crc32(chr(31).join(fields).encode()):08x}"


def _read_recorded(results, path, columns):
    """Rows already in the results whose checksum holds, by case id.

    An empty file is a new one: it gets the header. A row that fails its
    checksum (a line cut short by an interrupted write) is dropped, the file
    rewritten without it, and its case runs again.
    """
    results.seek(0)
    try:
        text = results.read()
    except UnicodeDecodeError:
        raise OutputError(path, "is not a sweep's results CSV; use a new file") from None
    if not text:
        results.write(",".join(columns) + "\n")
        results.flush()
        return {}
    lines = text.splitlines()
    try:
        header, *rows = csv.reader(lines)
    except csv.Error:
        raise OutputError(path, "is not a sweep's results CSV; use a new file") from None
    if tuple(header) != columns:
        raise OutputError(
            path, "its columns are those of another sweep (or of no sweep); use a new file"
        )
    recorded = {}
    for row in rows:
        if len(row) == len(columns) and row[-1] == _checksum(row[:-1]):
            recorded.setdefault(row[1], dict(zip(columns, row, strict=True)))
    if len(recorded) != len(rows) or not text.endswith("\n"):
        # Torn or repeated rows: rewrite the file with the good ones, in place
        # (it is locked; at worst an interruption here costs the rows' reruns).
        results.seek(0)
        results.truncate()
        writer = csv.writer(results, lineterminator="\n")
        writer.writerow(columns)
        for row in recorded.values():
            writer.writerow([row[c] for c in columns])
        results.flush()
    return recorded


@contextlib.contextmanager
def _locked(path):
    """The results file, opened for reading and appending and locked while the sweep runs."""
    path = Path(path)
    try:
        handle = path.open("a+", newline="", encoding="utf-8")
    except OSError as e:
        raise OutputError(path, f"cannot be opened for the results ({e.strerror})") from None
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(
                path, "another sweep is writing it; wait for it or use another file"
            ) from None
        yield handle
    finally:
        handle.close()


def _csv_value(value):
    if isinstance(value, float):
        return f"{value:.12g}"
    if isinstance(value, (list, tuple)):
        return json.dumps(value)
    return str(value)


def _parse(row, keys, metrics=METRIC_COLUMNS):
    # A row read back from the results file has its checksum; a new one has not.
    parsed = {column: value for column, value in row.items() if column != "check"}
    parsed["case"] = int(row["case"])
    for key in keys:
        try:
            parsed[key] = json.loads(row[key])
        except (TypeError, ValueError):
            # A text value (e.g. a design model's name) is written as itself.
            parsed[key] = row[key]
    for metric in metrics:
        value = row.get(metric, "")
        parsed[metric] = float(value) if value not in ("", None) else math.nan
    return parsed


def sweep(
    base_scenario,
    variations,
    *,
    executor=None,
    seed=0,
    results=None,
    progress=None,
    started=None,
):
    """Runs every case of ``variations`` over ``base_scenario``; returns the table.

    Args:
        base_scenario: a Scenario (e.g. from load_scenario).
        variations: a Variations.
        executor: any concurrent.futures.Executor; None for a process pool
            with one worker per core. A dask.distributed Client's
            ``get_executor()`` works unchanged.
        seed: the random draws' seed.
        results: a CSV path appended to as each case finishes. Cases already
            in it are not run again, so an interrupted sweep resumes.
        progress: called with each row as it finishes (e.g. a tqdm update).
        started: called with (cases, cases read back from ``results``) once
            they are known, before any case runs; or None.

    Returns:
        A list of dicts, one per case in case order: ``case``, ``case_id``,
        the varied keys, ``status`` (ok or failed), ``error`` and the metrics.
    """
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        # A worker importing a script that calls sweep() at its top level
        # would start a sweep of its own (and find the results file locked).
        raise RrArmError(
            "sweep: called while a worker process imports the script; in a script, call "
            'sweep() under `if __name__ == "__main__":`'
        )
    if not isinstance(base_scenario, Scenario):
        raise TypeError(
            f"sweep: base_scenario must be a Scenario (from load_scenario), "
            f"got {type(base_scenario).__name__}"
        )
    check_variations(variations)
    base_text = yaml_dump_typed(base_scenario)
    design = check_sweep(base_scenario, variations, seed=seed)
    cases = expand_cases(
        base_text,
        variations,
        seed=seed,
        sizes=matrix_sizes(design),
        null_values=design.arm.null_values(),
    )
    keys = list(variations.grid) + [k for k in variations.random if k not in variations.grid]
    metrics = _metric_columns(design.task)
    columns = _columns(keys, metrics)
    digests = {}
    ids = [case_id(base_text, case, model_digests(base_scenario, case, digests)) for case in cases]
    with _locked(results) if results else contextlib.nullcontext() as handle:
        recorded = _read_recorded(handle, results, columns) if results else {}
        rows = {key: _parse(row, keys, metrics) for key, row in recorded.items() if key in ids}
        pending = [(i, ids[i], cases[i]) for i in range(len(cases)) if ids[i] not in rows]
        if started:
            started(len(cases), len(cases) - len(pending))
        owned = executor is None
        executor = executor or default_executor()
        futures = {}
        try:
            for index, key, case in pending:
                futures[executor.submit(run_case, base_text, case)] = (index, key, case)
            for future in concurrent.futures.as_completed(futures):
                index, key, case = futures[future]
                row = {"case": index, "case_id": key, **case, **future.result()}
                fields = [_csv_value(row.get(c, "")) for c in columns[:-1]]
                if results:
                    csv.writer(handle, lineterminator="\n").writerow([*fields, _checksum(fields)])
                    handle.flush()
                rows[key] = _parse(dict(zip(columns, fields, strict=False)), keys, metrics)
                if progress:
                    progress(rows[key])
        except concurrent.futures.process.BrokenProcessPool:
            raise RrArmError(
                "sweep: the worker processes could not start or died; in a script, call "
                'sweep() under `if __name__ == "__main__":` (the workers import the script)'
            ) from None
        except BaseException:
            # Ctrl-C and the like: stop at once, keeping the rows written so far.
            for future in futures:
                future.cancel()
            if owned:
                stop_executor(executor)
            raise
        if owned:
            shut_down(executor, wait=True)
    return [rows[key] for key in ids]


def summarize(rows, variations, *, seconds=None, nominal=None, read_back=0):
    """Lines that sum a sweep's table up: counts and outcomes, errors, transients, the best case.

    Args:
        nominal: the metrics of the base scenario's own run, or None: the
            cases whose peak joint speed or largest distance from the path
            exceed 1.5 times its are counted.
        read_back: how many of the rows were read back from a results file,
            not run.
    """
    ok = [row for row in rows if row["status"] == "ok"]
    took = "" if seconds is None else f" in {seconds:.1f} s"
    back = "" if not read_back else f" ({read_back} read back from the results file, not run)"
    lines = [f"{len(rows)} cases{took}{back}: {len(ok)} ok, {len(rows) - len(ok)} failed"]
    outcomes = collections.Counter(row.get("outcome") or "?" for row in ok)
    if outcomes:
        lines.append(
            "  outcomes: "
            + ", ".join(f"{count} {outcome}" for outcome, count in outcomes.most_common())
        )
    if ok and nominal is not None:
        for key, label, unit, scale in (
            ("peak_joint_speed", "peak joint speed", "rad/s", 1.0),
            ("max_error_to_path", "largest distance from the path", "mm", 1e3),
        ):
            over = [row for row in ok if row[key] > 1.5 * nominal[key]]
            worst = max(row[key] for row in ok)
            lines.append(
                f"  {len(over)} cases exceed 1.5× the nominal {label} "
                f"({nominal[key] * scale:.3g} {unit}); the largest is {worst * scale:.3g} {unit}"
            )
    if ok:
        finals = np.array([row["final_error"] for row in ok]) * 1e3
        lines.append(
            f"  final error (mm): median {np.median(finals):.3f}, 95th percentile "
            f"{np.percentile(finals, 95):.3f}, max {finals.max():.3f}"
        )
        if "final_orientation_error" in ok[0]:
            angles = np.array([row["final_orientation_error"] for row in ok])
            lines.append(
                f"  final orientation error (°): median {np.median(angles):.4f}, 95th "
                f"percentile {np.percentile(angles, 95):.4f}, max {angles.max():.4f}"
            )
        best = min(ok, key=lambda row: row["rms_error_to_path"])
        varied = {k: v for k, v in best.items() if k in variations.grid or k in variations.random}
        lines.append(
            f"  lowest RMS error to the path: {best['rms_error_to_path'] * 1e3:.2f} mm "
            f"at {shown(varied)}"
        )
    failed = [row for row in rows if row["status"] != "ok"]
    if failed:
        lines.append(f"  case {failed[0]['case']} failed: {failed[0]['error']}")
    return lines
