"""The benchmark harness in its quick mode: a smoke run whose output has every field.

Timing targets are not asserted here; they belong to the benchmark's output.
"""

import json

import numpy as np

from rr_arm.bench import scipy_closed_loop
from rr_arm.cli import main
from rr_arm.scenario import load_scenario


def test_quick_bench_reports_every_field(tmp_path, capsys):
    output = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--json", str(output)]) == 0
    report = json.loads(output.read_text())
    stats = {"median_s", "min_s", "max_s", "runs"}
    assert stats <= set(report["simulate_report"])
    assert {"integrator_steps", "derivative_evaluations", "max_error_to_tight_solution_m"} <= set(
        report["simulate_report"]
    )
    assert stats <= set(report["scipy_baseline"])
    assert stats <= set(report["synthesis_knot_lqr"])
    assert set(report["synthesis_finite_horizon"]) == {"kinematic", "report", "discrete"}
    for entry in report["synthesis_finite_horizon"].values():
        assert stats <= set(entry)
    assert stats <= set(report["cold_start_import_to_first_simulate"])
    assert report["ratio_ours_over_baseline"] > 0
    assert report["machine"]["cpu_count"] >= 1
    # Accuracy is measured, and both loops are far inside the 2e-5 m budget.
    assert report["simulate_report"]["max_error_to_tight_solution_m"] < 2e-5
    assert report["scipy_baseline"]["max_error_to_tight_solution_m"] < 2e-5
    assert "ratio ours / baseline" in capsys.readouterr().out


def test_baseline_is_the_same_closed_loop():
    from rr_arm import simulate

    scenario = load_scenario(name="report_low_r")
    times, ee = scipy_closed_loop(scenario, rtol=1e-10, atol=1e-12)
    result = simulate(scenario)
    np.testing.assert_allclose(times, result.time, atol=1e-12)
    np.testing.assert_allclose(ee, result.ee_position, atol=1e-5)
