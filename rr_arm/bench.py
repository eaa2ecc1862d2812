"""``rr-arm bench``: how fast the loop runs, against a scipy loop and a bare C loop.

Every timing is the median of ``repeats`` runs after a warm-up, with min and
max, interleaved with the baseline in the same process so that both see the
same machine. The baselines:

- the scipy loop (rr_arm.scipy_loop at rtol 1e-6): the report's closed loop
  as a scipy user would write it, closed-form kinematics in numpy, scipy's
  Riccati solver (51 ``solve_continuous_are`` calls, most of its time) and
  ``solve_ivp`` (RK45) over each knot interval;
- a bare C loop of the same ODE (classic RK4, 1 ms steps, the gains from
  scipy), compiled here with the system's C compiler when there is one: the
  floor of what any implementation of this loop can cost.

Accuracy is measured against the scipy loop at rtol 1e-10.
"""

import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

from rr_arm import c_loop, caches
from rr_arm.errors import RrArmError
from rr_arm.tables import blas_setting

IMPLEMENTATIONS = ("leaf_system", "compiled")
# What a single timed run makes afresh: the law (its gains). The arm's model
# and nominal joint path are kept per process (rr_arm.design), as the scipy
# loop's closed-form kinematics need no solving.
PER_RUN_CACHES = ("laws",)
# The cost-growth measurements: knot periods over the report's 5 s path
# (51, 501 and 5,001 knots) and the shipped arms.
KNOT_PERIODS = (0.1, 0.01, 0.001)
ARMS = ("report", "planar_3r", "spatial_3r")
# Load, design and simulate from nothing, by joints and task: (label,
# scenario, text merged over it).
_POSITION_ONLY = "arm: {task_coordinates: [x, y, z]}\ntrajectory: {goal_orientation: null}"
JOINT_TASKS = (
    ("2 joints, x y", "report", None),
    ("3 joints, x y", "planar_3r", None),
    ("3 joints, x y z", "spatial_3r", None),
    ("6 joints, x y z", "industrial_6r_pose", _POSITION_ONLY),
    ("6 joints, pose", "industrial_6r_pose", None),
    ("7 joints, x y z", "redundant_7r_pose", _POSITION_ONLY),
    ("7 joints, pose", "redundant_7r_pose", None),
)
# Everything a load and design make, cleared before each timed one.
FROM_NOTHING_CACHES = ("nominal_geometry", "laws")

_COLD_START = (
    "import time; start = time.perf_counter(); import rr_arm; "
    "rr_arm.simulate(rr_arm.load_scenario(name='report')); "
    "print(time.perf_counter() - start)"
)


def _c_loop(scenario):
    """The bare C loop's timing stats, final tip and compiler, or None without a C compiler."""
    run = c_loop.run_c_loop(scenario)
    if run is None:
        return None
    seconds, final_tip, compiler = run
    return {**_stats(seconds), "final_tip": final_tip, "compiler": compiler}


def _stats(samples):
    samples = np.asarray(samples, dtype=float)
    return {
        "median_s": float(np.median(samples)),
        "min_s": float(samples.min()),
        "max_s": float(samples.max()),
        "runs": int(len(samples)),
    }


def _timed(function):
    start = time.perf_counter()
    value = function()
    return time.perf_counter() - start, value


def _with_implementation(scenario, implementation):
    """``scenario`` with ``controller.implementation`` set (null for None)."""
    from rr_arm.scenario import load_scenario

    value = "null" if implementation is None else implementation
    return load_scenario(base=scenario, text=f"controller: {{implementation: {value}}}")


def _simulate_stats(scenario, repeats):
    from rr_arm.run import simulate

    simulate(scenario)
    runs = []
    for _ in range(repeats):
        caches.clear(*PER_RUN_CACHES)
        runs.append(_timed(lambda: simulate(scenario)))
    result = runs[-1][1]
    return {
        **_stats([elapsed for elapsed, _ in runs]),
        "integrator_steps": result.num_steps,
        "derivative_evaluations": result.num_derivative_evaluations,
    }


