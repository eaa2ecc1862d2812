"""The README and docs/ say what the code does: their tables are what it produces now.

The tables of docs/ are generated (rr_arm.tables); these tests fail when a
committed table differs from what the code gives, so a table cannot go stale.
The numbers of their sentences are parsed out of the text and computed again.
"""

import ast
import graphlib
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed

from rr_arm import MakeClosedLoop, load_scenario, make_design, simulate, simulate_design
from rr_arm.compare import compare
from rr_arm.margins import growth_per_sample
from rr_arm.sweep import UniformRelative, Variations, expand_cases, load_case, matrix_sizes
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
PACKAGE = ROOT / "rr_arm"
# The report's law, over a scenario that names another.
REPORTS_LAW = "controller: {design_model: report, reference: knots, feedforward: false}"


def _words(page):
    """A page's text with its line breaks and runs of spaces as single spaces."""
    return " ".join(page.read_text(encoding="utf-8").split())


def _assert_shown(value, shown):
    """``value`` is what the text ``shown`` says, to the digits it shows."""
    decimals = len(shown.partition(".")[2])
    # Half a unit of the last digit, and a little more for another machine's rounding.
    assert value == pytest.approx(float(shown), abs=0.51 * 10.0**-decimals), shown


def _own_arm_scenario_text():
    """The YAML of the README's own-arm example."""
    block = README.read_text().split("<!-- own-arm -->\n```bash\n", 1)[1].split("```", 1)[0]
    return block.split("--scenario-text '", 1)[1].rsplit("'", 1)[0]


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
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "rr_arm",
            "simulate",
            "--scenario-text",
            _own_arm_scenario_text(),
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


def test_the_readme_says_how_far_the_reports_law_trails_a_pose():
    match = re.search(
        r"trails by design: (\d+)–(\d+) mm from the path at mid-path \(([\d.]+) s\) on this "
        r"arm, `(\w+)` and `(\w+)`, never more than (\d+) mm",
        _words(README),
    )
    assert match, "the README's sentence on how far the report's law trails"
    low, high, mid, *names, most = match.groups()
    own_arm = load_scenario(base=load_scenario(text=_own_arm_scenario_text()), text=REPORTS_LAW)
    at_mid, largest = [], []
    for scenario in [own_arm, *(load_scenario(name=name, text=REPORTS_LAW) for name in names)]:
        result = simulate(scenario)
        # Mid-path: half the path's duration, a sample time.
        (i,) = np.flatnonzero(np.isclose(result.time, result.path_duration / 2, atol=1e-9))
        assert result.time[i] == pytest.approx(float(mid))
        at_mid.append(result.task.distance(result.ee_position[i], result.path[i]) * 1e3)
        largest.append(result.metrics()["max_error_to_path"] * 1e3)
    _assert_shown(min(at_mid), low)
    _assert_shown(max(at_mid), high)
    _assert_shown(max(largest), most)


def test_the_readme_dynamic_plant_is_torque_driven_by_drakes_inverse_dynamics():
    text = README.read_text(encoding="utf-8")
    block = text.split("## On a real arm")[1].split("```yaml\n", 1)[1].split("```", 1)[0]
    (comment,) = [line.split("#", 1)[1] for line in block.splitlines() if line.startswith("plant:")]
    assert "torque-driven by Drake's inverse dynamics" in comment
    closed_loop = MakeClosedLoop(make_design(load_scenario(text=block)))
    plant = closed_loop.dynamic.plant
    source = {
        (system.get_name(), int(port)): (origin.get_name(), int(output))
        for (system, port), (origin, output) in closed_loop.diagram.connection_map().items()
    }
    # The plant's torques come from the inverse dynamics, through the scenario's limits.
    limited, _ = source[(plant.get_name(), int(plant.get_actuation_input_port().get_index()))]
    assert limited == "torque_limit"
    assert source[(limited, 0)][0] == "inverse_dynamics_controller"
    np.testing.assert_array_equal(closed_loop.dynamic.torque_limits, [2.0, 2.0])


def test_the_scenarios_moves_are_their_paths_lengths():
    text = (PACKAGE / "scenarios.yaml").read_text(encoding="utf-8")
    # Each comment block above a scenario's name, with the name.
    moves = re.findall(r"((?:^#.*\n)+)^(\w+):", text, re.MULTILINE)
    checked = []
    for comment, name in moves:
        said = re.search(r"a ([\d.]+) m move", " ".join(comment.replace("#", " ").split()))
        if said is None:
            continue
        design = make_design(load_scenario(name=name))
        times = np.linspace(design.path.start_time(), design.path.end_time(), 2001)
        positions = np.array([design.path.value(t)[:3, 0] for t in times])
        length = np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()
        _assert_shown(length, said.group(1))
        checked.append(name)
    assert {"industrial_6r_pose", "redundant_7r_pose"} <= set(checked)


