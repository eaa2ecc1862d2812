"""The benchmark harness in its quick mode: a smoke run whose output has every field.

Timing targets are not asserted here; they belong to the benchmark's output.
"""

import json
import shutil

import numpy as np

from rr_arm.bench import IMPLEMENTATIONS
from rr_arm.cli import main
from rr_arm.scipy_loop import run

STATS = {"median_s", "min_s", "max_s", "runs"}


def test_quick_bench_reports_every_field(tmp_path, capsys):
    output = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--json", str(output)]) == 0
    report = json.loads(output.read_text())
    assert set(report["simulate_report"]) == set(IMPLEMENTATIONS)
    for entry in report["simulate_report"].values():
        assert STATS | {"integrator_steps", "derivative_evaluations"} <= set(entry)
        assert entry["ratio_to_scipy_loop"] > 0
        # Accuracy is measured, and the loop is far inside the 2e-5 m budget.
        assert entry["max_error_to_tight_solution_m"] < 2e-5
    assert report["scipy_loop"]["max_error_to_tight_solution_m"] < 2e-5
    assert STATS <= set(report["synthesis_knot_lqr"])
    assert set(report["synthesis_finite_horizon"]) == {"kinematic", "report", "discrete"}
    monte_carlo = report["monte_carlo"]
    assert monte_carlo["per_case_s_in_process"] > 0
    assert monte_carlo["per_case_s_one_worker_process"] > 0
    assert {"case_ms", "load_scenario_ms", "build_closed_loop_ms"} <= set(monte_carlo["breakdown"])
    assert set(report["cost_growth"]["knots"]) == {"51", "501"}
    assert set(report["cost_growth"]["arms"]) == {"report", "planar_3r", "spatial_3r"}
    for by_implementation in report["cost_growth"]["arms"].values():
        assert set(by_implementation) == set(IMPLEMENTATIONS)
    assert STATS <= set(report["cold_start_import_to_first_simulate"])
    assert report["machine"]["cpu_count"] >= 1
    # Every BLAS that numpy and scipy loaded ran on one thread, as the report says.
    blas = report["machine"]["blas"]
    assert blas["threads"] == 1 and blas["libraries"]
    assert all(library.endswith("(1 threads)") for library in blas["libraries"])
    if shutil.which("cc") or shutil.which("gcc"):
        # The C loop runs the same closed loop: its tip ends where scipy's does.
        _, ee, _ = run()
        np.testing.assert_allclose(report["c_loop"]["final_tip"], ee[-1], atol=1e-6)
    out = capsys.readouterr().out
    assert "the scipy loop" in out and "Monte Carlo" in out
    assert "BLAS: held at 1 thread(s): openblas" in out


def test_the_blas_threads_are_a_count_in_range(capsys):
    assert main(["bench", "--quick", "--blas-threads", "0"]) == 2
    err = capsys.readouterr().err
    assert err == "rr-arm: error: --blas-threads: must lie in [1, 256], got 0\n"


def test_the_scipy_loop_at_the_bench_tolerance_is_the_same_closed_loop():
    # The bench's baseline (rtol 1e-6) and the tests' expectation (1e-10) are
    # one loop at two tolerances.
    times, loose, held = run(rtol=1e-6, atol=1e-6)
    _, tight, tight_held = run()
    np.testing.assert_allclose(times, 0.01 * np.arange(601), atol=1e-12)
    np.testing.assert_allclose(loose, tight, atol=1e-5)
    np.testing.assert_array_equal(held, tight_held)