def _logged_run(scenario):
    """simulate's run with Drake's LogVectorOutput at the log period instead of the recorder.

    Returns the logged tip (one row per sample) and the integrator's steps.
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from rr_arm.closed_loop import AddClosedLoop
    from rr_arm.design import make_design
    from rr_arm.simulation import make_simulator

    config = scenario.simulation
    builder = DiagramBuilder()
    closed_loop = AddClosedLoop(builder, make_design(scenario))
    loggers = {
        name: LogVectorOutput(port, builder, publish_period=config.log_period)
        for name, port in closed_loop.signals.items()
    }
    simulator = make_simulator(builder.Build(), config.simulator)
    simulator.Initialize()
    simulator.AdvanceTo(config.duration)
    context = simulator.get_context()
    logs = {name: logger.FindLog(context).data().T for name, logger in loggers.items()}
    return logs["ee_position"], simulator.get_num_steps_taken()


def _loggers(scenarios, repeats):
    """simulate(report) with its recorder and with Drake's loggers, interleaved."""
    from rr_arm.run import simulate

    measured = {}
    for name, scenario in scenarios.items():
        recorded, logged = simulate(scenario), _logged_run(scenario)
        recorder_runs, logger_runs = [], []
        for _ in range(repeats):
            caches.clear(*PER_RUN_CACHES)
            recorder_runs.append(_timed(lambda scenario=scenario: simulate(scenario))[0])
            caches.clear(*PER_RUN_CACHES)
            logger_runs.append(_timed(lambda scenario=scenario: _logged_run(scenario))[0])
        recorder, loggers = _stats(recorder_runs), _stats(logger_runs)
        measured[name] = {
            "recorder": {**recorder, "integrator_steps": recorded.num_steps},
            "loggers": {**loggers, "integrator_steps": logged[1]},
            "extra_cost": loggers["median_s"] / recorder["median_s"] - 1.0,
            "max_tip_difference_m": float(np.abs(logged[0] - recorded.ee_position).max()),
        }
    return measured


def _monte_carlo(base, *, cases, executor):
    """Seconds per case of a sweep of ``plant_link_lengths`` ±10% on ``executor``."""
    from rr_arm.sweep import UniformRelative, Variations, sweep

    variations = Variations(random={"plant_link_lengths": UniformRelative(0.1)}, samples=cases)
    elapsed, rows = _timed(lambda: sweep(base, variations, executor=executor, seed=0))
    failed = [row for row in rows if row["status"] != "ok"]
    if failed:
        raise RrArmError(f"rr-arm bench: a Monte Carlo case failed: {failed[0]['error']}")
    return elapsed / cases


def _case_breakdown(base, cases=20):
    """Where one Monte Carlo case's time goes: loading, building, simulating (ms medians)."""
    from pydrake.common.yaml import yaml_dump_typed

    from rr_arm.closed_loop import MakeClosedLoop
    from rr_arm.design import make_design
    from rr_arm.sweep import load_case, run_case

    text = yaml_dump_typed(base)
    rng = np.random.default_rng(1)
    overrides = [
        {"plant_link_lengths": (0.5 * (1 + rng.uniform(-0.1, 0.1, 2))).tolist()}
        for _ in range(cases)
    ]
    total = [_timed(lambda case=case: run_case(text, case))[0] for case in overrides]
    load, build = [], []
    for case in overrides:
        elapsed, scenario = _timed(lambda case=case: load_case(text, case))
        load.append(elapsed)
        build.append(
            _timed(lambda scenario=scenario: MakeClosedLoop(make_design(scenario, where="sweep")))[
                0
            ]
        )
    return {
        "case_ms": 1e3 * float(np.median(total)),
        "load_scenario_ms": 1e3 * float(np.median(load)),
        "build_closed_loop_ms": 1e3 * float(np.median(build)),
    }


