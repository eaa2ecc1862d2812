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
