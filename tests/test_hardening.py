"""The hardening requirement, class by class: bounded work for every input, one-line
exit-2 errors for every bad input, outputs that never clobber, sweeps that stop at
once and keep their file exact, type errors from the API, and every bound of
rr_arm.limits at its edge.

"""

import argparse
import contextlib
import csv
import dataclasses
import fcntl
import functools
import importlib
import io
import math
import os
import re
import shutil
import signal
import socket
import stat
import subprocess
import sys
import textwrap
import time
import typing
from pathlib import Path

import pytest
from helpers import PROPERTY, assert_no_partial_files, designed, run_cli, start_cli
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import rr_arm.simulation
from rr_arm import (
    AddTvlqrController,
    ControllerConfig,
    RrArmError,
    UniformRelative,
    Variations,
    limits,
    load_scenario,
    simulate,
    sweep,
)
from rr_arm.arm import models_directory
from rr_arm.cli import COMMANDS, main
from rr_arm.executors import InlineExecutor, default_executor
from rr_arm.scenario import Scenario, scenario_names
from rr_arm.sweep import _checksum, check_variations

# The module: ``rr_arm.sweep`` is the function that rr_arm re-exports.
sweep_module = importlib.import_module("rr_arm.sweep")

# Short runs: every simulation in this file is a fraction of a second.
SHORT = "simulation: {duration: 0.5}"
BASE = load_scenario(text=SHORT)


def cli(*args):
    """Runs the command line in this process; returns (status, stdout, stderr lines)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main([str(arg) for arg in args])
    return status, out.getvalue(), err.getvalue().splitlines()


def refused(*args):
    """Runs the command line on a bad input; returns its one stderr line."""
    status, _, err = cli(*args)
    assert status == 2, err
    assert len(err) == 1, err
    assert err[0].startswith("rr-arm: error: "), err
    assert "Traceback" not in err[0] and "usage:" not in err[0]
    return err[0]


def refused_fast(*args, seconds=3.0):
    start = time.perf_counter()
    line = refused(*args)
    assert time.perf_counter() - start < seconds, f"took {time.perf_counter() - start:.1f} s"
    return line


def inline_sweeps(monkeypatch):
    """Makes the command line's sweeps run each case in this process, in order."""
    from rr_arm.commands import sweep as sweep_command

    monkeypatch.setattr(sweep_command, "default_executor", lambda workers=None: InlineExecutor())


def counting_simulations(monkeypatch):
    """Counts the cases that reach simulate_design() (inline sweeps only)."""
    calls = []
    real = sweep_module.simulate_design

    def counted(design):
        calls.append(design.scenario)
        return real(design)

    monkeypatch.setattr(sweep_module, "simulate_design", counted)
    return calls


def read_rows(path):
    """A results file's header and rows, each checked to be whole."""
    with open(path, newline="") as f:
        header, *rows = list(csv.reader(f))
    assert header[-1] == "check"
    for row in rows:
        assert len(row) == len(header), f"torn row {row}"
        assert row[-1] == _checksum(row[:-1]), f"row fails its checksum: {row}"
    return header, rows


# ---------------------------------------------------------------------------
# 1. No input may exhaust memory or time.


