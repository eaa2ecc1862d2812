import csv

import pytest
from helpers import BAD_SCENARIOS, run_cli

from rr_arm.cli import main


def test_help_lists_the_subcommands_and_exit_codes():
    completed = run_cli("--help")
    assert completed.returncode == 0
    assert "simulate" in completed.stdout
    assert "2  bad input" in completed.stdout


def test_simulate_writes_the_csv_and_prints_metrics(tmp_path):
    output = tmp_path / "run.csv"
    completed = run_cli("simulate", "--scenario-name", "report", "--output", str(output))
    assert completed.returncode == 0, completed.stderr
    assert "RMS error to reference" in completed.stdout
    assert "final error" in completed.stdout
    assert "peak joint speed" in completed.stdout
    with open(output) as f:
        rows = list(csv.reader(f))
    assert rows[0] == "time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2".split(",")
    assert len(rows) == 602


def test_scenario_file_and_text(tmp_path, capsys):
    scenario_file = tmp_path / "mine.yaml"
    scenario_file.write_text("fast: {simulation: {duration: 0.5}}\n")
    output = tmp_path / "run.csv"
    status = main(
        [
            "simulate",
            "--scenario-file",
            str(scenario_file),
            "--scenario-name",
            "fast",
            "--scenario-text",
            "simulation: {log_period: 0.05}",
            "--output",
            str(output),
        ]
    )
    assert status == 0
    assert len(output.read_text().splitlines()) == 1 + 11


@pytest.mark.parametrize("text, match", BAD_SCENARIOS)
def test_bad_input_is_one_line_exit_2_and_no_file(tmp_path, capsys, text, match):
    output = tmp_path / "run.csv"
    status = main(["simulate", "--scenario-text", text, "--output", str(output)])
    captured = capsys.readouterr()
    assert status == 2
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("rr-arm: error: ")
    assert "Traceback" not in captured.err
    assert not list(tmp_path.iterdir()), "no output file, not even a temporary one"


@pytest.mark.parametrize(
    "args, match",
    [
        (["--scenario-name", "nope"], "scenario name 'nope': not in"),
        (["--scenario-file", "/no/such.yaml"], "scenario file /no/such.yaml: cannot be read"),
        (
            ["--output", "/no/such/dir/run.csv"],
            "--output: /no/such/dir/run.csv: its directory /no/such/dir does not exist",
        ),
    ],
)
def test_bad_arguments_are_one_line_exit_2(capsys, args, match):
    status = main(["simulate", *args])
    captured = capsys.readouterr()
    assert status == 2
    assert captured.err.startswith("rr-arm: error: ")
    assert match in captured.err
    assert len(captured.err.splitlines()) == 1


def test_bad_input_through_a_real_process_has_no_traceback(tmp_path):
    output = tmp_path / "run.csv"
    completed = run_cli(
        "simulate", "--scenario-text", "trajectory: {goal: [2.0, 0.0]}", "--output", str(output)
    )
    assert completed.returncode == 2
    assert completed.stderr.count("\n") == 1
    assert "trajectory.goal" in completed.stderr and "Traceback" not in completed.stderr
    assert not output.exists()


def _on_a_terminal(rows, columns, *args):
    """Runs ``python -m rr_arm`` on a pseudo-terminal of ``rows``×``columns``; all it wrote."""
    import fcntl
    import os
    import pty
    import struct
    import subprocess
    import sys
    import termios

    main_fd, terminal = pty.openpty()
    fcntl.ioctl(terminal, termios.TIOCSWINSZ, struct.pack("HHHH", rows, columns, 0, 0))
    process = subprocess.Popen(
        [sys.executable, "-m", "rr_arm", *args], stdin=terminal, stdout=terminal, stderr=terminal
    )
    os.close(terminal)
    written = b""
    while True:
        try:
            chunk = os.read(main_fd, 4096)
        except OSError:  # the terminal's other end closed
            break
        if not chunk:
            break
        written += chunk
    os.close(main_fd)
    assert process.wait(timeout=120) == 0, written
    return written.decode()


SMALL_SWEEP = (
    "sweep",
    "--grid",
    "controller.R=1,2,3",
    "--workers",
    "1",
    "--scenario-text",
    "simulation: {duration: 1.0}",
)


def test_progress_on_a_terminal_without_a_size_is_plain_lines(tmp_path):
    # tqdm draws nothing at 0×0; the lines say the start, the total and the end.
    written = _on_a_terminal(0, 0, *SMALL_SWEEP, "--output", str(tmp_path / "sweep.csv"))
    lines = written.replace("\r", "").splitlines()
    assert lines[0] == "sweep: 0 cases [00:00]"
    assert lines[1].startswith("sweep:   0% 0/3 cases")
    assert [line for line in lines if line.startswith("sweep: 100% 3/3 cases")]
    assert "3 cases in" in written


def test_progress_on_a_terminal_with_a_size_is_tqdm_bar(tmp_path):
    written = _on_a_terminal(24, 80, *SMALL_SWEEP, "--output", str(tmp_path / "sweep.csv"))
    # The bar redraws itself in place, with its bar between bars, and is cleared.
    assert "\rsweep:   0%|" in written and "| 0/3 [" in written
    assert "sweep: 0 cases [00:00]" not in written


def test_progress_in_a_log_is_a_line_every_interval_and_a_last_one():
    import io
    import time

    from rr_arm.commands.common import ProgressLines

    log = io.StringIO()
    lines = ProgressLines("bench", "measurement", 6, log, interval=0.05, at_once=False)
    # None at once: a quick command writes nothing to a log.
    assert log.getvalue() == ""
    lines.update()
    deadline = time.monotonic() + 30
    while log.getvalue().count("\n") < 2 and time.monotonic() < deadline:
        time.sleep(0.01)  # one unit that takes long: the lines keep coming
    lines.update()
    lines.close()
    said = log.getvalue().splitlines()
    assert len(said) >= 3
    assert said[0].startswith("bench:  17% 1/6 measurements [")
    assert said[-1].startswith("bench:  33% 2/6 measurements [")


def test_a_quick_command_writes_no_progress_to_a_log(tmp_path):
    completed = run_cli(*SMALL_SWEEP, "--output", str(tmp_path / "sweep.csv"))
    assert completed.returncode == 0
    assert completed.stderr == ""
