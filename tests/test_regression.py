"""The report's scenarios give the logs they gave before rr_arm took any arm.

``tests/data/before_*.csv.gz`` are the CSVs that ``rr-arm simulate`` wrote for
the shipped 2R scenarios when the arm was a closed-form 2R model; the
generalized code must reproduce them (to 1e-9 m). The independent check of
those numbers is tests/test_simulation.py's scipy loop.
"""

import gzip
from pathlib import Path

import numpy as np
import pytest

from rr_arm import CSV_COLUMNS, load_scenario, simulate

DATA = Path(__file__).resolve().parent / "data"
RUNS = {
    "report": ("report", None),
    "report_low_r": ("report_low_r", None),
    "model_uncertainty": ("model_uncertainty", None),
    "waypoints": ("waypoints", None),
    "feedforward": ("feedforward", None),
    "finite_horizon": ("finite_horizon", None),
    "off_path_start": ("off_path_start", None),
    "report_dynamic": ("report", "plant: dynamic"),
}


@pytest.mark.parametrize("run", RUNS)
def test_the_csv_is_what_it_was(run, tmp_path):
    with gzip.open(DATA / f"before_{run}.csv.gz", "rt") as f:
        header, *rows = f.read().splitlines()
    assert header == ",".join(CSV_COLUMNS)
    before = np.array([row.split(",") for row in rows], dtype=float)
    name, text = RUNS[run]
    path = tmp_path / "run.csv"
    simulate(load_scenario(name=name, text=text)).to_csv(path)
    now_header, *now_rows = path.read_text().splitlines()
    assert now_header == header
    now = np.array([row.split(",") for row in now_rows], dtype=float)
    assert now.shape == before.shape
    np.testing.assert_allclose(now, before, rtol=0, atol=1e-9)