def alias_bomb(levels=9):
    """A "billion laughs": each anchor lists the one before nine times, 9**levels values."""
    names = "abcdefghijklmnopqrstuvwxyz"
    lines = [f"{names[0]}: &{names[0]} [{','.join(['lol'] * 9)}]"]
    for previous, name in zip(names[: levels - 1], names[1:levels], strict=True):
        lines.append(f"{name}: &{name} [{','.join([f'*{previous}'] * 9)}]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("where", ["text", "file"])
def test_an_alias_bomb_fails_fast_in_one_short_line(tmp_path, monkeypatch, where):
    bomb = alias_bomb()
    assert len(bomb) < 400 and bomb.count("&") == 9
    if where == "file":
        monkeypatch.chdir(tmp_path)
        Path("bomb.yaml").write_text(bomb)
        args = ["--scenario-file", "bomb.yaml"]
    else:
        args = ["--scenario-text", bomb]
    line = refused_fast("simulate", *args)
    assert len(line) < 160
    assert "YAML aliases" in line and f"at most {limits.MAX_SCENARIO_VALUES}" in line


def test_an_alias_bomb_through_the_api_and_a_real_process():
    start = time.perf_counter()
    with pytest.raises(RrArmError, match=rf"at most {limits.MAX_SCENARIO_VALUES} are allowed"):
        designed(text=alias_bomb())
    assert time.perf_counter() - start < 1
    completed = run_cli("simulate", "--scenario-text", alias_bomb())
    assert completed.returncode == 2
    assert completed.stderr.count("\n") == 1 and len(completed.stderr) < 160


@pytest.mark.parametrize(
    "text, field, bound",
    [
        (
            "trajectory: {duration: 1.0e5}",
            "trajectory.duration",
            f"at most {limits.MAX_PATH_DURATION:g} s",
        ),
        (
            "trajectory: {duration: 1.0e7}",
            "trajectory.duration",
            f"at most {limits.MAX_PATH_DURATION:g} s",
        ),
        (
            "simulation: {duration: 1.0e9}",
            "simulation.log_period",
            f"at most {limits.MAX_SAMPLES:g}",
        ),
        (
            # Few samples, but still 1e10 integrator steps at the least.
            "simulation: {duration: 1.0e9, log_period: 1.0e4}",
            "simulation.duration",
            f"at most {limits.MAX_STEPS:g}",
        ),
        (
            "simulation: {simulator: {use_error_control: false, max_step_size: 1.0e-6}}",
            "simulation.simulator.max_step_size",
            f"at most {limits.MAX_STEPS:g}",
        ),
        (
            "simulation: {simulator: {target_realtime_rate: 1.0e-6}}",
            "simulation.simulator.target_realtime_rate",
            f"at most {limits.MAX_PACED_SECONDS:g} s",
        ),
    ],
)
def test_inputs_that_would_take_too_long_are_refused_at_once(tmp_path, text, field, bound):
    output = tmp_path / "run.csv"
    line = refused_fast("simulate", "--scenario-text", text, "--output", output)
    assert field in line and bound in line
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("source", ["/dev/zero", "big file"])
def test_a_scenario_file_without_end_is_read_only_to_its_bound(tmp_path, source):
    if source == "big file":
        source = tmp_path / "big.yaml"
        source.write_text("# " + "x" * limits.MAX_SCENARIO_BYTES + "\n")
    line = refused_fast("simulate", "--scenario-file", source)
    assert f"scenario file {source}" in line
    assert f"larger than {limits.MAX_SCENARIO_BYTES} bytes" in line


def test_a_fifo_as_the_scenario_file_does_not_hang(tmp_path):
    fifo = tmp_path / "scenario.yaml"
    os.mkfifo(fifo)
    process = start_cli("simulate", "--scenario-file", str(fifo))
    try:
        _, err = process.communicate(timeout=5)
    except subprocess.TimeoutExpired:
        process.kill()
        process.communicate()
        pytest.fail("rr-arm simulate --scenario-file FIFO still waits after 5 s")
    assert process.returncode == 2 and "scenario file" in err


def test_a_finite_horizon_synthesis_cannot_take_minutes():
    text = (
        "{controller: {synthesis: finite_horizon, reference: continuous, "
        "R: [[1.0e-9, 0], [0, 1.0e-9]]}, simulation: {duration: 0.5}}"
    )
    process = start_cli("simulate", "--scenario-text", text)
    try:
        process.communicate(timeout=8)
    except subprocess.TimeoutExpired:
        process.kill()
        process.communicate()
        pytest.fail("rr-arm simulate of a finite-horizon R = 1e-9 I still runs after 8 s")
    assert process.returncode in (0, 2)


def test_sweeps_too_large_for_the_machine_are_refused_naming_the_bound():
    line = refused_fast("sweep", "--samples", "1000000000", "--random", "plant_link_lengths=±10%")
    assert line.startswith("rr-arm: error: --samples: ") and f"[0, {limits.MAX_CASES}]" in line
    keys = [
        "controller.R",
        "controller.Q",
        "simulation.duration",
        "arm.home_bend",
        "trajectory.duration",
    ]
    grid = [f"--grid={key}={','.join(str(1 + i / 1000) for i in range(100))}" for key in keys]
    line = refused_fast("sweep", *grid)
    assert "1e+10 cases" in line and f"at most {limits.MAX_CASES}" in line
    line = refused_fast("sweep", "--workers", "1000", "--grid", "controller.R=1")
    assert line.startswith("rr-arm: error: --workers: ")
    assert f"[1, {limits.max_workers()}]" in line


# ---------------------------------------------------------------------------
# 2. Every bad input: exit 2, one line naming the field, no file.


@pytest.mark.parametrize(
    "text, field",
    [
        (
            "controller: {synthesis: finite_horizon, reference: continuous, "
            "R: [[1.0e-300, 0], [0, 1.0e-300]]}",
            "controller.R",
        ),
        ("trajectory: {duration: 1.0e-60, knot_period: 1.0e-60}", "trajectory.knot_period"),
        ("controller: {R: [[1.0e-300, 0], [0, 1.0e-300]]}", "controller.R"),
        ("controller: {Q: [[1.0e300, 0], [0, 1.0e300]]}", "controller.Q"),
        ("controller: {Qf: [[1.0e300, 0], [0, 1.0e300]]}", "controller.Qf"),
        # Within the weights' bounds, but far apart: the gains close the loop
        # too fast (first) or not at all (second).
        (
            "controller: {Q: [[1.0e12, 0], [0, 1.0e12]], R: [[1.0e-12, 0], [0, 1.0e-12]]}",
            "controller.Q/controller.R",
        ),
        (
            "controller: {Q: [[1.0e-12, 0], [0, 1.0e-12]], R: [[1.0e12, 0], [0, 1.0e12]], "
            "design_model: kinematic}",
            "controller.Q/controller.R",
        ),
        ("arm: {link_lengths: [1.0e300, 1.0e300]}", "arm.link_lengths[0]"),
        ("plant_link_lengths: [0.5, 1.0e300]", "plant_link_lengths[1]"),
        (
            "controller: {synthesis: finite_horizon, reference: continuous, design_model: "
            "kinematic, Q: [[1.0e-12, 0], [0, 1.0e-12]], R: [[1.0e12, 0], [0, 1.0e12]]}",
            "controller.Q/controller.R",
        ),
        (
            "controller: {synthesis: finite_horizon, reference: continuous, "
            "R: [[1.0e-9, 0], [0, 1.0e-9]]}",
            "finite-horizon synthesis allows at most",
        ),
        ("trajectory: {goal: [1.0e300, 1.0e300]}", "trajectory.goal[0]"),
        ("trajectory: {waypoints: [[1.0e300, 0], [0, 1.0e300]]}", "trajectory.waypoints[0][0]"),
        (
            "simulation: {duration: 1.0, simulator: {accuracy: 1.0e-300}}",
            "simulation.simulator.accuracy",
        ),
    ],
)
def test_bad_scenarios_are_one_line_naming_the_field(tmp_path, text, field):
    output = tmp_path / "run.csv"
    line = refused_fast("simulate", "--scenario-text", text, "--output", output)
    assert field in line
    assert not list(tmp_path.iterdir())


def test_a_scenario_file_that_is_not_utf8_is_refused(tmp_path):
    scenario = tmp_path / "latin1.yaml"
    scenario.write_bytes("simulation: {duration: 0.5}\n# café\n".encode("latin-1"))
    line = refused("simulate", "--scenario-file", scenario)
    assert f"scenario file {scenario}: is not UTF-8 text" in line


@pytest.mark.parametrize(
    "args, match",
    [
        (["--grid", "controller.R=a,b"], "sweep grid controller.R = 'a': controller.R: must be"),
        (["--grid", "trajectory.duration=fast,slow"], "trajectory.duration: must be a number"),
        (["--grid", "controller.R=1,]"], "--grid controller.R: cannot read the values"),
        (["--grid", "controller.R="], "--grid: expected KEY=V1,V2"),
        (["--grid", "=1,2"], "--grid: expected KEY=V1,V2"),
        (["--random", "controller.R=U(2,1)", "--samples", "2"], "--random controller.R: U(low,"),
        (["--random", "controller.R=U(1,1)", "--samples", "2"], "needs low < high"),
        (["--random", "plant_link_lengths=U(a,b)", "--samples", "2"], "--random: expected"),
        (["--random", "plant_link_lengths=±x%", "--samples", "2"], "--random: expected"),
        (
            ["--random", "plant_link_lengths=±100%", "--samples", "2"],
            "sweep random plant_link_lengths: the fraction of ±P% must lie in [0, 1)",
        ),
        (["--seed", "-1", "--grid", "controller.R=1"], "--seed: must be a whole number ≥ 0"),
        (
            ["--random", "controller.design_model=±10%", "--samples", "2"],
            "sweep random controller.design_model: varies numbers only",
        ),
        (
            ["--random", "arm.model=U(0,1)", "--samples", "2"],
            "sweep random arm.model: varies numbers only",
        ),
        (["--samples", "-1"], f"--samples: must lie in [0, {limits.MAX_CASES}]"),
    ],
)
def test_bad_sweep_values_are_one_line_naming_the_flag_or_key(tmp_path, args, match):
    output = tmp_path / "sweep.csv"
    line = refused_fast("sweep", "--scenario-text", SHORT, *args, "--output", output)
    assert match in line
    assert not output.exists()


@pytest.mark.parametrize(
    "address",
    [
        "nonsense",
        "tcp://",
        "tcp://:8786",
        "tcp://host:port",
        "tcp://localhost",
        "tcp://127.0.0.1:99999",
        "tcp://a..b:8786",
        "inproc://x",
        "ucx://127.0.0.1:8786",
        "http://localhost:8786",
    ],
)
def test_a_malformed_scheduler_address_is_refused_without_connecting(address):
    line = refused_fast("sweep", "--scheduler", address, "--grid", "controller.R=1", seconds=2)
    assert line.startswith("rr-arm: error: --scheduler: must be an address like tcp://host:8786")


def test_an_unreachable_scheduler_fails_within_its_timeout():
    pytest.importorskip("dask.distributed")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # Nothing listens there now.
    line = refused_fast(
        "sweep",
        "--scheduler",
        f"tcp://127.0.0.1:{port}",
        "--grid",
        "controller.R=1",
        seconds=limits.SCHEDULER_TIMEOUT + 3,
    )
    assert f"--scheduler: cannot reach tcp://127.0.0.1:{port}" in line
    assert f"within {limits.SCHEDULER_TIMEOUT:g} s" in line


@pytest.fixture
def read_only_dir(tmp_path):
    """A folder in which no file can be made, even by root (chattr +i)."""
    folder = tmp_path / "read_only"
    folder.mkdir()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        undo = functools.partial(folder.chmod, 0o755)
    else:
        # chmod does not stop root; an immutable folder does.
        if shutil.which("chattr") is None:
            pytest.skip("running as root without chattr: no folder is read-only here")
        if subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode:
            pytest.skip("running as root and chattr +i is refused here")
        undo = functools.partial(subprocess.run, ["chattr", "-i", str(folder)], check=True)
    try:
        try:
            (folder / "probe").touch()
        except OSError:
            pass
        else:
            pytest.skip("this folder stays writable")
        yield folder
    finally:
        undo()


@pytest.mark.parametrize(
    "args, flag",
    [
        (["simulate", "--output", "{dir}/run.csv"], "--output"),
        (["compare", "--output", "{dir}/table.csv"], "--output"),
        (["sweep", "--grid", "controller.R=1", "--output", "{dir}/sweep.csv"], "--output"),
        (["sweep", "--grid", "controller.R=1", "--plot", "{dir}/sweep.png"], "--plot"),
        (["animate", "--output", "{dir}/arm.gif"], "--output"),
        (["animate", "--output", "{dir}/arm.html"], "--output"),
        (["bench", "--quick", "--json", "{dir}/bench.json"], "--json"),
        (["compare", "--markdown", "{dir}/results.md"], "--markdown"),
        (["bench", "--quick", "--markdown", "{dir}/performance.md"], "--markdown"),
        (["diagram", "--output-dir", "{dir}"], "--output-dir"),
        (["reproduce", "--output-dir", "{dir}"], "--output-dir"),
    ],
)
def test_an_output_that_cannot_be_written_is_refused_before_any_work(
    read_only_dir, monkeypatch, args, flag
):
    import rr_arm.animation
    import rr_arm.bench
    from rr_arm.commands import compare, diagram, reproduce, simulate, sweep

    def no_work(*args, **kwargs):
        raise AssertionError("the output should have been refused before this")

    for module, name in [
        (simulate, "simulate"),
        (sweep, "run_plan"),
        (compare, "compare"),
        (rr_arm.bench, "run_benchmarks"),
        (reproduce, "reproduce"),
        (diagram, "write_diagram_drawings"),
        (rr_arm.animation, "write_animation"),
    ]:
        monkeypatch.setattr(module, name, no_work)
    line = refused_fast(*[arg.format(dir=read_only_dir) for arg in args])
    assert line.startswith(f"rr-arm: error: {flag}: {read_only_dir}")
    assert "cannot be written in" in line
    assert not list(read_only_dir.iterdir())


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["bogus"],
        ["simulate", "--nope"],
        ["simulate", "--output"],
        ["simulate", "--scenario"],
        ["sweep", "--samples", "x"],
        ["sweep", "--workers", "2.5"],
        ["animate", "--fps", "fast"],
        ["bench", "--repeats", "1.5"],
        ["reproduce", "--scenario-file", "mine.yaml"],
        ["bench", "--scenario-text", "plant: dynamic"],
    ],
)
def test_argument_errors_are_one_line_without_the_usage(args):
    line = refused(*args)
    assert "(see rr-arm" in line and "--help)" in line


def test_argument_errors_through_a_real_process_are_one_line():
    completed = run_cli("sweep", "--samples", "many")
    assert completed.returncode == 2
    assert completed.stderr.count("\n") == 1 and "usage:" not in completed.stderr
    assert "argument --samples: invalid int value: 'many'" in completed.stderr


@pytest.mark.parametrize(
    "args, match",
    [
        (["animate", "--fps", "0"], "--fps: must lie in [1, 120]"),
        (["animate", "--fps", "121"], "--fps: must lie in [1, 120]"),
        (["animate", "--output", "arm.mp4"], "--output: must end in .gif or .html"),
        (["bench", "--repeats", "0"], "--repeats: must lie in [1, 1000]"),
        (["bench", "--cold-starts", "1001"], "--cold-starts: must lie in [1, 1000]"),
    ],
)
def test_out_of_range_options_are_one_line(args, match):
    assert match in refused_fast(*args)


