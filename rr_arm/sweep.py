"""Parameter sweeps and Monte Carlo studies on any ``concurrent.futures.Executor``.

A sweep is a list of cases, each the base scenario with some dotted keys
overridden (``controller.R``, ``plant_link_lengths`` …). Cases run on an
executor: by default a process pool with one worker per core; a
``dask.distributed`` Client's ``get_executor()`` runs the same call on a
cluster. Each case gives the metrics of ``SimulationResult.metrics()`` and its
parameters, or the error that stopped it.
"""

import concurrent.futures
import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
from pathlib import Path

import numpy as np

from rr_arm.errors import RrArmError
from rr_arm.simulation import METRIC_NAMES as METRIC_COLUMNS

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
    from rr_arm.scenario import check_field

    check_field(key, what="sweep key")
    value = scenario_dict
    for part in key.split("."):
        value = value.get(part) if isinstance(value, dict) else None
    return value


def matrix_sizes(scenario):
    """The size of each of MATRIX_KEYS for the scenario's arm: m for Q and Qf, n for R."""
    from rr_arm.kinematics import make_arm_kinematics

    kinematics = make_arm_kinematics(scenario.arm)
    m, n = kinematics.num_task_coordinates, kinematics.num_joints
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


def expand_cases(base_text, variations, *, seed=0, sizes=None):
    """The sweep's cases, in a fixed order: a list of {dotted key: value}.

    Grid values for Q, R or Qf may be numbers r, meaning r · I of the size
    ``sizes`` gives (see matrix_sizes; 2 each when None). Random draws come
    from ``numpy.random.default_rng(seed)``, in case order, so the same call
    gives the same cases.
    """
    from pydrake.common.yaml import yaml_load

    sizes = sizes or dict.fromkeys(MATRIX_KEYS, 2)
    base = yaml_load(data=base_text)
    for key in list(variations.grid) + list(variations.random):
        _get(base, key)
    if variations.random and variations.samples < 1:
        raise RrArmError("sweep samples: random variations need samples ≥ 1")
    if variations.samples and not variations.random:
        raise RrArmError("sweep samples: given without random variations")
    grid_keys = list(variations.grid)
    grid_values = []
    for key in grid_keys:
        values = list(variations.grid[key])
        if not values:
            raise RrArmError(f"sweep grid {key}: needs at least one value")
        if key in MATRIX_KEYS:
            values = [
                (float(v) * np.eye(sizes[key])).tolist() if np.ndim(v) == 0 else _plain(v)
                for v in values
            ]
        grid_values.append([_plain(v) for v in values])
    rng = np.random.default_rng(seed)
    cases = []
    for combination in itertools.product(*grid_values):
        fixed = dict(zip(grid_keys, combination, strict=True))
        for _ in range(max(variations.samples, 1) if variations.random else 1):
            case = dict(fixed)
            for key, distribution in variations.random.items():
                nominal = np.asarray(_base_value(base, key, case, sizes), dtype=float)
                if isinstance(distribution, UniformRelative):
                    draw = nominal * (
                        1.0 + rng.uniform(-1, 1, nominal.shape) * distribution.fraction
                    )
                elif isinstance(distribution, Uniform):
                    draw = rng.uniform(distribution.low, distribution.high, nominal.shape)
                else:
                    raise RrArmError(f"sweep random {key}: needs UniformRelative or Uniform")
                case[key] = _plain(draw)
            cases.append(case)
    return cases


def _base_value(base, key, case, sizes):
    """The value a random draw varies: the case's, else the base's, with null's meaning."""
    from rr_arm.arm import RR_ARM_HOME_BEND, RR_ARM_LINK_LENGTHS

    if key in case:
        return case[key]
    value = _get(base, key)
    if value is None and key == "plant_link_lengths":
        value = _get(base, "arm.link_lengths")
    if value is not None:
        return value
    defaults = {
        "plant_link_lengths": list(RR_ARM_LINK_LENGTHS),
        "arm.link_lengths": list(RR_ARM_LINK_LENGTHS),
        "arm.home_bend": RR_ARM_HOME_BEND,
        **{k: np.eye(size).tolist() for k, size in sizes.items() if k != "controller.Qf"},
    }
    if key not in defaults:
        raise RrArmError(f"sweep random {key}: the base scenario leaves it null; give a value")
    return defaults[key]


def _overrides_text(case):
    from pydrake.common.yaml import yaml_dump

    nested = {}
    for key, value in case.items():
        target = nested
        *parents, last = key.split(".")
        for part in parents:
            target = target.setdefault(part, {})
        target[last] = value
    return yaml_dump(nested) if nested else None


