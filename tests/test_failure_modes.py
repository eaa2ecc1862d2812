"""Failure modes: a run that cannot go on, refused singular targets, Ctrl-C, and
concurrent writers. None may leave a traceback, a hang or a partial file."""

import csv
import re
import signal
import time

import numpy as np
import pytest
from helpers import assert_no_partial_files, designed, start_cli
from pydrake.systems.framework import LeafSystem

import rr_arm.closed_loop
from rr_arm import RrArmError
from rr_arm.cli import main


def only_line(captured):
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err
    return lines[0]


class _TipThatFailsAfterOneSecond(LeafSystem):
    """A measured tip that is the arm's own, until it reads NaN after 1 s."""

    def __init__(self, *, kinematics):
        super().__init__()
        self._kinematics = kinematics
        self._input = self.DeclareVectorInputPort("joint_positions", kinematics.num_joints)
        self._output = self.DeclareVectorOutputPort(
            "ee_position", kinematics.num_task_coordinates, self._Calc
        )

    def _Calc(self, context, output):
        if context.get_time() > 1.0:
            output.SetFromVector([np.nan, np.nan])
        else:
            output.SetFromVector(self._kinematics.forward(self._input.Eval(context)))


def _add_failing_tip(*, builder, kinematics, name):
    return builder.AddNamedSystem(name, _TipThatFailsAfterOneSecond(kinematics=kinematics))


def test_a_non_finite_signal_stops_the_run_naming_the_time(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(rr_arm.closed_loop, "AddEndEffectorPosition", _add_failing_tip)
    output = tmp_path / "run.csv"
    assert main(["simulate", "--output", str(output)]) == 2
    line = only_line(capsys.readouterr())
    assert line.startswith("rr-arm: error: simulation failed at t = 1.0")
    assert "not finite" in line
    assert not list(tmp_path.iterdir())


def test_an_integrator_below_its_minimum_step_stops_the_run(tmp_path, capsys, monkeypatch):
    # Scenarios whose loop is too stiff for 1 µs steps are refused when loaded
    # (their gains are checked); a minimum step of 50 ms makes RK3 at 1e-6 hit
    # it at once.
    import rr_arm.simulation

    monkeypatch.setattr(rr_arm.simulation, "MINIMUM_STEP_SIZE", 0.05)
    output = tmp_path / "run.csv"
    start = time.perf_counter()
    assert main(["simulate", "--output", str(output)]) == 2
    assert time.perf_counter() - start < 30, "it stops instead of crawling"
    line = only_line(capsys.readouterr())
    assert "simulation failed at t = " in line and "steps below 0.05 s" in line
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "R, match",
    [
        ("1.0e-14", r"controller\.R: its smallest eigenvalue must be at least 1e-12"),
        ("1.0e-11", r"the gains at the first knot close the loop at .* faster than 100000 /s"),
    ],
)
def test_weights_too_stiff_for_the_integrator_are_refused(R, match, capsys):
    text = f"controller: {{R: [[{R}, 0], [0, {R}]]}}"
    assert main(["simulate", "--scenario-text", text]) == 2
    assert re.search(match, only_line(capsys.readouterr()))


@pytest.mark.parametrize(
    "goal",
    [
        # The elbow within δθ of straight: beyond r(δθ) but within L1 + L2.
        [0.999, 0.0],
        [0.0, -0.9995],
        # The elbow within δθ of folded: inside r(π − δθ).
        [0.03, 0.03],
    ],
)
def test_a_goal_near_a_singularity_is_refused_first(goal):
    with pytest.raises(RrArmError, match=r"trajectory\.goal: .* outside the constrained workspace"):
        designed(text=f"trajectory: {{goal: {goal}}}")


def test_an_internal_error_is_one_line_and_exit_1(capsys, monkeypatch):
    from rr_arm.commands import simulate

    def broken(scenario):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(simulate, "simulate", broken)
    assert main(["simulate"]) == 1
    assert only_line(capsys.readouterr()) == "rr-arm: internal error: ZeroDivisionError: a bug"


@pytest.mark.parametrize(
    "args",
    [
        ["reproduce", "--output-dir", "{dir}"],
        ["animate", "--output", "{dir}/arm.gif"],
    ],
)
def test_ctrl_c_leaves_no_partial_files(tmp_path, args):
    process = start_cli(*[arg.format(dir=tmp_path) for arg in args])
    # Interrupt once writing has begun: the first file, or temporary, appears.
    deadline = time.monotonic() + 120
    while not list(tmp_path.iterdir()) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    if process.returncode == 0:
        pytest.skip("the run finished before the interrupt")
    assert process.returncode == 130
    assert "Traceback" not in err and "interrupted" in err
    assert_no_partial_files(tmp_path)


def test_concurrent_runs_on_one_output_never_corrupt_it(tmp_path):
    output = tmp_path / "run.csv"
    runs = [
        start_cli("simulate", "--scenario-name", name, "--output", str(output))
        for name in ("report", "report_low_r", "model_uncertainty")
    ]
    for run in runs:
        run.communicate(timeout=120)
        assert run.returncode == 0
    with output.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == "time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2".split(",")
    assert len(rows) == 602 and all(len(row) == 11 for row in rows)
    assert [path.name for path in tmp_path.iterdir()] == ["run.csv"]


def test_concurrent_reproduce_into_one_folder(tmp_path):
    runs = [start_cli("reproduce", "--output-dir", str(tmp_path)) for _ in range(2)]
    for run in runs:
        run.communicate(timeout=300)
        assert run.returncode == 0
    assert_no_partial_files(tmp_path)
    assert len(list(tmp_path.glob("*.png"))) == 4