def test_a_case_that_makes_drake_abort_is_recorded_and_the_cli_sweep_goes_on(tmp_path, monkeypatch):
    inline_sweeps(monkeypatch)
    real = sweep_module.simulate_design

    def aborts_at_r_one_half(design):
        if design.scenario.controller.R[0][0] == 0.5:
            # What a failed assertion inside Drake raises.
            raise SystemExit("Failure at drake/foo.cc:1 in Bar(): condition 'x' failed.")
        return real(design)

    monkeypatch.setattr(sweep_module, "simulate_design", aborts_at_r_one_half)
    results = tmp_path / "sweep.csv"
    status, out, err = cli(
        "sweep", "--scenario-text", SHORT, "--grid", "controller.R=1,0.5,2", "--output", results
    )
    assert status == 0, err
    assert "3 cases" in out and "2 ok, 1 failed" in out
    assert "case 1 failed: internal error: SystemExit: Failure at drake/foo.cc:1" in out
    _, rows = read_rows(results)
    assert sorted((int(row[0]), row[3]) for row in rows) == [(0, "ok"), (1, "failed"), (2, "ok")]


# The shipped 2R's file, copied with one of its link inertias broken.
RR_ARM_URDF = models_directory() / "rr_arm.urdf"
ROD_INERTIA = 'iyy="0.0208333" iyz="0" izz="0.0208333"'


def broken_inertia_arm(tmp_path, inertia):
    model = tmp_path / "arm.urdf"
    model.write_text(RR_ARM_URDF.read_text().replace(ROD_INERTIA, inertia, 1))
    return model


@pytest.mark.parametrize(
    "inertia, cause",
    [
        ('iyy="0.0208333" iyz="0" izz="0.05"', "do not satisfy the triangle inequality"),
        ('iyy="-0.0208333" iyz="0" izz="0.0208333"', "at least one is negative"),
    ],
    ids=["triangle inequality", "negative"],
)
def test_an_invalid_inertia_on_the_dynamic_plant_is_one_line_naming_the_file_and_cause(
    tmp_path, inertia, cause
):
    model = broken_inertia_arm(tmp_path, inertia)
    completed = run_cli(
        "simulate",
        "--scenario-text",
        f"{{arm: {{model: {model}, home: [0.1, 0.1]}}, plant: dynamic}}",
        "--output",
        tmp_path / "run.csv",
    )
    assert completed.returncode == 2, completed.stderr
    (line,) = completed.stderr.splitlines()
    assert line.startswith("rr-arm: error: plant: dynamic needs physically valid inertias")
    assert re.search(rf"{re.escape(str(model))} is not: line \d+: ", line), line
    assert line.endswith(f"{cause}."), line
    assert not (tmp_path / "run.csv").exists()


def test_a_models_warnings_never_come_before_the_line_of_an_error(tmp_path):
    # The file's default home (0, 0) is the stretched singularity: the design
    # is refused after the model has been parsed, with its inertia warnings.
    model = broken_inertia_arm(tmp_path, 'iyy="0.0208333" iyz="0" izz="0.05"')
    completed = run_cli("simulate", "--scenario-text", f"arm: {{model: {model}}}")
    assert completed.returncode == 2, completed.stderr
    (line,) = completed.stderr.splitlines()
    assert line.startswith("rr-arm: error: arm.home: "), line


MILLIMETRE_ARM = (
    "{arm: {link_lengths: [0.002, 0.002], min_singular_value: 4.0e-5}, "
    "trajectory: {goal: [-0.002, 0.0024], duration: 0.5}, simulation: {duration: 1.0}, "
    "plant: %s}"
)


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
def test_millimetre_links_print_no_drake_warnings(plant):
    completed = run_cli("simulate", "--scenario-text", MILLIMETRE_ARM % plant)
    assert completed.returncode == 0, completed.stderr
    assert "final error" in completed.stdout
    assert len(completed.stderr.splitlines()) <= 1
    assert "inertia" not in completed.stderr and "WARNING" not in completed.stderr


def test_millimetre_links_print_no_drake_warnings_from_sweep_workers():
    completed = run_cli(
        "sweep",
        "--scenario-text",
        MILLIMETRE_ARM % "dynamic",
        "--grid",
        "controller.R=1,2",
        "--workers",
        "2",
    )
    assert completed.returncode == 0, completed.stderr
    assert "2 ok, 0 failed" in completed.stdout
    assert "inertia" not in completed.stderr and "WARNING" not in completed.stderr


def test_millimetre_links_print_no_drake_warnings_through_the_api():
    program = textwrap.dedent(
        f"""
        from rr_arm import load_scenario, simulate
        simulate(load_scenario(text={MILLIMETRE_ARM % "dynamic"!r}))
        """
    )
    completed = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, timeout=120
    )
    assert completed.returncode == 0, completed.stderr
    assert "inertia" not in completed.stderr, completed.stderr[:300]


# ---------------------------------------------------------------------------
# 3. Outputs never clobber a device, a pipe or the scenario file.

# Every option of every command that names a file or folder the command
# writes, as the commands declare them: (command, option, a file name it may
# write there, the extra arguments the command needs to get that far). For a
# folder, its first and last file.
NEEDS = {"sweep": ["--grid", "controller.R=1"], "bench": ["--quick"]}
WRITERS = [
    (command.name, output.option, name, NEEDS.get(command.name, []))
    for command in COMMANDS
    for output in command.outputs
    for name in (
        output.names[:: len(output.names) - 1] if output.kind == "folder" else output.names
    )
]


def writer_args(command, option, target, extra, *, folder):
    value = folder if option == "--output-dir" else target
    return [command, *extra, option, value]


def test_every_option_that_names_an_output_is_declared():
    # An option whose value is a file or folder the command writes, by its
    # name, is one of the command's declared Outputs.
    for command in COMMANDS:
        parser = argparse.ArgumentParser()
        command.add_options(parser)
        destinations = set(vars(parser.parse_args([])))
        named = destinations & {
            "output",
            "output_dir",
            "plot",
            "json",
            "markdown",
            "figure",
            "lcm_log",
        }
        assert named == {output.dest for output in command.outputs}, command.name


def make_node(path, kind):
    if kind == "fifo":
        os.mkfifo(path)
        return stat.S_ISFIFO
    try:
        # A copy of /dev/null.
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except PermissionError:
        pytest.skip("cannot make a device node here")
    return stat.S_ISCHR


@pytest.mark.parametrize("kind", ["device", "fifo"])
@pytest.mark.parametrize("command, option, name, extra", WRITERS)
def test_an_output_onto_a_device_or_a_pipe_is_refused(tmp_path, kind, command, option, name, extra):
    node = tmp_path / name
    is_kind = make_node(node, kind)
    args = writer_args(command, option, node, extra, folder=tmp_path)
    line = refused_fast(*args)
    assert line.startswith(f"rr-arm: error: {option}: {node}: exists and is not a regular file")
    assert is_kind(node.stat().st_mode), "still what it was"
    assert [path.name for path in tmp_path.iterdir()] == [name]


@pytest.mark.parametrize("device", ["/dev/null", "/dev/full"])
def test_an_output_onto_a_system_device_is_refused(device):
    if not os.path.exists(device):
        pytest.skip(f"no {device} here")
    line = refused_fast("simulate", "--scenario-text", SHORT, "--output", device)
    assert f"--output: {device}: exists and is not a regular file" in line
    assert stat.S_ISCHR(os.stat(device).st_mode)


SCENARIO_TEXT = "simulation: {duration: 0.5}\n"


@pytest.mark.parametrize("spelling", ["same", "relative", "symlink"])
@pytest.mark.parametrize(
    "command, option, name, extra",
    [writer for writer in WRITERS if writer[0] not in ("bench", "reproduce")],
)
def test_an_output_onto_the_scenario_file_is_refused(
    tmp_path, monkeypatch, spelling, command, option, name, extra
):
    scenario = tmp_path / name
    scenario.write_text(SCENARIO_TEXT)
    target = scenario
    if spelling == "relative":
        monkeypatch.chdir(tmp_path)
        target = Path(name)
    elif spelling == "symlink":
        target = tmp_path / f"link_{name}"
        target.symlink_to(scenario)
    args = writer_args(command, option, target, extra, folder=target.parent)
    line = refused_fast(*args, "--scenario-file", scenario)
    assert line.startswith(f"rr-arm: error: {option}: ") and "is the scenario file" in line
    assert scenario.read_text() == SCENARIO_TEXT


def test_the_mp4_beside_an_animation_does_not_replace_the_scenario_file(tmp_path):
    from rr_arm.animation import ffmpeg_available

    if not ffmpeg_available():
        pytest.skip("no ffmpeg: animate writes no MP4")
    scenario = tmp_path / "arm.mp4"
    scenario.write_text(SCENARIO_TEXT)
    line = refused_fast("animate", "--scenario-file", scenario, "--output", tmp_path / "arm.gif")
    assert "--output (its .mp4): " in line and "is the scenario file" in line
    assert scenario.read_text() == SCENARIO_TEXT


