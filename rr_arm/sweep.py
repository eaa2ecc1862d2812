"""Parameter sweeps and Monte Carlo studies on any ``concurrent.futures.Executor``.

A sweep is a list of cases, each the base scenario with some dotted keys
overridden (``controller.R``, ``plant_link_lengths`` …). Cases run on an
executor: by default a process pool with one worker per core; a
``dask.distributed`` Client's ``get_executor()`` runs the same call on a
cluster. Each case gives the metrics of ``SimulationResult.metrics()`` and its
parameters, or the error that stopped it.

A sweep is three parts, which this module joins and whose names it hands on:
its plan (rr_arm.sweep_plan: the cases, checked once and identified), its run
(rr_arm.sweep_run: the cases on an executor) and its results file
(rr_arm.sweep_results: rows, checksums, resuming). Here the sweep meets the
design and the simulation: one case is designed and simulated by run_case.
"""

import collections
import contextlib
import multiprocessing

import numpy as np

from rr_arm.design import make_design
from rr_arm.errors import RrArmError
from rr_arm.limits import shown
from rr_arm.results import METRIC_NAMES as METRIC_COLUMNS
from rr_arm.scenario import Scenario, load_scenario
from rr_arm.simulation import simulate_design
from rr_arm.sweep_plan import (
    MATRIX_KEYS,
    WHOLE_MULTIPLES,
    Plan,
    Uniform,
    UniformRelative,
    Variations,
    case_id,
    check_case_values,
    check_variations,
    count_cases,
    expand_cases,
    make_plan,
    matrix_sizes,
    model_digests,
    overrides_text,
)
from rr_arm.sweep_results import (
    append_row,
    locked,
    parse_row,
    read_recorded,
    results_columns,
    row_checksum,
    row_fields,
)
from rr_arm.sweep_run import run_cases

__all__ = [
    "METRIC_COLUMNS",
    "MATRIX_KEYS",
    "WHOLE_MULTIPLES",
    "Plan",
    "Uniform",
    "UniformRelative",
    "Variations",
    "case_id",
    "check_case_values",
    "check_sweep",
    "check_variations",
    "count_cases",
    "expand_cases",
    "load_case",
    "matrix_sizes",
    "model_digests",
    "plan_sweep",
    "run_case",
    "run_plan",
    "summarize",
    "sweep",
]

# The results file's format by the names its tests read it with.
_checksum, _columns = row_checksum, results_columns


def plan_sweep(base_scenario, variations, *, seed=0):
    """The Plan of a sweep: everything sweep() would refuse is refused here, once.

    The variations first (check_variations), then the base scenario's
    design, then the seed, keys, draws and grid values (make_plan).

    Raises:
        TypeError: ``base_scenario`` is not a Scenario, or ``variations``
            not a Variations.
        RrArmError: what the sweep refuses, before any case runs.
    """
    if not isinstance(base_scenario, Scenario):
        raise TypeError(
            f"sweep: base_scenario must be a Scenario (from load_scenario), "
            f"got {type(base_scenario).__name__}"
        )
    check_variations(variations)
    design = make_design(base_scenario, where="sweep")
    return make_plan(base_scenario, variations, seed=seed, design=design)


def check_sweep(base_scenario, variations, *, seed=0):
    """Raises for what sweep() would refuse, without running a case: keys, counts, values.

    Returns:
        The base scenario's Design (rr_arm.design.make_design).
    """
    return plan_sweep(base_scenario, variations, seed=seed).design


_base_scenarios = {}


def load_case(base_text, case):
    """The scenario of one case: the base (parsed once per process) with the case's keys."""
    if base_text not in _base_scenarios:
        if len(_base_scenarios) >= 8:
            _base_scenarios.pop(next(iter(_base_scenarios)))
        _base_scenarios[base_text] = load_scenario(text=base_text)
    return load_scenario(base=_base_scenarios[base_text], text=overrides_text(case))


def run_case(base_text, case):
    """Runs one case (in a worker); returns its row: metrics, or the error that stopped it.

    The case is designed as a sweep's (make_design, where="sweep"): the
    compiled law unless the scenario names an implementation.
    """
    row = {"status": "ok", "error": ""}
    try:
        scenario = load_case(base_text, case)
        design = make_design(scenario, where="sweep")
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


def _refuse_in_a_worker():
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        # A worker importing a script that calls sweep() at its top level
        # would start a sweep of its own (and find the results file locked).
        raise RrArmError(
            "sweep: called while a worker process imports the script; in a script, call "
            'sweep() under `if __name__ == "__main__":`'
        )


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
    # Before the plan, which a worker importing a script would make for nothing.
    _refuse_in_a_worker()
    plan = plan_sweep(base_scenario, variations, seed=seed)
    return run_plan(plan, executor=executor, results=results, progress=progress, started=started)


def run_plan(plan, *, executor=None, results=None, progress=None, started=None):
    """Runs the cases of a Plan (plan_sweep) that ``results`` does not hold yet; returns the table.

    The arguments and the table are sweep()'s.
    """
    _refuse_in_a_worker()
    keys, metrics = plan.keys, plan.metrics
    columns = results_columns(keys, metrics)
    with locked(results) if results else contextlib.nullcontext() as handle:
        recorded = read_recorded(handle, results, columns) if results else {}
        rows = {
            key: parse_row(row, keys, metrics) for key, row in recorded.items() if key in plan.ids
        }
        pending = [
            (number, key, case)
            for number, (key, case) in enumerate(zip(plan.ids, plan.cases, strict=True))
            if key not in rows
        ]
        if started:
            started(len(plan.cases), len(plan.cases) - len(pending))

        def finished(number, key, case, row):
            fields = row_fields({"case": number, "case_id": key, **case, **row}, columns)
            if results:
                append_row(handle, fields)
            rows[key] = parse_row(dict(zip(columns, fields, strict=False)), keys, metrics)
            if progress:
                progress(rows[key])

        run_cases(run_case, plan.base_text, pending, executor=executor, finished=finished)
    return [rows[key] for key in plan.ids]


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