def _joint_tasks(repeats, scipy_loop):
    """load_scenario + make_design, and simulate, for each of JOINT_TASKS, from nothing.

    Interleaved with the scipy loop of the report; the ratio is load, design
    and simulate together against it.
    """
    from rr_arm.design import make_design
    from rr_arm.scenario import load_scenario
    from rr_arm.simulation import simulate_design

    def design_of(name, text):
        return make_design(load_scenario(name=name, text=text))

    timings = {label: ([], []) for label, _, _ in JOINT_TASKS}
    scipy = []
    for _, name, text in JOINT_TASKS:
        simulate_design(design_of(name, text))  # warm-up
    for _ in range(repeats):
        for label, name, text in JOINT_TASKS:
            caches.clear(*FROM_NOTHING_CACHES)
            elapsed, design = _timed(lambda name=name, text=text: design_of(name, text))
            timings[label][0].append(elapsed)
            timings[label][1].append(_timed(lambda design=design: simulate_design(design))[0])
        scipy.append(_timed(lambda: scipy_loop(rtol=1e-6, atol=1e-6))[0])
    baseline = _stats(scipy)
    rows = {}
    for label, (designs, simulations) in timings.items():
        total = [d + s for d, s in zip(designs, simulations, strict=True)]
        rows[label] = {
            "load_and_design": _stats(designs),
            "simulate": _stats(simulations),
            "ratio_to_scipy_loop": _stats(total)["median_s"] / baseline["median_s"],
        }
    return {"scipy_loop": baseline, "tasks": rows}


# The measurements run_benchmarks reports its progress by, in order.
STAGES = (
    "simulate against the scipy loop",
    "loggers against the recorder",
    "synthesis",
    "Monte Carlo",
    "cost growth",
    "from nothing, by joints and task",
    "cold starts",
)


# The environment variables that set a BLAS's threads when it loads: what
# the fresh processes of the cold starts get.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def run_benchmarks(*, repeats=9, cold_starts=7, quick=False, progress=None, blas_threads=1):
    """Runs every measurement with the BLAS libraries at ``blas_threads``; a JSON-ready dict.

    numpy's and scipy's BLAS (each wheel brings its own OpenBLAS) are held
    at ``blas_threads`` for both sides of every ratio, rr_arm's runs and the
    scipy loop alike: a multi-threaded BLAS spinning on a loaded machine
    takes milliseconds for a 4×4 solve, and the ratios would measure that.
    ``progress`` is called with the name of each of STAGES as it ends, or None.
    """
    try:
        from threadpoolctl import threadpool_info, threadpool_limits
    except ImportError:
        raise RrArmError(
            "rr-arm bench: holding the BLAS threads needs threadpoolctl: "
            "pip install 'rr_arm[bench]'"
        ) from None
    # The limits hold the libraries loaded when they are set: scipy's
    # OpenBLAS, beside numpy's, is loaded first.
    _import_scipy_loop()
    with threadpool_limits(limits=blas_threads, user_api="blas"):
        report = _run_benchmarks(
            repeats=repeats,
            cold_starts=cold_starts,
            quick=quick,
            progress=progress,
            blas_threads=blas_threads,
        )
        report["machine"]["blas"] = {
            "threads": blas_threads,
            "libraries": sorted(
                {
                    f"{info['internal_api']} {info['version']} ({info['num_threads']} threads)"
                    for info in threadpool_info()
                    if info["user_api"] == "blas"
                }
            ),
        }
    return report


def _import_scipy_loop():
    """rr_arm.scipy_loop's run, the baseline, with scipy's modules loaded."""
    try:
        from rr_arm.scipy_loop import run
    except ImportError:
        raise RrArmError(
            "rr-arm bench: the scipy baseline needs scipy: pip install 'rr_arm[bench]'"
        ) from None
    return run