@pytest.mark.parametrize("command", ["bench", "reproduce"])
def test_commands_that_take_no_scenario_file_cannot_overwrite_one(command):
    assert "unrecognized arguments: --scenario-file" in refused(
        command, "--scenario-file", "x.yaml"
    )


def test_sigterm_during_reproduce_exits_143_and_leaves_no_temporary_file(tmp_path):
    process = start_cli("reproduce", "--output-dir", str(tmp_path))
    deadline = time.monotonic() + 120
    while not list(tmp_path.iterdir()) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    if process.returncode == 0:
        pytest.skip("reproduce finished before the signal")
    assert process.returncode == 143
    assert err.strip().splitlines() == ["rr-arm: terminated"]
    assert not [path.name for path in tmp_path.iterdir() if path.name.startswith(".")]
    assert_no_partial_files(tmp_path)


# ---------------------------------------------------------------------------
# 4. Sweeps stop at once, and their file stays exact.

# Three fast cases, then slow ones (a few seconds each) that are running when
# the signal comes.
SLOW_SWEEP = [
    "sweep",
    "--scenario-text",
    "{controller: {implementation: compiled}, trajectory: {duration: 30.0}, "
    "simulation: {duration: 30.0, simulator: {use_error_control: false}}}",
    "--grid",
    "simulation.simulator.max_step_size=0.1,0.09,0.08,1.0e-4,1.1e-4,1.2e-4,1.3e-4",
    "--workers",
    "2",
]


def processes_in_group(group):
    """The live (not zombie) processes of a process group, read from /proc."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            text = (entry / "stat").read_text()
        except OSError:
            continue
        state, _, process_group = text[text.rindex(")") + 2 :].split()[:3]
        if int(process_group) == group and state != "Z":
            found.append(int(entry.name))
    return found


def wait_until(condition, seconds):
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def data_rows(path):
    try:
        return max(len(path.read_text().splitlines()) - 1, 0)
    except FileNotFoundError:
        return 0


@contextlib.contextmanager
def sweep_process(results):
    """A real ``rr-arm sweep`` in a process group of its own, killed whole at the end."""
    process = subprocess.Popen(
        [sys.executable, "-m", "rr_arm", *SLOW_SWEEP, "--output", str(results)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        yield process
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.communicate()


def wait_for_rows(process, results, count):
    assert wait_until(lambda: data_rows(results) >= count or process.poll() is not None, 120)
    assert process.poll() is None, "the sweep ended before the signal"


@pytest.mark.parametrize(
    "signum, whole_group, status, message",
    [
        (signal.SIGINT, False, 130, "rr-arm: interrupted"),
        # Ctrl-C in a terminal signals the whole foreground group.
        (signal.SIGINT, True, 130, "rr-arm: interrupted"),
        (signal.SIGTERM, False, 143, "rr-arm: terminated"),
    ],
)
def test_a_signal_stops_a_running_sweep_at_once_keeping_every_finished_row(
    tmp_path, signum, whole_group, status, message
):
    results = tmp_path / "sweep.csv"
    with sweep_process(results) as process:
        wait_for_rows(process, results, 3)
        assert len(processes_in_group(process.pid)) >= 3, "the sweep and its two workers"
        start = time.monotonic()
        if whole_group:
            os.killpg(process.pid, signum)
        else:
            process.send_signal(signum)
        _, err = process.communicate(timeout=60)
        assert time.monotonic() - start < 3, "it waited for the running cases"
        assert process.returncode == status
        assert err.strip().splitlines()[-1] == message and "Traceback" not in err
        assert wait_until(lambda: not processes_in_group(process.pid), 3), "orphan workers"
    header, rows = read_rows(results)
    assert tuple(header) == sweep_module._columns(["simulation.simulator.max_step_size"])
    assert len(rows) >= 3 and len({row[1] for row in rows}) == len(rows)
    # The three fast cases, and whatever else finished, every one complete.
    assert {0, 1, 2} <= {int(row[0]) for row in rows}
    assert all(row[header.index("status")] == "ok" for row in rows)
    assert [path.name for path in tmp_path.iterdir()] == ["sweep.csv"]


_IGNORED_AT_START = """
import signal
from rr_arm.executors import default_executor

if __name__ == "__main__":
    pool = default_executor(2)
    # Read at once, while the workers are still importing: SIGINT is
    # ignored from their first instruction, not only once their initializer runs.
    for process in pool._processes.values():
        with open(f"/proc/{process.pid}/status") as status:
            (line,) = [line for line in status if line.startswith("SigIgn")]
        print(bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1))))
    print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)
    pool.shutdown()
"""


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads Linux's /proc")
def test_a_worker_ignores_ctrl_c_from_its_start(tmp_path):
    script = tmp_path / "pool.py"
    script.write_text(_IGNORED_AT_START)
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    # Both workers, and the parent's own Ctrl-C handler back in place.
    assert run.stdout.split() == ["True", "True", "True"]
    assert run.stderr == ""


def test_the_workers_die_soon_after_the_sweep_is_killed(tmp_path):
    results = tmp_path / "sweep.csv"
    with sweep_process(results) as process:
        wait_for_rows(process, results, 3)
        workers = [pid for pid in processes_in_group(process.pid) if pid != process.pid]
        assert len(workers) >= 2
        process.kill()
        process.wait(timeout=10)
        assert wait_until(lambda: not processes_in_group(process.pid), 5), "orphan workers"
    read_rows(results)


GRID3 = Variations(grid={"controller.R": [0.5, 1.0, 2.0]})


def run_inline(results):
    ran = []
    rows = sweep(
        BASE,
        GRID3,
        executor=InlineExecutor(),
        results=results,
        progress=lambda row: ran.append(row["case"]),
    )
    return rows, ran


def tear(text, how):
    """The results text damaged as an interrupted or faulty write would leave it.

    Returns the text and the cases whose rows it damaged.
    """
    header, *rows = text.splitlines(keepends=True)
    first, last = rows[0], rows[-1]
    if how == "mid_number":
        # Inside the last metric's digits (the checksum column has no dot).
        return header + "".join(rows[:-1]) + last[: last.rindex(".") + 3], [case_of(last)]
    if how == "in_checksum":
        return header + "".join(rows[:-1]) + last[:-3], [case_of(last)]
    if how == "no_newline":
        return text[:-1], []
    if how == "digit_changed":
        at = first.index(".", first.index(",ok,")) + 1
        digit = "1" if first[at] != "1" else "2"
        return header + first[:at] + digit + first[at + 1 :] + "".join(rows[1:]), [case_of(first)]
    if how == "row_repeated":
        return text + last, []
    raise ValueError(how)


def case_of(row):
    return int(row.split(",")[0])


@pytest.mark.parametrize(
    "how", ["mid_number", "in_checksum", "no_newline", "digit_changed", "row_repeated"]
)
def test_a_torn_or_damaged_row_is_detected_and_only_its_case_runs_again(tmp_path, how):
    results = tmp_path / "sweep.csv"
    first, ran = run_inline(results)
    assert sorted(ran) == [0, 1, 2]
    damaged, damaged_cases = tear(results.read_text(), how)
    results.write_text(damaged)
    again, ran = run_inline(results)
    assert ran == damaged_cases
    assert again == first
    _, rows = read_rows(results)
    assert sorted(int(row[0]) for row in rows) == [0, 1, 2]
    assert results.read_text().endswith("\n")


def test_an_existing_empty_results_file_gets_a_header(tmp_path, monkeypatch):
    inline_sweeps(monkeypatch)
    results = tmp_path / "sweep.csv"
    results.touch()
    status, _, err = cli(
        "sweep", "--scenario-text", SHORT, "--grid", "controller.R=1,2", "--output", results
    )
    assert status == 0, err
    header, rows = read_rows(results)
    assert tuple(header) == sweep_module._columns(["controller.R"])
    assert len(rows) == 2


@pytest.mark.parametrize(
    "content, match",
    [
        ("time,x,y\n0,1,2\n", "its columns are those of another sweep (or of no sweep)"),
        (b"\xff\xfe\x00", "is not a sweep's results CSV"),
    ],
)
def test_a_results_file_of_something_else_is_refused_naming_the_option(
    tmp_path, monkeypatch, content, match
):
    inline_sweeps(monkeypatch)
    results = tmp_path / "sweep.csv"
    if isinstance(content, bytes):
        results.write_bytes(content)
    else:
        results.write_text(content)
    line = refused(
        "sweep", "--scenario-text", SHORT, "--grid", "controller.R=1", "--output", results
    )
    assert line.startswith(f"rr-arm: error: --output: {results}: ") and match in line
    assert results.read_bytes() == (content if isinstance(content, bytes) else content.encode())


def test_a_results_file_locked_by_another_sweep_is_refused(tmp_path, monkeypatch):
    inline_sweeps(monkeypatch)
    calls = counting_simulations(monkeypatch)
    results = tmp_path / "sweep.csv"
    with open(results, "a") as other:
        fcntl.flock(other, fcntl.LOCK_EX)
        line = refused_fast(
            "sweep", "--scenario-text", SHORT, "--grid", "controller.R=1", "--output", results
        )
    assert line == f"rr-arm: error: --output: {results}: another sweep is writing it; " + (
        "wait for it or use another file"
    )
    assert not calls and results.read_text() == ""


def test_two_sweeps_on_one_file_at_once_never_duplicate_a_row(tmp_path):
    results = tmp_path / "sweep.csv"
    with sweep_process(results) as first:
        wait_for_rows(first, results, 1)
        second = run_cli(*SLOW_SWEEP, "--output", str(results))
        assert second.returncode == 2, second.stderr
        assert (
            second.stderr.strip()
            .splitlines()[-1]
            .endswith("another sweep is writing it; wait for it or use another file")
        )
        wait_for_rows(first, results, 3)
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)
        assert first.returncode == 143
    _, rows = read_rows(results)
    ids = [row[1] for row in rows]
    assert len(ids) == len(set(ids)) >= 3


@pytest.mark.parametrize(
    "args, distinct",
    [
        (["--grid", "controller.R=1,1"], 1),
        (["--grid", "controller.R=1,1.0,[[1, 0], [0, 1]]"], 1),
        (["--grid", "simulation.duration=0.4,0.40,4.0e-1"], 1),
        (["--grid", "trajectory.duration=1,1.0"], 1),
        (["--random", "plant_link_lengths=±0%", "--samples", "5"], 1),
        (["--grid", "controller.R=1,2,1", "--random", "arm.home_bend=±0%", "--samples", "3"], 2),
    ],
)
def test_identical_cases_run_once_and_write_one_row(tmp_path, monkeypatch, args, distinct):
    inline_sweeps(monkeypatch)
    calls = counting_simulations(monkeypatch)
    results = tmp_path / "sweep.csv"
    status, out, err = cli("sweep", "--scenario-text", SHORT, *args, "--output", results)
    assert status == 0, err
    assert len(calls) == distinct
    assert out.startswith(f"{distinct} cases")
    _, rows = read_rows(results)
    assert len(rows) == distinct


README_SWEEP = """\
from rr_arm import UniformRelative, Variations, load_scenario, sweep