def test_the_short_arm_of_the_design_notes_is_the_sweeps_case_and_ends_as_they_say():
    text = _words(DOCS / "design.md")
    fraction, samples, seed = re.search(
        r"`rr-arm sweep --random plant_link_lengths=±(\d+)% --samples (\d+) --seed (\d+)`", text
    ).groups()
    (start,) = re.search(r"the path starts ([\d.]+) m from the base", text).groups()
    case = re.search(
        r"Case (\d+) of that sweep \(links of ([\d.]+)…/([\d.]+)… m\) reaches only ([\d.]+) m, "
        r"short of the start: its elbow flips through θ2 = 0 at t = ([\d.]+) s and leaves the "
        r"joint's limits at ([\d.]+) s \(the kinematic plant does not stop it\), and it ends "
        r"(\d+) mm from the goal",
        text,
    )
    rounded = re.search(
        r"rounded to ([\d.]+)/([\d.]+) m it leaves the limits at ([\d.]+) s and ends (\d+) mm "
        r"from the goal, and rounded to ([\d.]+)/([\d.]+) m it flips at ([\d.]+) s, leaves the "
        r"limits at ([\d.]+) s and still tracks, on the other branch, to ([\d.]+) mm",
        text,
    )
    assert case and rounded, "the design notes' sentences on the arms short of the start"
    index, first, second, reach, flip, limits, final = case.groups()

    base = load_scenario(name="report")
    report = make_design(base)
    _assert_shown(float(np.linalg.norm(report.path.value(0.0))), start)
    base_text = yaml_dump_typed(base)
    cases = expand_cases(
        base_text,
        Variations(
            random={"plant_link_lengths": UniformRelative(int(fraction) / 100)},
            samples=int(samples),
        ),
        seed=int(seed),
        sizes=matrix_sizes(report),
        null_values=report.arm.null_values(),
    )
    lengths = cases[int(index)]["plant_link_lengths"]
    assert repr(lengths[0]).startswith(first) and repr(lengths[1]).startswith(second)
    _assert_shown(sum(lengths), reach)

    def run(scenario):
        result = simulate_design(make_design(scenario, where="sweep"))
        return result.singular_time, result.limits_time, result.metrics()["final_error"] * 1e3

    flipped, left, ended = run(load_case(base_text, cases[int(index)]))
    assert (flipped, left) == pytest.approx((float(flip), float(limits)))
    _assert_shown(ended, final)
    a, b, left_limits, ends, c, d, flips, leaves, tracks = rounded.groups()
    _, left, ended = run(load_scenario(name="report", text=f"plant_link_lengths: [{a}, {b}]"))
    assert left == pytest.approx(float(left_limits))
    _assert_shown(ended, ends)
    flipped, left, ended = run(load_scenario(name="report", text=f"plant_link_lengths: [{c}, {d}]"))
    assert (flipped, left) == pytest.approx((float(flips), float(leaves)))
    _assert_shown(ended, tracks)


def _layers():
    """The design notes' table of modules by layer: {module: its row, 0 at the top}."""
    text = (DOCS / "design.md").read_text(encoding="utf-8")
    table = text.split("## Modules by layer", 1)[1].split("\n\n| layer |", 1)[1].split("\n\n")[0]
    rows = {}
    for row, (_, cell) in enumerate(_cells("| layer |" + table)):
        for module in re.findall(r"`(\w+)(?:\.py|/)`", cell):
            assert module not in rows, f"{module} is in two rows"
            rows[module] = row
    return rows


def _imports():
    """Each module of rr_arm (commands/ as one) and the rr_arm modules it imports anywhere."""
    imports = {}
    for path in PACKAGE.rglob("*.py"):
        relative = path.relative_to(PACKAGE)
        module = relative.parts[0] if len(relative.parts) > 1 else path.stem
        found = imports.setdefault(module, set())
        # rr_arm imports its own modules by absolute names only.
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("rr_arm"):
                parts = node.module.split(".")
                found.update(parts[1:2] or [alias.name for alias in node.names])
            elif isinstance(node, ast.Import):
                found.update(
                    alias.name.split(".")[1]
                    for alias in node.names
                    if alias.name.startswith("rr_arm.")
                )
        found.discard(module)
    return imports


def test_the_modules_import_down_the_layers_of_the_design_notes_and_in_no_cycle():
    rows, imports = _layers(), _imports()
    assert set(rows) == set(imports)
    upward = [
        f"{module} imports {other}"
        for module, others in imports.items()
        for other in others
        if rows[other] > rows[module]
    ]
    assert not upward
    # A cycle is a CycleError.
    graphlib.TopologicalSorter(imports).prepare()
    foundations = {module for module, row in rows.items() if row == 0}
    assert all(imports[module] <= foundations for module in foundations)
    assert imports["scipy_loop"] == set()


