"""``rr-arm bench``: how fast the loop runs, against a scipy closed loop in the same process.

Every measurement is the median of ``repeats`` runs after a warm-up, with min
and max. The baseline is the report's closed loop written as a scipy user
would: closed-form kinematics in numpy, scipy's Riccati solver, and
``solve_ivp`` (RK45, rtol 1e-6) over each knot interval; it runs interleaved
with ours so that both see the same machine. Accuracy is measured against the
same scipy loop at rtol 1e-10.
"""

import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

from rr_arm.errors import RrArmError

_COLD_START = (
    "import time; start = time.perf_counter(); import rr_arm; "
    "rr_arm.simulate(rr_arm.load_scenario(name='report')); "
    "print(time.perf_counter() - start)"
)


def scipy_closed_loop(scenario, *, rtol=1e-6, atol=1e-6):
    """The scenario's closed loop (report reference, report design model) in numpy/scipy.

    Returns:
        (sample times, end-effector positions N×2).
    """
    from scipy.integrate import solve_ivp
    from scipy.linalg import solve_continuous_are

    from rr_arm.arm import rr_home_bend, rr_link_lengths

    (l1, l2), bend = rr_link_lengths(scenario.arm), rr_home_bend(scenario.arm)
    plant_l1, plant_l2 = scenario.plant_link_lengths or (l1, l2)
    h, duration = scenario.trajectory.knot_period, scenario.trajectory.duration
    Q = np.eye(2) if scenario.controller.Q is None else np.array(scenario.controller.Q, float)
    R = np.eye(2) if scenario.controller.R is None else np.array(scenario.controller.R, float)

    def tip(q, a, b):
        return np.array(
            [a * np.cos(q[0]) + b * np.cos(q[0] + q[1]), a * np.sin(q[0]) + b * np.sin(q[0] + q[1])]
        )

    start = tip((bend, bend), l1, l2)
    goal = np.array(scenario.trajectory.goal, float)
    count = round(duration / h)
    tau = np.arange(count + 1) / count
    knots = start + np.outer(10 * tau**3 - 15 * tau**4 + 6 * tau**5, goal - start)
    gains = []
    for x in knots:
        elbow = np.arccos(np.clip((x @ x - l1**2 - l2**2) / (2 * l1 * l2), -1, 1))
        shoulder = np.arctan2(x[1], x[0]) - np.arctan2(l2 * np.sin(elbow), l1 + l2 * np.cos(elbow))
        s1, s12 = np.sin(shoulder), np.sin(shoulder + elbow)
        c1, c12 = np.cos(shoulder), np.cos(shoulder + elbow)
        B = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
        P = solve_continuous_are(np.eye(2), B, Q, R)
        gains.append(np.linalg.solve(R, B.T @ P))

    log_period = scenario.simulation.log_period
    times = np.arange(round(scenario.simulation.duration / log_period) + 1) * log_period
    edges = [k * h for k in range(count)] + [scenario.simulation.duration]
    theta = np.array([bend, bend])
    pieces = []
    for i, (t0, t1) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        K, x_bar = gains[min(i + 1, count)], knots[min(i + 1, count)]
        last = i == len(edges) - 2
        inside = (times >= t0 - 1e-12) & ((times <= t1 + 1e-12) if last else (times < t1 - 1e-12))
        samples = np.clip(times[inside], t0, t1)
        ends_on_sample = len(samples) and samples[-1] == t1
        solution = solve_ivp(
            lambda t, q, K=K, x_bar=x_bar: -K @ (tip(q, plant_l1, plant_l2) - x_bar),
            (t0, t1),
            theta,
            method="RK45",
            rtol=rtol,
            atol=atol,
            t_eval=samples if ends_on_sample else np.append(samples, t1),
        )
        pieces.append(solution.y[:, : len(samples)])
        theta = solution.y[:, -1]
    q = np.hstack(pieces)
    return times, np.column_stack([tip(q, plant_l1, plant_l2)[0], tip(q, plant_l1, plant_l2)[1]])


def _stats(samples):
    samples = np.asarray(samples)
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