{guard}
    rows = sweep(
        load_scenario(name="report", text="simulation: {{duration: 0.5}}"),
        Variations(
            grid={{"controller.R": [0.1, 1]}},
            random={{"plant_link_lengths": UniformRelative(0.1)}},
            samples=2,
        ),
        seed=0,
        results="sweep.csv",
    )
    print(len(rows), sorted({{row["status"] for row in rows}}))
"""


def run_script(tmp_path, guard):
    script = tmp_path / "my_sweep.py"
    script.write_text(README_SWEEP.format(guard=guard))
    return subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )


def test_the_readme_sweep_as_a_script_runs_on_a_process_pool(tmp_path):
    completed = run_script(tmp_path, 'if __name__ == "__main__":')
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.strip() == "4 ['ok']"
    _, rows = read_rows(tmp_path / "sweep.csv")
    assert len(rows) == 4


def test_the_readme_sweep_without_the_main_guard_says_what_to_do(tmp_path):
    completed = run_script(tmp_path, "if True:")
    assert completed.returncode != 0
    last = completed.stderr.strip().splitlines()[-1]
    assert last.startswith("rr_arm.errors.RrArmError: sweep: ")
    assert 'if __name__ == "__main__":' in last
    # The workers, which import the script, say so too, not that the file is locked.
    assert "another sweep is writing it" not in completed.stderr


# ---------------------------------------------------------------------------
# 5. The API's type errors.


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: load_scenario(123), "takes 0 positional arguments"),
        (lambda: load_scenario(name=123), "load_scenario: name must be str"),
        (lambda: load_scenario(filename=123), "load_scenario: filename must be str or PathLike"),
        (lambda: load_scenario(text=b"plant: dynamic"), "load_scenario: text must be str"),
        (lambda: load_scenario(base={}), "load_scenario: base must be Scenario"),
        (lambda: simulate(None), "simulate: scenario must be a Scenario"),
        (lambda: simulate({}), "simulate: scenario must be a Scenario"),
        (lambda: simulate("report"), "simulate: scenario must be a Scenario"),
        (lambda: sweep({}, Variations()), "sweep: base_scenario must be a Scenario"),
        (lambda: sweep(BASE, {}), "sweep: variations must be a Variations"),
        (lambda: sweep(BASE, {"controller.R": [1]}), "sweep: variations must be a Variations"),
    ],
)
def test_api_type_errors_are_clear(call, match):
    with pytest.raises(TypeError, match=re.escape(match)):
        call()


@functools.cache
def users_plant():
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from rr_arm.arm import models_directory

    plant = MultibodyPlant(time_step=0.0)
    Parser(plant).AddModels(str(models_directory() / "rr_arm.urdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    return plant


def controller_arguments():
    from pydrake.systems.framework import DiagramBuilder
    from test_composition import quintic_path

    plant = users_plant()
    start = [0.5 * math.cos(0.1) + 0.5 * math.cos(0.2), 0.5 * math.sin(0.1) + 0.5 * math.sin(0.2)]
    return dict(
        builder=DiagramBuilder(),
        plant=plant,
        end_effector_frame=plant.GetFrameByName("ee"),
        task_coordinates=["x", "y"],
        path=quintic_path(start, [-0.5, 0.6], 5.0),
        config=ControllerConfig(),
        knot_period=0.1,
        home=[0.1, 0.1],
    )


@pytest.mark.parametrize(
    "argument, value",
    [
        ("config", {}),
        ("config", None),
        pytest.param("builder", None),
        pytest.param("plant", "my_arm.urdf"),
        pytest.param("end_effector_frame", "ee"),
        pytest.param("path", [[0.0, 0.0]]),
        pytest.param("knot_period", "0.1"),
        pytest.param("home", "home"),
    ],
)
def test_add_tvlqr_controller_type_errors_name_the_argument(argument, value):
    arguments = controller_arguments()
    arguments[argument] = value
    with pytest.raises(TypeError, match=rf"^AddTvlqrController: {argument} must be"):
        AddTvlqrController(**arguments)


def test_the_api_refuses_a_too_large_sweep_before_it_starts():
    check_variations(
        Variations(random={"plant_link_lengths": UniformRelative(0.1)}, samples=limits.MAX_CASES)
    )
    too_many = Variations(
        random={"plant_link_lengths": UniformRelative(0.1)}, samples=limits.MAX_CASES + 1
    )
    with pytest.raises(RrArmError, match=rf"at most {limits.MAX_CASES} are allowed"):
        sweep(BASE, too_many, executor=InlineExecutor())


def test_ctrl_c_in_an_api_sweep_stops_its_own_pool_at_once(tmp_path):
    # The default executor: a process pool that sweep() owns and must end.
    variations = Variations(
        grid={"simulation.simulator.max_step_size": [0.1, 0.09, 1.0e-4, 1.1e-4, 1.2e-4]}
    )
    base = load_scenario(
        text="{trajectory: {duration: 30.0}, "
        "simulation: {duration: 30.0, simulator: {use_error_control: false}}}"
    )
    seen = []

    def interrupt_after_two(row):
        seen.append(time.monotonic())
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(base, variations, results=tmp_path / "sweep.csv", progress=interrupt_after_two)
    # The slow cases take seconds each; the pool must not wait for them.
    assert time.monotonic() - seen[-1] < 2
    assert wait_until(lambda: not pool_workers(), 3), "workers left running"
    _, rows = read_rows(tmp_path / "sweep.csv")
    assert len(rows) == 2


def pool_workers():
    """This process's children that are process-pool workers (spawned, not the tracker)."""
    workers = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            text = (entry / "stat").read_text()
            command = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        state, ppid = text[text.rindex(")") + 2 :].split()[:2]
        if int(ppid) == os.getpid() and state != "Z" and b"spawn_main" in command:
            workers.append(int(entry.name))
    return workers


# ---------------------------------------------------------------------------
# 6. Every bound of rr_arm.limits that a scenario key meets, at its edge.

BOUND_SETTINGS = settings(PROPERTY, max_examples=15)


def number(x):
    """``x`` as YAML reads a float back exactly (a dot and a signed exponent)."""
    return f"{x:.17e}"


def relative(u):
    """A small relative distance from a bound, from 1e-9 to 1e-3."""
    return 10.0 ** (-9.0 + 6.0 * u)


def scaled_arm(key, length):
    """The report's 2R with both links ``length`` m and its goal and margin scaled with them."""
    if key == "plant_link_lengths":
        return f"plant_link_lengths: [{number(length)}, {number(length)}]"
    return (
        f"arm: {{link_lengths: [{number(length)}, {number(length)}], "
        f"min_singular_value: {number(0.02 * length)}}}\n"
        f"trajectory: {{goal: [{number(-length)}, {number(1.2 * length)}]}}"
    )


def weights(Q, R, Qf=None):
    def identity(v):
        return f"[[{number(v)}, 0.0], [0.0, {number(v)}]]"

    text = f"Q: {identity(Q)}, R: {identity(R)}"
    return "controller: {" + text + (f", Qf: {identity(Qf)}" if Qf else "") + "}"


def values_file(count):
    """A file of named scenarios whose values, aliases expanded, number exactly ``count``."""
    # root, report, simulation, duration: 4; c: 1 + 99; pad: 1 + 100 m; tail: 1 + r.
    m, r = divmod(count - 106, 100)
    return (
        "report: {simulation: {duration: 0.5}}\n"
        f"c: &c [{', '.join(['0'] * 99)}]\n"
        f"pad: [{', '.join(['*c'] * m)}]\n"
        f"tail: [{', '.join(['0'] * r)}]\n"
    )


