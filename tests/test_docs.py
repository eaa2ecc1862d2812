"""The README and docs/ say what the code does: their tables are what it produces now.

The tables of docs/ are generated (rr_arm.tables); these tests fail when a
committed table differs from what the code gives, so a table cannot go stale.
"""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rr_arm.compare import compare
from rr_arm.tables import (
    PERFORMANCE_TABLE,
    RESULTS_LABELS,
    RESULTS_NUMBERS,
    RESULTS_TABLE,
    generated_block,
    performance_markdown,
    results_markdown,
)

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"


def _cells(table):
    """The body rows of a Markdown table, as lists of cell strings."""
    lines = [line for line in table.splitlines() if line.startswith("|")]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[2:]]


def test_the_readme_is_a_front_door():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 250
    # The two commands that work on a fresh machine.
    assert "pip install . && rr-arm reproduce" in text
    assert re.search(r"<!-- test-command -->\n```bash\n.*pip install -e '\.\[test\]'.*pytest", text)
    for page in ("docs/design.md", "docs/results.md", "docs/performance.md", "docs/lcm.md"):
        assert f"({page})" in text
        assert (ROOT / page).is_file()


def test_the_readme_links_and_images_exist():
    for page in [README, *DOCS.glob("*.md")]:
        for target in re.findall(r"\]\(([^)#]+)\)", page.read_text(encoding="utf-8")):
            if target.startswith(("http://", "https://")):
                continue
            assert (page.parent / target).exists(), f"{page.name} links to missing {target}"


def test_the_readme_sweep_example_runs_as_a_script(tmp_path):
    text = README.read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.DOTALL)
    (example,) = [block for block in blocks if "sweep(" in block]
    assert 'if __name__ == "__main__":' in example
    script = tmp_path / "sweep_example.py"
    script.write_text(example)
    run = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "60 of 60 cases ran"
    assert len((tmp_path / "sweep.csv").read_text().splitlines()) == 61


@pytest.mark.parametrize("page", [README, DOCS / "design.md"], ids=lambda page: page.name)
def test_the_first_python_example_runs(page, tmp_path, monkeypatch):
    # The example of a run and of its design, as a reader would paste it.
    example = re.findall(r"```python\n(.*?)```", page.read_text(encoding="utf-8"), re.DOTALL)[0]
    assert "simulate(" in example and "make_design(" in example
    monkeypatch.chdir(tmp_path)
    exec(compile(example, str(page), "exec"), {})


def test_the_results_table_is_what_compare_gives():
    committed = _cells(generated_block((DOCS / "results.md").read_text("utf-8"), RESULTS_TABLE))
    now = _cells(results_markdown(compare()))
    assert len(committed) == len(now)
    labels = len(RESULTS_LABELS)
    for old, new in zip(committed, now, strict=True):
        assert old[:labels] == new[:labels]
        for (_, heading, _, decimals), a, b in zip(
            RESULTS_NUMBERS, old[labels:], new[labels:], strict=True
        ):
            # Equal to the printed precision; across machines the last digit
            # may round the other way.
            assert float(a) == pytest.approx(float(b), abs=1.01 * 10.0**-decimals), (
                old[:labels],
                heading,
            )


def test_the_performance_table_is_the_committed_benchmarks():
    report = json.loads((DOCS / "benchmarks.json").read_text("utf-8"))
    committed = generated_block((DOCS / "performance.md").read_text("utf-8"), PERFORMANCE_TABLE)
    assert committed == performance_markdown(report)


def test_the_margins_shown_in_the_results_are_what_the_command_prints(capsys):
    from rr_arm.cli import main

    text = (DOCS / "results.md").read_text("utf-8")
    (shown,) = re.findall(r"```\n\$ rr-arm margins\n(.*?)```", text, re.DOTALL)
    assert main(["margins"]) == 0
    assert capsys.readouterr().out == shown


def test_the_readme_own_arm_example_tracks_the_pose_it_says(tmp_path):
    text = README.read_text()
    block = text.split("<!-- own-arm -->\n```bash\n", 1)[1].split("```", 1)[0]
    scenario = block.split("--scenario-text '", 1)[1].rsplit("'", 1)[0]
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "rr_arm",
            "simulate",
            "--scenario-text",
            scenario,
            "--output",
            str(tmp_path / "run.csv"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    metrics = {}
    for line in result.stdout.splitlines():
        if line.startswith("  "):
            label, value, _ = line.strip().rsplit(None, 2)
            metrics[label] = float(value)
    # "within a micrometre and a thousandth of a degree"
    assert metrics["RMS error to path"] < 1e-3  # mm
    assert metrics["max orientation error"] < 1e-3  # degrees
    # "moves a tool 0.1 m past its flange 0.37 m while turning it 45°"
    from rr_arm.task import TaskSpace

    data = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1)
    task = TaskSpace(("x", "y", "z", "rx", "ry", "rz"))
    start, goal = data[0, 15:22], data[-1, 15:22]
    assert np.linalg.norm(goal[:3] - start[:3]) == pytest.approx(0.37, abs=0.005)
    assert np.degrees(task.angle(goal, start)) == pytest.approx(45.0, abs=0.01)
    header = (tmp_path / "run.csv").read_text().splitlines()[0].split(",")
    assert header[4:8] == ["qw", "qx", "qy", "qz"]


def test_the_readme_delay_bounds_are_what_margins_prints(capsys):
    from rr_arm.cli import main

    assert main(["margins"]) == 0
    table = {
        float(period): (float(path), float(goal))
        for period, path, goal in re.findall(
            r"^\s+([\d.]+)\s+([\d.]+) / ([\d.]+)$", capsys.readouterr().out, re.MULTILINE
        )
    }
    text = " ".join(README.read_text().split())
    match = re.search(
        r"a measurement delay up to ([\d.]+) s along the path and ([\d.]+) s at the held goal "
        r"at 100 Hz \(([\d.]+) and ([\d.]+) s at 10 Hz\)",
        text,
    )
    assert match, "the README's sentence on the delay bounds"
    at_100_hz, at_10_hz = table[0.01], table[0.1]
    assert tuple(float(v) for v in match.groups()) == (*at_100_hz, *at_10_hz)


def test_the_synthesis_times_in_the_results_are_the_committed_benchmarks():
    report = json.loads((DOCS / "benchmarks.json").read_text())
    text = " ".join((DOCS / "results.md").read_text("utf-8").split())
    knot, low, high = re.search(
        r"([\d.]+) ms for the 51 per-knot LQRs, ([\d.]+)–([\d.]+) ms for the finite-horizon",
        text,
    ).groups()
    finite = [stats["median_s"] * 1e3 for stats in report["synthesis_finite_horizon"].values()]
    assert float(knot) == round(report["synthesis_knot_lqr"]["median_s"] * 1e3, 1)
    assert (float(low), float(high)) == (round(min(finite), 1), round(max(finite), 1))


def test_the_readme_lcm_commands_are_commands_rr_arm_takes():
    from rr_arm.cli import make_parser

    text = README.read_text(encoding="utf-8")
    block = text.split("## On a robot")[1].split("```bash\n")[1].split("```")[0]
    lines = [line.split("#")[0].strip().rstrip("&").strip() for line in block.splitlines()]
    commands = [line.split()[1:] for line in lines if line]
    assert [args[0] for args in commands] == ["driver", "control"]
    for args in commands:
        parsed = make_parser().parse_args(args)
        assert parsed.scenario_name == "report_over_lcm"