def case_id(base_text, case):
    """A stable id of a case: what identifies it in a results file."""
    text = base_text + "\n#\n" + json.dumps(case, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


_base_scenarios = {}


def load_case(base_text, case):
    """The scenario of one case: the base (parsed once per process) with the case's keys.

    A controller.implementation left null is compiled here: a sweep runs
    the compiled law unless the scenario names one.
    """
    from rr_arm.scenario import load_scenario

    if base_text not in _base_scenarios:
        if len(_base_scenarios) >= 8:
            _base_scenarios.pop(next(iter(_base_scenarios)))
        _base_scenarios[base_text] = load_scenario(text=base_text)
    scenario = load_scenario(base=_base_scenarios[base_text], text=_overrides_text(case))
    if scenario.controller.implementation is None:
        scenario.controller.implementation = "compiled"
    return scenario


def run_case(base_text, case):
    """Runs one case (in a worker); returns its row: metrics, or the error that stopped it."""
    from rr_arm.simulation import simulate

    row = {"status": "ok", "error": ""}
    try:
        row.update(simulate(load_case(base_text, case)).metrics())
    except RrArmError as e:
        row.update(status="failed", error=str(e))
    except Exception as e:  # a bug, but one case must not stop the sweep
        row.update(status="failed", error=f"internal error: {type(e).__name__}: {e}")
    return row


class InlineExecutor(concurrent.futures.Executor):
    """An Executor that runs each case at once, in the calling process and thread.

    One worker with no process or thread of its own: for debugging a
    sweep, or timing what a case costs.
    """

    def submit(self, function, /, *args, **kwargs):
        future = concurrent.futures.Future()
        try:
            future.set_result(function(*args, **kwargs))
        except BaseException as e:
            future.set_exception(e)
        return future


def default_executor(workers=None):
    """A process pool with one worker per core (``spawn``, which pydrake is safe with)."""
    return concurrent.futures.ProcessPoolExecutor(
        max_workers=workers or os.cpu_count() or 1,
        mp_context=multiprocessing.get_context("spawn"),
    )


def _columns(keys):
    return ("case", "case_id", *keys, "status", "error", *METRIC_COLUMNS)


def _read_recorded(path, columns):
    """Rows already in ``path`` that are complete, by case id; rewrites the file cleanly."""
    from rr_arm.files import write_text_atomically

    path = Path(path)
    if not path.exists():
        return {}
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            return {}
        if tuple(header) != columns:
            raise RrArmError(
                f"sweep results {path}: its columns are those of another sweep; use a new file"
            )
        rows = [row for row in reader if len(row) == len(columns) and row[1]]
    recorded = {}
    for row in rows:
        recorded.setdefault(row[1], dict(zip(columns, row, strict=True)))
    # An interrupted append may have left a partial last line: drop it.
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in recorded.values():
        writer.writerow([row[c] for c in columns])
    write_text_atomically(path, buffer.getvalue(), field_name="sweep results")
    return recorded


def _csv_value(value):
    if isinstance(value, float):
        return f"{value:.12g}"
    if isinstance(value, (list, tuple)):
        return json.dumps(value)
    return str(value)


def _parse(row, keys):
    parsed = dict(row)
    parsed["case"] = int(row["case"])
    for key in keys:
        parsed[key] = json.loads(row[key]) if isinstance(row[key], str) else row[key]
    for metric in METRIC_COLUMNS:
        value = row.get(metric, "")
        parsed[metric] = float(value) if value not in ("", None) else math.nan
    return parsed


def sweep(base_scenario, variations, *, executor=None, seed=0, results=None, progress=None):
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

    Returns:
        A list of dicts, one per case in case order: ``case``, ``case_id``,
        the varied keys, ``status`` (ok or failed), ``error`` and the metrics.
    """
    from pydrake.common.yaml import yaml_dump_typed

    base_text = yaml_dump_typed(base_scenario)
    cases = expand_cases(base_text, variations, seed=seed, sizes=matrix_sizes(base_scenario))
    keys = list(variations.grid) + [k for k in variations.random if k not in variations.grid]
    columns = _columns(keys)
    ids = [case_id(base_text, case) for case in cases]
    recorded = _read_recorded(results, columns) if results else {}
    if results and not Path(results).exists():
        Path(results).write_text(",".join(columns) + "\n")

    rows = {case_id_: _parse(row, keys) for case_id_, row in recorded.items() if case_id_ in ids}
    pending = [(i, ids[i], cases[i]) for i in range(len(cases)) if ids[i] not in rows]
    owned = executor is None
    executor = executor or default_executor()
    try:
        futures = {
            executor.submit(run_case, base_text, case): (index, case_id_, case)
            for index, case_id_, case in pending
        }
        for future in concurrent.futures.as_completed(futures):
            index, case_id_, case = futures[future]
            row = {"case": index, "case_id": case_id_, **case, **future.result()}
            if results:
                with open(results, "a", newline="") as f:
                    csv.writer(f, lineterminator="\n").writerow(
                        [_csv_value(row.get(c, "")) for c in columns]
                    )
            rows[case_id_] = _parse({k: _csv_value(v) for k, v in row.items()}, keys)
            if progress:
                progress(rows[case_id_])
    finally:
        if owned:
            executor.shutdown(cancel_futures=True)
    return [rows[case_id_] for case_id_ in ids]