def padded(size):
    """A valid scenario text of exactly ``size`` characters."""
    text = "simulation: {duration: 0.5}\n#"
    return text + "x" * (size - len(text))


@dataclasses.dataclass(frozen=True)
class Bound:
    """A bound of rr_arm.limits that a scenario key meets.

    ``scenario(value)`` is a scenario's text (a file's, ``in_file``) for a
    value of the bounded quantity; ``inside(u)`` and ``outside(u)`` are values
    just inside and just outside the bound for u in [0, 1], u = 0 nearest
    it. The first must load; the second must fail with a message holding
    ``field`` and ``message``.
    """

    limit: str
    field: str
    message: str
    scenario: typing.Callable
    inside: typing.Callable
    outside: typing.Callable
    examples: int = 15
    in_file: bool = False


def below(bound):
    return lambda u: bound * (1 - relative(u))


def above(bound):
    return lambda u: bound * (1 + relative(u))


def counts_up_to(bound, spread=50):
    return lambda u: bound - round(spread * u)


def counts_past(bound, spread=50):
    return lambda u: bound + 1 + round(spread * u)


def path_of(duration):
    return f"trajectory: {{duration: {number(duration)}, knot_period: {number(duration / 1000)}}}"


def knots(count, knot_period=0.0119):
    # 0.0119 s knots keep 10050 of them within MAX_PATH_DURATION.
    return (
        f"trajectory: {{duration: {number(count * knot_period)}, "
        f"knot_period: {number(knot_period)}}}"
    )


def samples(count, log_period=1e-4):
    return (
        f"simulation: {{duration: {number(count * log_period)}, log_period: {number(log_period)}}}"
    )


def simulator(key, value, duration=6.0):
    return f"simulation: {{duration: {number(duration)}, simulator: {{{key}: {number(value)}}}}}"


L = limits
BOUNDS = [
    Bound(
        "MAX_PATH_DURATION",
        "trajectory.duration",
        f"must be at most {L.MAX_PATH_DURATION:g} s",
        path_of,
        below(L.MAX_PATH_DURATION),
        above(L.MAX_PATH_DURATION),
        examples=5,
    ),
    Bound(
        "MAX_KNOTS",
        "trajectory.knot_period",
        f"at most {L.MAX_KNOTS:g} are allowed",
        knots,
        counts_up_to(L.MAX_KNOTS),
        counts_past(L.MAX_KNOTS),
        examples=8,
    ),
    Bound(
        "MIN_KNOT_PERIOD",
        "trajectory.knot_period",
        f"must be at least {L.MIN_KNOT_PERIOD:g} s",
        lambda h: knots(100, knot_period=h),
        above(L.MIN_KNOT_PERIOD),
        below(L.MIN_KNOT_PERIOD),
    ),
    Bound(
        "MAX_SAMPLES",
        "simulation.log_period",
        f"at most {L.MAX_SAMPLES:g} are allowed",
        samples,
        counts_up_to(L.MAX_SAMPLES - 1),
        counts_past(L.MAX_SAMPLES),
    ),
    Bound(
        "MIN_LOG_PERIOD",
        "simulation.log_period",
        f"must be at least {L.MIN_LOG_PERIOD:g} s",
        lambda p: samples(1.0 / p, log_period=p),
        above(L.MIN_LOG_PERIOD),
        below(L.MIN_LOG_PERIOD),
    ),
    Bound(
        "MAX_STEPS",
        "simulation.simulator.max_step_size",
        f"at most {L.MAX_STEPS:g} are allowed",
        lambda step: simulator("max_step_size", step),
        above(6.0 / L.MAX_STEPS),
        below(6.0 / L.MAX_STEPS),
    ),
    Bound(
        "MAX_STEPS",
        "trajectory.knot_period",
        f"at most {L.MAX_STEPS:g} are allowed",
        lambda duration: (
            "trajectory: {knot_period: 0.001}\n"
            + f"simulation: {{duration: {number(duration)}, log_period: 0.01}}"
        ),
        below(L.MAX_STEPS * 1e-3),
        above(L.MAX_STEPS * 1e-3),
    ),
    Bound(
        "MAX_PACED_SECONDS",
        "simulation.simulator.target_realtime_rate",
        f"at most {L.MAX_PACED_SECONDS:g} s are allowed",
        lambda rate: simulator("target_realtime_rate", rate),
        above(6.0 / L.MAX_PACED_SECONDS),
        below(6.0 / L.MAX_PACED_SECONDS),
    ),
    # Q and R scaled together keep the closed loop's rates: only the weights' bound acts.
    Bound(
        "MAX_WEIGHT",
        "controller.Q",
        f"every entry must lie within ±{L.MAX_WEIGHT:g}",
        lambda v: weights(v, min(v, L.MAX_WEIGHT)),
        below(L.MAX_WEIGHT),
        above(L.MAX_WEIGHT),
    ),
    Bound(
        "MAX_WEIGHT",
        "controller.R",
        f"every entry must lie within ±{L.MAX_WEIGHT:g}",
        lambda v: weights(min(v, L.MAX_WEIGHT), v),
        below(L.MAX_WEIGHT),
        above(L.MAX_WEIGHT),
    ),
    Bound(
        "MAX_WEIGHT",
        "controller.Qf",
        f"every entry must lie within ±{L.MAX_WEIGHT:g}",
        lambda v: weights(1.0, 1.0, v),
        below(L.MAX_WEIGHT),
        above(L.MAX_WEIGHT),
    ),
    Bound(
        "MIN_WEIGHT",
        "controller.R",
        f"its smallest eigenvalue must be at least {L.MIN_WEIGHT:g}",
        lambda v: weights(max(v, L.MIN_WEIGHT), v),
        above(L.MIN_WEIGHT),
        below(L.MIN_WEIGHT),
    ),
    *[
        Bound(
            name,
            f"{key}[0]",
            f"must lie in [{L.MIN_LINK_LENGTH:g}, {L.MAX_LINK_LENGTH:g}] m",
            functools.partial(scaled_arm, key),
            inside(getattr(L, name)),
            outside(getattr(L, name)),
            examples=8,
        )
        for key in ("arm.link_lengths", "plant_link_lengths")
        for name, inside, outside in (
            ("MAX_LINK_LENGTH", below, above),
            ("MIN_LINK_LENGTH", above, below),
        )
    ],
    *[
        Bound(
            "MAX_SCENARIO_BYTES",
            source,
            message,
            padded,
            counts_up_to(L.MAX_SCENARIO_BYTES, 1000),
            counts_past(L.MAX_SCENARIO_BYTES, 1000),
            examples=3,
            in_file=source == "scenario file",
        )
        for source, message in (
            ("scenario text", f"at most {L.MAX_SCENARIO_BYTES} are allowed"),
            ("scenario file", f"larger than {L.MAX_SCENARIO_BYTES} bytes"),
        )
    ],
    Bound(
        "MAX_SCENARIO_VALUES",
        "scenario file",
        f"at most {L.MAX_SCENARIO_VALUES} are allowed",
        values_file,
        counts_up_to(L.MAX_SCENARIO_VALUES),
        counts_past(L.MAX_SCENARIO_VALUES),
        in_file=True,
    ),
]
if hasattr(L, "MIN_CONTROL_PERIOD"):
    # Periods that divide the 0.1 s knot period: 0.1 s over a whole count.
    BOUNDS.append(
        Bound(
            "MIN_CONTROL_PERIOD",
            "controller.control_period",
            f"must be at least {L.MIN_CONTROL_PERIOD:g} s",
            lambda count: f"controller: {{control_period: {number(0.1 / count)}}}",
            counts_up_to(round(0.1 / L.MIN_CONTROL_PERIOD), 20),
            counts_past(round(0.1 / L.MIN_CONTROL_PERIOD), 20),
        )
    )
if hasattr(L, "MAX_DELAY_SAMPLES"):
    BOUNDS.append(
        Bound(
            "MAX_DELAY_SAMPLES",
            "sensor.delay",
            f"{L.MAX_DELAY_SAMPLES} are allowed",
            lambda count: (
                "controller: {control_period: 0.001}\n"
                + f"sensor: {{delay: {number(count * 0.001)}}}"
            ),
            counts_up_to(L.MAX_DELAY_SAMPLES, 20),
            counts_past(L.MAX_DELAY_SAMPLES, 20),
        )
    )

BOUNDS.append(
    Bound(
        "MAX_NOISE_STD",
        "sensor.noise_std",
        f"must lie in [0, {L.MAX_NOISE_STD:g}] m",
        lambda sigma: (
            f"controller: {{control_period: 0.01}}\nsensor: {{noise_std: {number(sigma)}}}"
        ),
        below(L.MAX_NOISE_STD),
        above(L.MAX_NOISE_STD),
    )
)
BOUNDS.append(
    Bound(
        "MIN_ACCURACY",
        "simulation.simulator.accuracy",
        f"must lie in [{L.MIN_ACCURACY:g}, 1]",
        lambda accuracy: simulator("accuracy", accuracy),
        above(L.MIN_ACCURACY),
        below(L.MIN_ACCURACY),
    )
)


def load(scenario, *, in_file, folder):
    if not in_file:
        return load_scenario(text=scenario)
    path = folder / "scenario.yaml"
    path.write_text(scenario)
    return load_scenario(filename=path, name="report")


