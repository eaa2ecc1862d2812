import csv

import numpy as np
from helpers import designed

from rr_arm.cli import main
from rr_arm.compare import COLUMNS, COMBINATIONS, compare, simulate_differential_ik
from rr_arm.gains import DESIGN_MODELS
from rr_arm.laws import LAWS


def test_compare_writes_a_table_with_every_row(tmp_path, capsys):
    output = tmp_path / "table.csv"
    status = main(
        ["compare", "--scenario-text", "simulation: {duration: 0.5}", "--output", str(output)]
    )
    assert status == 0
    with open(output) as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == COLUMNS
    expected = 2 * 2 * len(DESIGN_MODELS) * len(COMBINATIONS) + 2
    assert len(rows) == expected
    keys = {
        (r["arm"], r["R"], r["design_model"], r["reference"], r["feedforward"], r["synthesis"])
        for r in rows
    }
    assert len(keys) == expected, "no combination twice"
    assert sum(r["synthesis"] == "drake_differential_ik" for r in rows) == 2
    for row in rows:
        assert row["outcome"] == "converged" or row["outcome"].startswith("not converged: ")
        for column in COLUMNS[COLUMNS.index("outcome") + 1 :]:
            assert np.isfinite(float(row[column]))
    printed = capsys.readouterr().out
    assert "drake_differential_ik" in printed and "finite_horizon" in printed


def test_differential_ik_follows_the_nominal_path_but_not_a_mismatched_arm():
    nominal = simulate_differential_ik(designed(name="report")).metrics()
    mismatched = simulate_differential_ik(designed(name="model_uncertainty")).metrics()
    # One 10 ms step behind the path at up to 0.58 m/s.
    assert nominal["max_error_to_path"] < 0.01
    assert nominal["final_error"] < 1e-6
    # Open loop on the nominal model: the real arm's tip misses the goal.
    assert mismatched["final_error"] > 0.03


def test_the_rows_are_the_controllers_own_combinations():
    assert COMBINATIONS == tuple(LAWS)


def test_compare_runs_on_another_arm():
    rows = compare(designed(name="planar_3r", text="simulation: {duration: 0.6}"))
    # No plant_model: the nominal arm only, for R = I and 0.1 I, and differential IK.
    assert len(rows) == 2 * len(DESIGN_MODELS) * len(COMBINATIONS) + 1
    assert {row["arm"] for row in rows} == {"nominal"}
    assert all(np.isfinite(row["rms_error_to_path"]) for row in rows)
    (diff_ik,) = [row for row in rows if row["synthesis"] == "drake_differential_ik"]
    # Open loop on the nominal arm: within a 10 ms step of the path.
    assert diff_ik["max_error_to_path_after_0.5s"] < 0.01