def run_benchmarks(*, repeats=7, cold_starts=7):
    """Runs every measurement; returns a JSON-ready dict."""
    try:
        import scipy  # noqa: F401
    except ImportError:
        raise RrArmError(
            "rr-arm bench: the scipy baseline needs scipy: pip install 'rr_arm[bench]'"
        ) from None
    from rr_arm.closed_loop import MakeClosedLoop
    from rr_arm.controller import ControllerConfig, TvlqrController
    from rr_arm.scenario import load_scenario
    from rr_arm.simulation import simulate

    if repeats < 1 or cold_starts < 1:
        raise RrArmError("rr-arm bench: --repeats and --cold-starts must be at least 1")
    scenario = load_scenario(name="report")
    # The baseline closed loop does not need a pre-built scipy pipeline, but
    # both get one warm-up run to load modules and fill caches.
    simulate(scenario)
    scipy_closed_loop(scenario)
    ours, baseline = [], []
    for _ in range(repeats):
        elapsed, result = _timed(lambda: simulate(scenario))
        ours.append(elapsed)
        elapsed, (times, baseline_ee) = _timed(lambda: scipy_closed_loop(scenario))
        baseline.append(elapsed)
    _, tight_ee = scipy_closed_loop(scenario, rtol=1e-10, atol=1e-12)

    closed_loop = MakeClosedLoop(scenario)

    def synthesis(**options):
        def build():
            TvlqrController(
                config=ControllerConfig(**options),
                kinematics=closed_loop.nominal_kinematics,
                path=closed_loop.path,
                joint_path=closed_loop.joint_path,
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

    cold = []
    for _ in range(cold_starts):
        completed = subprocess.run(
            [sys.executable, "-c", _COLD_START], capture_output=True, text=True, check=True
        )
        cold.append(float(completed.stdout.strip().splitlines()[-1]))

    simulate_stats = _stats(ours)
    baseline_stats = _stats(baseline)
    return {
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        },
        "simulate_report": {
            **simulate_stats,
            "integrator_steps": result.num_steps,
            "derivative_evaluations": result.num_derivative_evaluations,
            "max_error_to_tight_solution_m": float(np.abs(result.ee_position - tight_ee).max()),
        },
        "scipy_baseline": {
            **baseline_stats,
            "max_error_to_tight_solution_m": float(np.abs(baseline_ee - tight_ee).max()),
        },
        "ratio_ours_over_baseline": simulate_stats["median_s"] / baseline_stats["median_s"],
        "synthesis_knot_lqr": synthesis(),
        "synthesis_finite_horizon": finite_horizon,
        "cold_start_import_to_first_simulate": _stats(cold),
    }


def format_benchmarks(report):
    """The benchmark report as text."""

    def line(label, stats):
        return (
            f"  {label:<38} median {stats['median_s'] * 1e3:8.1f} ms   "
            f"min {stats['min_s'] * 1e3:8.1f}   max {stats['max_s'] * 1e3:8.1f}   "
            f"({stats['runs']} runs)"
        )

    simulate_report = report["simulate_report"]
    lines = [
        f"machine: {report['machine']['cpu_count']} cores, {report['machine']['platform']}, "
        f"Python {report['machine']['python']}",
        line("simulate(report)", simulate_report),
        f"    {simulate_report['integrator_steps']} integrator steps, "
        f"{simulate_report['derivative_evaluations']} derivative evaluations, "
        f"max error to the rtol 1e-10 solution "
        f"{simulate_report['max_error_to_tight_solution_m']:.2e} m",
        line("scipy solve_ivp baseline (RK45, 1e-6)", report["scipy_baseline"]),
        f"    max error to the rtol 1e-10 solution "
        f"{report['scipy_baseline']['max_error_to_tight_solution_m']:.2e} m",
        f"  ratio ours / baseline: {report['ratio_ours_over_baseline']:.2f}",
        line("synthesis knot_lqr (51 LQRs)", report["synthesis_knot_lqr"]),
    ]
    for design_model, stats in report["synthesis_finite_horizon"].items():
        lines.append(line(f"synthesis finite_horizon ({design_model})", stats))
    lines.append(
        line("cold start: import → first simulate", report["cold_start_import_to_first_simulate"])
    )
    return "\n".join(lines)


def write_json(report, path):
    from rr_arm.files import write_text_atomically

    write_text_atomically(path, json.dumps(report, indent=2) + "\n", field_name="--json")