@pytest.mark.parametrize("bound", BOUNDS, ids=lambda bound: f"{bound.limit}-{bound.field}")
def test_each_bound_admits_values_just_inside_and_names_the_field_just_outside(tmp_path, bound):
    @settings(BOUND_SETTINGS, max_examples=bound.examples)
    @given(u=st.floats(0.0, 1.0))
    def holds(u):
        inside = load(bound.scenario(bound.inside(u)), in_file=bound.in_file, folder=tmp_path)
        assert isinstance(inside, Scenario)
        with pytest.raises(RrArmError) as raised:
            load(bound.scenario(bound.outside(u)), in_file=bound.in_file, folder=tmp_path)
        assert bound.field in str(raised.value) and bound.message in str(raised.value)

    holds()


def loads(text):
    try:
        designed(text=text)
    except RrArmError as e:
        return str(e)
    return None


@functools.cache
def rate_edge(kind, design_model):
    """The weight at which the knots' closed-loop rate meets its bound, to 1e-10 in log.

    "max": R = r·I with Q = I (a small r fails); "min": Q = q·I with R = I (a small q fails).
    """

    def text(log_weight):
        weight = 10.0**log_weight
        Q, R = (1.0, weight) if kind == "max" else (weight, 1.0)
        return weights(Q, R)[:-1] + f", design_model: {design_model}}}"

    failing, loading = -14.0, 0.0
    assert loads(text(failing)) and not loads(text(loading))
    while loading - failing > 1e-10:
        middle = (failing + loading) / 2
        failing, loading = (middle, loading) if loads(text(middle)) else (failing, middle)
    return text, loading


@pytest.mark.parametrize(
    "kind, design_model, bound, rate",
    [
        ("max", "report", limits.MAX_CLOSED_LOOP_RATE, r"close the loop at (\S+) /s"),
        ("max", "kinematic", limits.MAX_CLOSED_LOOP_RATE, r"close the loop at (\S+) /s"),
        ("min", "kinematic", limits.MIN_CLOSED_LOOP_RATE, r"closed-loop rate is (\S+) /s"),
        ("min", "discrete", limits.MIN_CLOSED_LOOP_RATE, r"closed-loop rate is (\S+) /s"),
    ],
)
def test_the_closed_loop_rate_bounds_are_where_the_rate_meets_them(kind, design_model, bound, rate):
    text, edge = rate_edge(kind, design_model)

    @settings(BOUND_SETTINGS)
    @given(u=st.floats(0.0, 1.0))
    def holds(u):
        # log10 of the weight, from 1e-9 to 1e-3 decades past the edge.
        step = relative(u)
        assert loads(text(edge + step)) is None
        message = loads(text(edge - step))
        assert message and message.startswith("controller.Q/controller.R: the gains at")
        assert f"{bound:g} /s" in message or f"{bound:g})" in message
        # Just past the edge the rate is the bound's, to the message's 3 digits.
        assert float(re.search(rate, message).group(1)) == pytest.approx(bound, rel=0.01)

    holds()


@pytest.mark.parametrize(
    "text, field",
    [
        ("plant: '{big}'", "plant"),
        ("controller: {{implementation: '{big}'}}", "controller.implementation"),
        ("simulation: {{simulator: {{integration_scheme: '{big}'}}}}", "integration_scheme"),
        ("trajectory: {{goal: [{numbers}]}}", "trajectory.goal"),
        ("controller: {{R: [[{numbers}]]}}", "controller.R"),
        pytest.param(
            # An explicit key: YAML allows an implicit one 1024 characters at most.
            "? '{big}'\n: 1",
            "unknown key",
        ),
        pytest.param(
            "controller: {{design_model: '{big}'}}",
            "controller.design_model",
        ),
        pytest.param(
            "arm: {{model: '{big}.urdf'}}",
            "arm.model",
        ),
        pytest.param(
            "arm: {{base_frame: '{big}'}}",
            "arm.base_frame",
        ),
        pytest.param(
            "arm: {{end_effector_frame: '{big}'}}",
            "arm.end_effector_frame",
        ),
        pytest.param(
            "arm: {{task_coordinates: ['{big}']}}",
            "arm.task_coordinates",
        ),
    ],
)
def test_a_message_shows_a_value_of_any_size_cut_short(text, field):
    @settings(BOUND_SETTINGS, max_examples=5)
    @given(size=st.integers(100, 20_000))
    def holds(size):
        scenario = text.format(big="x" * size, numbers=", ".join(["0.5"] * size))
        with pytest.raises(RrArmError) as raised:
            designed(text=scenario)
        message = str(raised.value)
        assert field in message
        # The field, the rule, and the value cut to MAX_SHOWN_CHARACTERS.
        assert len(message) < 2 * limits.MAX_SHOWN_CHARACTERS + 180, message[:200]

    holds()


def test_a_scenario_name_of_any_size_is_shown_cut_short():
    with pytest.raises(RrArmError) as raised:
        designed(name="x" * 5000)
    # The name cut short, then the names there are.
    names = ", ".join(scenario_names())
    assert len(str(raised.value)) < 2 * limits.MAX_SHOWN_CHARACTERS + len(names) + 60


@pytest.mark.parametrize(
    "text, value",
    [
        ("trajectory: {duration: 120.0001}", 120.0001),
        ("arm: {link_lengths: [100.0001, 100.0]}", 100.0001),
        ("controller: {Q: [[1.000001e+12, 0], [0, 1.0]]}", 1.000001e12),
    ],
)
def test_a_value_just_outside_a_bound_reads_as_outside_it(text, value):
    message = loads(text)
    assert message
    shown = re.search(r"got (\S+?)(,|$| )", message).group(1)
    assert float(shown) == value, message


def test_every_bound_in_limits_is_exercised_here():
    exercised = {bound.limit for bound in BOUNDS} | {
        # Exercised by the tests above, by name.
        "MAX_CLOSED_LOOP_RATE",
        "MIN_CLOSED_LOOP_RATE",
        "MAX_SHOWN_CHARACTERS",
        "MAX_CASES",
        "MAX_WORKERS_PER_CORE",
        "SCHEDULER_TIMEOUT",
        # A goal beyond it cannot be reached, so no value just inside loads;
        # test_bad_scenarios_are_one_line_naming_the_field has one outside.
        "MAX_POINT_COORDINATE",
        # Outside it: R = 1e-9 I with finite_horizon, in the same test.
        "MAX_FINITE_HORIZON_RATE",
        # Sparse files past them, in tests/test_models.py.
        "MAX_MODEL_BYTES",
        "MAX_MESH_BYTES",
        "MAX_MANIFEST_BYTES",
        # Past each, in tests/test_models.py's section on model files from someone else.
        "MAX_PACKAGE_SEARCH_DEPTH",
        "MAX_PACKAGE_SEARCH_ENTRIES",
        "MAX_INCLUDE_DEPTH",
        "MAX_INCLUDES",
        "MAX_XACRO_SECONDS",
        "MAX_XACRO_MEMORY",
        # test_the_driver_runs_at_most_a_day, below.
        "MAX_DRIVER_SECONDS",
    }
    bounds = {
        name
        for name, value in vars(limits).items()
        if name.isupper() and isinstance(value, (int, float))
    }
    assert bounds == exercised


@settings(BOUND_SETTINGS, max_examples=20)
@given(u=st.floats(0.0, 1.0))
def test_the_worker_and_case_bounds_hold_at_their_edges(u):
    workers = limits.max_workers() - round(u * (limits.max_workers() - 1))
    default_executor(workers).shutdown()
    with pytest.raises(
        RrArmError, match=rf"sweep workers: must lie in \[1, {limits.max_workers()}\]"
    ):
        default_executor(limits.max_workers() + 1 + round(100 * u))
    distribution = {"plant_link_lengths": UniformRelative(0.1)}
    check_variations(Variations(random=distribution, samples=limits.MAX_CASES - round(1000 * u)))
    with pytest.raises(RrArmError, match=rf"at most {limits.MAX_CASES} are allowed"):
        check_variations(
            Variations(random=distribution, samples=limits.MAX_CASES + 1 + round(1000 * u))
        )
    grid = {"controller.R": list(range(10)), "controller.Q": list(range(10_000))}
    with pytest.raises(RrArmError, match=rf"at most {limits.MAX_CASES} are allowed"):
        check_variations(Variations(grid={**grid, "arm.home_bend": [0.1, 0.2]}))
    check_variations(Variations(grid=grid))


def _numeric_keys():
    from rr_arm.scenario import _fields_of, _is_config, _is_optional

    def walk(schema, prefix):
        for name, kind in _fields_of(schema).items():
            while _is_optional(kind):
                alternatives = [a for a in typing.get_args(kind) if a is not type(None)]
                if len(alternatives) != 1:
                    break
                (kind,) = alternatives
            if _is_config(kind):
                yield from walk(kind, f"{prefix}{name}.")
            elif kind in (float, list[float], list[list[float]]):
                yield f"{prefix}{name}", kind

    return list(walk(Scenario, ""))


NUMERIC_KEYS = _numeric_keys()
EXTREMES = [".nan", ".inf", "-.inf", "1.0e300", "-1.0e300"]
# Inputs whose failure is a known bug, tested above (trajectory.py's overflow).
KNOWN = {("trajectory.goal", "1.0e300"), ("trajectory.goal", "-1.0e300")}
KNOWN |= {("trajectory.waypoints", "1.0e300"), ("trajectory.waypoints", "-1.0e300")}


