"""The report's scenarios give the logs they gave before rr_arm took any arm.

``tests/data/before_*.csv.gz`` are the CSVs that ``rr-arm simulate`` wrote for
the shipped 2R scenarios when the arm was a closed-form 2R model and every
log sample stopped the integrator. The generalized code with logs from the
integrator's dense output and steps of up to 0.1 s gives them to 2e-6
(measured: 1.6e-7 m for the tip, 5.4e-7 rad for the joints, 6.1e-7 rad/s for
the commands; the held knots to rounding): RK3's error control at 1e-6 takes
other steps once samples no longer end them. The independent check of those
numbers is tests/test_simulation.py's scipy loop.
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
    # A dynamic run's CSV has its torques after the columns it had.
    torques = [f"tau{i}{suffix}" for suffix in ("_cmd", "") for i in (1, 2)] if text else []
    assert now_header.split(",") == header.split(",") + torques
    now = np.array([row.split(",") for row in now_rows], dtype=float)[:, : len(CSV_COLUMNS)]
    assert now.shape == before.shape
    np.testing.assert_allclose(now, before, rtol=0, atol=2e-6)
    # The held knots (x_ref, y_ref) and the path are the same numbers.
    np.testing.assert_allclose(now[:, 3:7], before[:, 3:7], rtol=0, atol=1e-11)