def _run_benchmarks(*, repeats, cold_starts, quick, progress, blas_threads):
    done = progress or (lambda stage: None)
    scipy_loop = _import_scipy_loop()
    from rr_arm.controller import ControllerConfig
    from rr_arm.design import make_design
    from rr_arm.executors import InlineExecutor, default_executor
    from rr_arm.laws import synthesize
    from rr_arm.run import simulate
    from rr_arm.scenario import load_scenario

    if repeats < 1 or cold_starts < 1:
        raise RrArmError("rr-arm bench: --repeats and --cold-starts must be at least 1")
    report = load_scenario(name="report")
    scenarios = {name: _with_implementation(report, name) for name in IMPLEMENTATIONS}
    _, tight_ee, _ = scipy_loop()
    # One warm-up each (imports, caches), then the timed runs interleaved.
    results = {name: simulate(scenario) for name, scenario in scenarios.items()}
    _, baseline_ee, _ = scipy_loop(rtol=1e-6, atol=1e-6)
    timings = {name: [] for name in (*IMPLEMENTATIONS, "scipy")}
    for _ in range(repeats):
        for name, scenario in scenarios.items():
            # A single run designs its gains, as the scipy loop does each time;
            # only sweeps reuse them (see the Monte Carlo below).
            caches.clear(*PER_RUN_CACHES)
            elapsed, results[name] = _timed(lambda scenario=scenario: simulate(scenario))
            timings[name].append(elapsed)
        timings["scipy"].append(_timed(lambda: scipy_loop(rtol=1e-6, atol=1e-6))[0])
    baseline = _stats(timings["scipy"])
    c_loop = _c_loop(report)

    simulate_report = {}
    for name in IMPLEMENTATIONS:
        stats = _stats(timings[name])
        simulate_report[name] = {
            **stats,
            "integrator_steps": results[name].num_steps,
            "derivative_evaluations": results[name].num_derivative_evaluations,
            "max_error_to_tight_solution_m": float(
                np.abs(results[name].ee_position - tight_ee).max()
            ),
            "ratio_to_scipy_loop": stats["median_s"] / baseline["median_s"],
            "ratio_to_c_loop": (stats["median_s"] / c_loop["median_s"]) if c_loop else None,
        }

    done(STAGES[0])
    loggers = _loggers(scenarios, repeats)
    done(STAGES[1])
    design = make_design(report)

    def synthesis(**options):
        def build():
            # The gains, made afresh each time.
            synthesize(
                ControllerConfig(**options),
                path=design.path,
                kinematics=design.kinematics,
                joint_path=design.joint_path,
                knot_period=0.1,
            )

        build()
        return _stats([_timed(build)[0] for _ in range(repeats)])

    finite_horizon = {
        design_model: synthesis(
            design_model=design_model,
            reference="continuous",
            feedforward=True,
            synthesis="finite_horizon",
        )
        for design_model in ("kinematic", "report", "discrete")
    }

    done(STAGES[2])
    cases = 10 if quick else 200
    base = _with_implementation(report, None)
    monte_carlo = {
        "cases": cases,
        "per_case_s_in_process": _monte_carlo(base, cases=cases, executor=InlineExecutor()),
        "per_case_s_one_worker_process": _monte_carlo(
            base, cases=cases, executor=default_executor(1)
        ),
        "breakdown": _case_breakdown(base, cases=5 if quick else 20),
    }
    monte_carlo["ratio_to_scipy_loop"] = monte_carlo["per_case_s_in_process"] / baseline["median_s"]

    done(STAGES[3])
    growth_repeats = 1 if quick else 3
    periods = KNOT_PERIODS[:2] if quick else KNOT_PERIODS
    cost_growth = {
        "knots": {
            str(round(5.0 / period) + 1): {
                name: _simulate_stats(
                    _with_implementation(
                        load_scenario(name="report", text=f"trajectory: {{knot_period: {period}}}"),
                        name,
                    ),
                    growth_repeats,
                )
                for name in IMPLEMENTATIONS
            }
            for period in periods
        },
        "arms": {
            arm: {
                name: _simulate_stats(
                    _with_implementation(load_scenario(name=arm), name), growth_repeats
                )
                for name in IMPLEMENTATIONS
            }
            for arm in ARMS
        },
    }

    done(STAGES[4])
    joint_tasks = _joint_tasks(1 if quick else 3, scipy_loop)
    done(STAGES[5])

    cold = []
    for _ in range(cold_starts):
        completed = subprocess.run(
            [sys.executable, "-c", _COLD_START],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, **dict.fromkeys(BLAS_THREAD_VARIABLES, str(blas_threads))},
        )
        cold.append(float(completed.stdout.strip().splitlines()[-1]))
    done(STAGES[6])

    return {
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        },
        "simulate_report": simulate_report,
        "scipy_loop": {
            **baseline,
            "max_error_to_tight_solution_m": float(np.abs(baseline_ee - tight_ee).max()),
        },
        "c_loop": c_loop,
        "loggers": loggers,
        "synthesis_knot_lqr": synthesis(),
        "synthesis_finite_horizon": finite_horizon,
        "monte_carlo": monte_carlo,
        "cost_growth": cost_growth,
        "joint_tasks": joint_tasks,
        "cold_start_import_to_first_simulate": _stats(cold),
    }