def nested(key, value):
    for part in reversed(key.split(".")):
        value = f"{{{part}: {value}}}"
    return value


@settings(BOUND_SETTINGS, max_examples=150)
@given(key=st.sampled_from(NUMERIC_KEYS), extreme=st.sampled_from(EXTREMES), size=st.integers(1, 3))
def test_every_numeric_key_refuses_extremes_naming_itself(key, extreme, size):
    name, kind = key
    assume((name, extreme) not in KNOWN)
    value = extreme
    if kind is not float:
        value = "[" + ", ".join([extreme] * size) + "]"
    if kind == list[list[float]]:
        value = "[" + ", ".join([value] * size) + "]"
    message = loads(nested(name, value))
    # Some keys take any large number (a speed limit, a step size, a pace).
    assert message is None or name in message, message
    if extreme in (".nan", ".inf", "-.inf"):
        assert message and name in message


def test_the_numeric_keys_reach_every_section_of_the_scenario():
    names = {name for name, _ in NUMERIC_KEYS}
    assert {
        "arm.home",
        "arm.link_lengths",
        "plant_link_lengths",
        "initial_joint_offset",
        "dynamics.natural_frequency",
        "trajectory.waypoints",
        "controller.Qf",
        "simulation.simulator.accuracy",
    } <= names


def test_a_finite_horizon_with_weights_far_apart_runs_on_a_symmetric_final_cost():
    # The goal's cost-to-go, of entries ~1e13, is asymmetric by rounding beyond
    # the absolute tolerance of Drake's check; it is made symmetric first.
    result = simulate(
        load_scenario(
            text="controller: {synthesis: finite_horizon, reference: continuous, "
            "Q: [[1.0e-12, 0], [0, 1.0e-12]], R: [[1.0e12, 0], [0, 1.0e12]]}"
        )
    )
    assert result.metrics()["final_error"] < 0.01


@pytest.mark.parametrize(
    "args, flag",
    [
        (["compare", "--output", "{dir}/same.md", "--markdown", "{dir}/same.md"], "--markdown"),
        (
            ["sweep", "--grid", "controller.R=1,2", "--output", "{dir}/s", "--plot", "{dir}/s"],
            "--plot",
        ),
    ],
)
def test_two_outputs_of_one_command_may_not_share_a_file(tmp_path, args, flag):
    (tmp_path / "same.md").write_text("# notes\n")
    line = refused_fast(*[arg.format(dir=tmp_path) for arg in args])
    assert line.startswith(f"rr-arm: error: {flag}: ") and "is also --output" in line
    assert (tmp_path / "same.md").read_text() == "# notes\n"


def test_an_output_may_not_be_the_arms_model_file(tmp_path):
    model = tmp_path / "arm.urdf"
    model.write_text(
        (Path(rr_arm.simulation.__file__).parent / "models" / "rr_arm.urdf").read_text()
    )
    text = f"arm: {{model: {model}, home: [0.1, 0.1]}}"
    line = refused("simulate", "--scenario-text", text, "--output", str(model))
    assert "is the scenario's arm.model" in line
    assert model.read_text().startswith("<?xml") or "<robot" in model.read_text()


def test_an_output_through_a_link_rewrites_its_target_and_keeps_its_mode(tmp_path):
    target = tmp_path / "run.csv"
    target.write_text("old\n")
    target.chmod(0o640)
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    status, _, err = cli(
        "simulate", "--scenario-text", "simulation: {duration: 0.1}", "--output", str(link)
    )
    assert status == 0, err
    assert link.is_symlink() and target.read_text().startswith("time,x,y")
    assert stat.S_IMODE(target.stat().st_mode) == 0o640


def test_a_read_only_output_is_refused(tmp_path):
    output = tmp_path / "run.csv"
    output.write_text("keep\n")
    output.chmod(0o444)
    line = refused_fast("simulate", "--output", str(output))
    assert "is read-only" in line and output.read_text() == "keep\n"


@pytest.mark.parametrize("name", ["planar_3r", "spatial_3r"])
def test_a_home_at_a_singularity_names_arm_home(name):
    line = refused_fast(
        "simulate", "--scenario-name", name, "--scenario-text", "arm: {home: [0, 0, 0]}"
    )
    assert "arm.home: the home pose (0, 0, 0) is too near a singularity" in line


def test_a_plot_in_an_unknown_format_is_refused_before_the_sweep(tmp_path):
    line = refused_fast("sweep", "--grid", "controller.R=1,2", "--plot", str(tmp_path / "plot.txt"))
    assert line.startswith("rr-arm: error: --plot: must end in .png, .svg or .pdf")


@pytest.mark.parametrize(
    "key", ["controller.control_period", "sensor.delay", "trajectory.knot_period"]
)
def test_random_draws_on_whole_multiples_are_refused(key):
    line = refused_fast(
        "sweep", "--scenario-name", "sampled", "--random", f"{key}=±10%", "--samples", "3"
    )
    assert f"sweep random {key}: draws real numbers" in line


def test_a_closed_pipe_ends_the_command_quietly():
    process = subprocess.Popen(
        [sys.executable, "-m", "rr_arm", "margins"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    process.stdout.close()  # the reader goes away before the first line
    _, err = process.communicate(timeout=60)
    assert process.returncode == 141
    assert err == b""


def test_a_quick_bench_does_not_write_the_docs_table(tmp_path):
    page = tmp_path / "performance.md"
    page.write_text(
        (Path(__file__).resolve().parent.parent / "docs" / "performance.md").read_text()
    )
    line = refused_fast("bench", "--quick", "--markdown", str(page))
    assert "--markdown: takes a full run's numbers" in line


def test_a_loop_slower_than_its_design_is_said_so_not_blamed_on_the_hold():
    result = simulate(
        load_scenario(
            text="controller: {control_period: 0.01}\nsensor: {delay: 0.6}\n"
            "simulation: {duration: 12}"
        )
    )
    note = result.convergence_note()
    assert "the loop is slower than its design" in note


def test_the_driver_runs_at_most_a_day(capsys):
    day = limits.MAX_DRIVER_SECONDS
    assert main(["driver", "--duration", repr(day * 1.0001)]) == 2
    err = capsys.readouterr().err
    assert f"--duration: must lie in (0, {day:g}] s" in err
    text = f"faults: {{freeze_at: {day * 1.0001!r}}}"
    assert main(["driver", "--scenario-text", text, "--duration", "1"]) == 2
    assert f"faults.freeze_at: must be null or lie in [0, {day:g}] s" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# 7. A Dask scheduler's address where something accepts and never answers.


@pytest.fixture
def silent_server():
    """A TCP server on 127.0.0.1 that accepts every connection and never answers.

    Yields its port and the connections it accepted.
    """
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.1)
    accepted, stop = [], threading.Event()

    def accept():
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except TimeoutError:
                continue

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield server.getsockname()[1], accepted
    stop.set()
    thread.join()
    for connection in accepted:
        connection.close()
    server.close()


def test_a_scheduler_that_accepts_and_never_answers_is_given_up_on_within_its_timeout(
    silent_server,
):
    pytest.importorskip("dask.distributed")
    port, accepted = silent_server
    start = time.monotonic()
    # A process of its own: the thread left waiting on the handshake ends with it.
    result = run_cli(
        "sweep",
        "--scheduler",
        f"tcp://127.0.0.1:{port}",
        "--grid",
        "controller.R=1",
        "--scenario-text",
        SHORT,
        timeout=60,
    )
    took = time.monotonic() - start
    assert result.returncode == 2, result.stderr
    assert result.stderr.splitlines() == [
        f"rr-arm: error: --scheduler: cannot reach tcp://127.0.0.1:{port} within "
        f"{limits.SCHEDULER_TIMEOUT:g} s: no Dask scheduler answered (TimeoutError)"
    ]
    assert accepted, "the connection was accepted"
    # The timeout, and the process's start-up: its imports and the base scenario's design.
    assert took < limits.SCHEDULER_TIMEOUT + 10, f"took {took:.1f} s"


# ---------------------------------------------------------------------------
# 8. Trusting a xacro model: on the command line only, for the run only.


def test_every_command_that_takes_a_scenario_takes_trust_xacro():
    from rr_arm.cli import make_parser

    parser = make_parser()
    for command in COMMANDS:
        if command.takes_scenario:
            args = parser.parse_args([command.name, "--trust-xacro"])
            assert args.trust_xacro, command.name


def test_trust_xacro_holds_for_the_run_and_no_longer(monkeypatch):
    from rr_arm.model_xacro import TRUST_XACRO_VARIABLE

    monkeypatch.delenv(TRUST_XACRO_VARIABLE, raising=False)
    seen = []
    real = sweep_module.make_design

    def design(*args, **kwargs):
        seen.append(os.environ.get(TRUST_XACRO_VARIABLE))
        return real(*args, **kwargs)

    monkeypatch.setattr(sweep_module, "make_design", design)
    status, _, err = cli(
        "sweep", "--trust-xacro", "--grid", "controller.R=1", "--scenario-text", SHORT
    )
    assert status == 0, err
    assert seen and set(seen) == {"1"}
    assert TRUST_XACRO_VARIABLE not in os.environ
