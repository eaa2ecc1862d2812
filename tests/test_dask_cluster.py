"""`rr-arm sweep --scheduler` against a real Dask cluster: a scheduler and worker processes.

The test starts them on the loopback address and stops them; the CLI owns
its Dask executor, as a user's run does.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import start_cli

pytest.importorskip("distributed")
DASK = Path(sys.executable).parent / "dask"
# Each case about half a second: 5,001 knots.
SLOW = "trajectory: {knot_period: 0.001}"


def _wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _scheduler_address(file):
    """The address in a scheduler file, or None while it is missing or not yet whole."""
    try:
        return json.loads(file.read_text())["address"]
    except (OSError, ValueError, KeyError):
        return None


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and two single-threaded workers on 127.0.0.1; yields (address, workers)."""
    if not DASK.exists():
        pytest.skip("the dask command is not installed")
    file = tmp_path / "scheduler.json"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    common = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    scheduler = subprocess.Popen(
        [
            DASK,
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            file,
        ],
        **common,
    )
    processes = [scheduler]
    try:
        # The scheduler writes its file in place: it may be seen before it is whole.
        _wait_for(lambda: _scheduler_address(file) is not None, 30, "the scheduler")
        address = _scheduler_address(file)
        workers = [
            subprocess.Popen(
                [
                    DASK,
                    "worker",
                    "--scheduler-file",
                    file,
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                **common,
            )
            for _ in range(2)
        ]
        processes += workers

        def both_joined():
            from dask.distributed import Client

            with Client(address, timeout=5) as client:
                return len(client.scheduler_info()["workers"]) == 2

        _wait_for(both_joined, 60, "two workers")
        yield address, workers
    finally:
        for process in reversed(processes):
            process.terminate()
        for process in processes:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def _start_sweep(address, output, cases, *scenario_text):
    """``rr-arm sweep`` of controller.R = 1 … cases on the cluster, its rows to ``output``."""
    grid = "controller.R=" + ",".join(str(r) for r in range(1, cases + 1))
    text = ["--scenario-text", *scenario_text] if scenario_text else []
    return start_cli(
        "sweep", "--scheduler", address, "--grid", grid, *text, "--output", str(output)
    )


def _rows(path):
    with path.open() as f:
        return list(csv.DictReader(f))


def test_a_sweep_on_a_real_cluster_writes_every_row_and_exits_0(cluster, tmp_path):
    address, _ = cluster
    output = tmp_path / "sweep.csv"
    process = _start_sweep(address, output, 4)
    out, err = process.communicate(timeout=120)
    assert process.returncode == 0, err
    rows = _rows(output)
    assert sorted(int(row["case"]) for row in rows) == [0, 1, 2, 3]
    assert all(row["status"] == "ok" for row in rows)


def test_a_worker_killed_mid_sweep_loses_no_row_and_duplicates_none(cluster, tmp_path):
    address, workers = cluster
    output = tmp_path / "sweep.csv"
    process = _start_sweep(address, output, 8, SLOW)
    _wait_for(lambda: output.exists() and len(_rows(output)) >= 1, 120, "a first row")
    workers[0].kill()
    out, err = process.communicate(timeout=300)
    assert process.returncode == 0, err
    rows = _rows(output)
    assert sorted(int(row["case"]) for row in rows) == list(range(8))
    assert all(row["status"] == "ok" for row in rows)


def test_ctrl_c_mid_sweep_on_a_cluster_exits_130_keeping_whole_rows(cluster, tmp_path):
    address, _ = cluster
    output = tmp_path / "sweep.csv"
    process = _start_sweep(address, output, 8, SLOW)
    _wait_for(lambda: output.exists() and len(_rows(output)) >= 1, 120, "a first row")
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "Traceback" not in err
    rows = _rows(output)
    cases = [int(row["case"]) for row in rows]
    assert len(cases) == len(set(cases)) and len(cases) < 8
    # A rerun resumes: it runs only the cases that are missing.
    process = _start_sweep(address, output, 8, SLOW)
    out, err = process.communicate(timeout=300)
    assert process.returncode == 0, err
    assert sorted(int(row["case"]) for row in _rows(output)) == list(range(8))