def format_benchmarks(report):
    """The benchmark report as text."""

    def line(label, stats):
        return (
            f"  {label:<44} median {stats['median_s'] * 1e3:8.1f} ms   "
            f"min {stats['min_s'] * 1e3:8.1f}   max {stats['max_s'] * 1e3:8.1f}   "
            f"({stats['runs']} runs)"
        )

    machine = report["machine"]
    lines = [
        f"machine: {machine['cpu_count']} cores, {machine['platform']}, Python {machine['python']}",
        f"BLAS: held at {blas_setting(machine)} for every run, rr_arm's and the scipy loop's",
    ]
    for name, stats in report["simulate_report"].items():
        c_ratio = stats["ratio_to_c_loop"]
        lines += [
            line(f"simulate(report), {name}", stats),
            f"    {stats['integrator_steps']} steps, {stats['derivative_evaluations']} "
            f"derivative evaluations, max error to the rtol 1e-10 solution "
            f"{stats['max_error_to_tight_solution_m']:.2e} m; "
            f"{stats['ratio_to_scipy_loop']:.2f}× the scipy loop"
            + (f", {c_ratio:.1f}× the C loop" if c_ratio else ""),
        ]
    lines += [
        line("scipy loop (RK45, rtol 1e-6)", report["scipy_loop"]),
        f"    max error to the rtol 1e-10 solution "
        f"{report['scipy_loop']['max_error_to_tight_solution_m']:.2e} m",
    ]
    if report["c_loop"]:
        lines.append(line("bare C loop (RK4, 1 ms steps)", report["c_loop"]))
    else:
        lines.append("  bare C loop: no C compiler found")
    for name, stats in report["loggers"].items():
        lines += [
            line(f"simulate(report), {name}, with loggers", stats["loggers"]),
            f"    {stats['extra_cost']:+.0%} over the recorder's run "
            f"({stats['recorder']['median_s'] * 1e3:.1f} ms, interleaved), "
            f"{stats['loggers']['integrator_steps']} steps against "
            f"{stats['recorder']['integrator_steps']}; tips differ by "
            f"{stats['max_tip_difference_m']:.1e} m",
        ]
    lines.append(line("synthesis, knot_lqr (51 LQRs)", report["synthesis_knot_lqr"]))
    for design_model, stats in report["synthesis_finite_horizon"].items():
        lines.append(line(f"synthesis, finite_horizon ({design_model})", stats))
    monte_carlo = report["monte_carlo"]
    breakdown = monte_carlo["breakdown"]
    lines += [
        f"  Monte Carlo, {monte_carlo['cases']} cases on one worker: "
        f"{monte_carlo['per_case_s_in_process'] * 1e3:.1f} ms per case in this process, "
        f"{monte_carlo['ratio_to_scipy_loop']:.2f}× the scipy loop; "
        f"{monte_carlo['per_case_s_one_worker_process'] * 1e3:.1f} ms in one worker "
        f"process, its start-up included",
        f"    per case: {breakdown['case_ms']:.1f} ms, of which loading the scenario "
        f"{breakdown['load_scenario_ms']:.1f} ms and building the diagram "
        f"{breakdown['build_closed_loop_ms']:.1f} ms",
        "  cost growth, median ms per simulate (leaf_system / compiled):",
    ]
    for group, label in (("knots", "knots"), ("arms", "arm")):
        for key, stats in report["cost_growth"][group].items():
            lines.append(
                f"    {label + ' ' + key:<18} "
                + " / ".join(f"{stats[name]['median_s'] * 1e3:8.1f}" for name in IMPLEMENTATIONS)
            )
    joint_tasks = report["joint_tasks"]
    lines.append(
        "  from nothing, median ms: load + design / simulate, and both against the scipy loop "
        f"({joint_tasks['scipy_loop']['median_s'] * 1e3:.1f} ms, interleaved):"
    )
    for label, stats in joint_tasks["tasks"].items():
        lines.append(
            f"    {label:<18} {stats['load_and_design']['median_s'] * 1e3:8.1f} / "
            f"{stats['simulate']['median_s'] * 1e3:7.1f}   {stats['ratio_to_scipy_loop']:5.1f}×"
        )
    lines.append(
        line("cold start: import → first simulate", report["cold_start_import_to_first_simulate"])
    )
    return "\n".join(lines)


def write_json(report, path):
    from rr_arm.files import write_text_atomically

    write_text_atomically(path, json.dumps(report, indent=2) + "\n")