def test_the_growth_past_the_goals_period_bound_is_the_margins():
    text = _words(DOCS / "results.md")
    match = re.search(
        r"the goal's bound is T < 2/λ ≈ ([\d.]+) s\. Running the knot period and the control "
        r"period together at 5/n s, T = ([\d.]+) s converges \(([\d.]+) mm left\), and "
        r"T = ([\d.]+) s diverges slowly: an oscillation that grows by a factor of ([\d.]+) per "
        r"sample, the \|1 − Tλ\| of the margins' analysis, to ([\d.]+) mm by 12 s\. "
        r"T = ([\d.]+) s leaves (\d+) mm",
        text,
    )
    assert match, "the results' sentence on the period past the goal's bound"
    bound, converging, left, diverging, factor, grown, beyond, leaves = match.groups()
    runs = {}
    for shown in (converging, diverging, beyond):
        period = 5.0 / round(5.0 / float(shown))
        _assert_shown(period, shown)
        runs[shown] = simulate(
            load_scenario(
                text=f"trajectory: {{knot_period: {period!r}}}\n"
                f"controller: {{control_period: {period!r}, R: [[0.01, 0], [0, 0.01]]}}\n"
                "simulation: {duration: 12.0}"
            )
        )
    final = {shown: run.metrics()["final_error"] * 1e3 for shown, run in runs.items()}
    _assert_shown(final[converging], left)
    _assert_shown(final[diverging], grown)
    _assert_shown(final[beyond], leaves)
    result = runs[diverging]
    margins = result.margins
    _assert_shown(2.0 / margins.goal_rate, bound)
    predicted = growth_per_sample(margins.control_period * margins.goal_rate, 0)
    _assert_shown(predicted, factor)
    # Notebook 07 says the same factor of the same run.
    cells = json.loads((ROOT / "notebooks" / "07_sampling_delay_noise.ipynb").read_text())["cells"]
    markdown = " ".join(
        " ".join(cell["source"]) for cell in cells if cell["cell_type"] == "markdown"
    )
    assert f"at 0.208 s an error factor of {factor} per sample" in " ".join(markdown.split())
    # The run grows so: the measured distance from the goal, sample by sample.
    distances = np.linalg.norm(result.measurements - result.goal, axis=1)
    assert distances[-1] / distances[-2] == pytest.approx(predicted, rel=1e-4)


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
    import shlex

    from rr_arm.cli import make_parser

    text = README.read_text(encoding="utf-8")
    block = text.split("## On a robot")[1].split("```bash\n")[1].split("```")[0]
    words = [shlex.split(line, comments=True) for line in block.splitlines()]
    # The driver in the background, the controller, then the driver stopped
    # (SIGTERM: a background job of a script ignores SIGINT): no driver is left running.
    assert words[0][-2:] == ["&", "driver=$!"] and words[2] == ["kill", "$driver"]
    commands = [words[0][:-2], words[1]]
    assert [args[:2] for args in commands] == [["rr-arm", "driver"], ["rr-arm", "control"]]
    for args in commands:
        parsed = make_parser().parse_args(args[1:])
        assert parsed.scenario_name == "report_over_lcm"


def test_the_lcm_fault_table_is_what_the_fault_study_gives():
    from rr_arm import load_scenario
    from rr_arm.lcm_runs import fault_study
    from rr_arm.tables import LCM_FAULTS_TABLE, lcm_faults_markdown

    committed = _cells(generated_block((DOCS / "lcm.md").read_text("utf-8"), LCM_FAULTS_TABLE))
    now = _cells(lcm_faults_markdown(fault_study(load_scenario(name="report_over_lcm"))))
    assert len(committed) == len(now) == 5
    for old, new in zip(committed, now, strict=True):
        # The faults, the losses and the one-process agreement as they are;
        # the distances to their printed precision (the last digit may round
        # the other way on another machine).
        assert (old[0], old[4], old[5]) == (new[0], new[4], new[5])
        for a, b in zip(old[1:4], new[1:4], strict=True):
            numbers = [re.findall(r"[-+]?[\d.]+", cell) for cell in (a, b)]
            for x, y in zip(*numbers, strict=True):
                decimals = len(x.split(".")[1]) if "." in x else 0
                assert float(x) == pytest.approx(float(y), abs=1.01 * 10.0**-decimals), old[0]


def test_the_cold_start_in_the_performance_notes_is_the_committed_benchmarks():
    report = json.loads((DOCS / "benchmarks.json").read_text())
    text = " ".join((DOCS / "performance.md").read_text("utf-8").split())
    (shown,) = re.findall(r"the table's cold start, about ([\d.]+) s here", text)
    cold = report["cold_start_import_to_first_simulate"]["median_s"]
    assert float(shown) == round(cold, 1)
    # Every ratio was measured on the BLAS threads the page says.
    assert report["machine"]["blas"]["threads"] == 1
    assert "holds both libraries at one thread for every run" in text
