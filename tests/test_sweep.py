"""rr_arm.sweep: deterministic cases, results equal to sequential runs, resume, failures, Dask."""

import concurrent.futures
import csv
import importlib

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed

from rr_arm import RrArmError, UniformRelative, Variations, load_scenario, simulate, sweep
from rr_arm.arm_models import make_arm_model
from rr_arm.executors import InlineExecutor
from rr_arm.sweep import Uniform, expand_cases, summarize

BASE = load_scenario(name="report", text="simulation: {duration: 2.0}")
VARIATIONS = Variations(
    grid={"controller.R": [0.1, 1.0]},
    random={"plant_link_lengths": UniformRelative(0.1)},
    samples=2,
)

# What the base's null arm keys mean (the 2R's link lengths), for random draws.
NULL_VALUES = make_arm_model(BASE.arm).null_values()


def test_grid_expansion_and_seeded_sampling_are_deterministic():
    text = yaml_dump_typed(BASE)
    cases = expand_cases(text, VARIATIONS, seed=3, null_values=NULL_VALUES)
    assert cases == expand_cases(text, VARIATIONS, seed=3, null_values=NULL_VALUES)
    assert cases != expand_cases(text, VARIATIONS, seed=4, null_values=NULL_VALUES)
    assert len(cases) == 2 * 2
    # A number for R means that number times I; the grid is the outer loop.
    assert [case["controller.R"] for case in cases] == [[[0.1, 0.0], [0.0, 0.1]]] * 2 + [
        [[1.0, 0.0], [0.0, 1.0]]
    ] * 2
    for case in cases:
        lengths = np.array(case["plant_link_lengths"])
        assert np.all(np.abs(lengths / 0.5 - 1.0) <= 0.1)
    grid_only = expand_cases(
        text, Variations(grid={"controller.R": [1, 2], "trajectory.goal": [[0.5, 0.5], [0.0, 0.7]]})
    )
    assert len(grid_only) == 4
    bounded = expand_cases(
        text,
        Variations(random={"arm.home_bend": Uniform(0.05, 0.2)}, samples=50),
        seed=0,
        null_values=NULL_VALUES,
    )
    assert all(0.05 <= case["arm.home_bend"] <= 0.2 for case in bounded)


def sequential_metrics(case):
    from rr_arm.sweep_plan import overrides_text

    return simulate(load_scenario(base=BASE, text=overrides_text(case))).metrics()


def test_results_equal_sequential_simulate_calls():
    rows = sweep(BASE, VARIATIONS, seed=0)
    cases = expand_cases(yaml_dump_typed(BASE), VARIATIONS, seed=0, null_values=NULL_VALUES)
    assert [row["case"] for row in rows] == list(range(len(cases)))
    for row, case in zip(rows, cases, strict=True):
        assert row["status"] == "ok"
        assert row["plant_link_lengths"] == case["plant_link_lengths"]
        for key, value in sequential_metrics(case).items():
            assert row[key] == pytest.approx(value, rel=1e-9, abs=1e-15)


class Interrupt(Exception):
    pass


def test_resume_after_an_interruption_skips_completed_cases(tmp_path):
    results = tmp_path / "sweep.csv"
    variations = Variations(grid={"controller.R": [0.1, 0.3, 1.0, 3.0, 10.0, 30.0]})
    done = []

    def interrupt_after_three(row):
        done.append(row["case"])
        if len(done) == 3:
            raise Interrupt

    with concurrent.futures.ThreadPoolExecutor(1) as executor, pytest.raises(Interrupt):
        sweep(BASE, variations, executor=executor, results=results, progress=interrupt_after_three)
    # And a crash in the middle of appending the next row.
    with open(results, "a") as f:
        f.write("3,deadbeef,[[0.3")

    rerun = []
    with concurrent.futures.ThreadPoolExecutor(1) as executor:
        rows = sweep(
            BASE,
            variations,
            executor=executor,
            results=results,
            progress=lambda r: rerun.append(r["case"]),
        )
    assert sorted(rerun) == sorted(set(range(6)) - set(done)), "only the missing cases ran"
    with open(results) as f:
        recorded = list(csv.DictReader(f))
    assert sorted(int(row["case"]) for row in recorded) == list(range(6)), "none lost, none twice"
    assert [row["case"] for row in rows] == list(range(6))


def test_a_grid_value_the_scenario_refuses_is_refused_before_any_case_runs(tmp_path):
    results = tmp_path / "sweep.csv"
    variations = Variations(grid={"controller.R": [1.0, 0.0, 0.1]})
    with pytest.raises(
        RrArmError, match=r"sweep grid controller\.R = .*: controller\.R: must be positive definite"
    ):
        sweep(BASE, variations, executor=InlineExecutor(), results=results)
    assert not results.exists()


def test_a_case_that_fails_while_running_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    sweep_module = importlib.import_module("rr_arm.sweep")
    simulate_design = sweep_module.simulate_design

    def aborts_at_r_one_tenth(design):
        if design.scenario.controller.R[0][0] == 0.1:
            # What a failed assertion inside Drake raises.
            raise SystemExit("Failure at drake/foo.cc:1 in Bar(): condition 'x' failed.")
        return simulate_design(design)

    monkeypatch.setattr(sweep_module, "simulate_design", aborts_at_r_one_tenth)
    results = tmp_path / "sweep.csv"
    variations = Variations(grid={"controller.R": [1.0, 0.1, 0.5]})
    rows = sweep(BASE, variations, executor=InlineExecutor(), results=results)
    assert [row["status"] for row in rows] == ["ok", "failed", "ok"]
    assert "SystemExit: Failure at drake/foo.cc:1" in rows[1]["error"]
    assert np.isnan(rows[1]["final_error"]) and np.isfinite(rows[2]["final_error"])
    with open(results) as f:
        statuses = [
            row["status"] for row in sorted(csv.DictReader(f), key=lambda r: int(r["case"]))
        ]
    assert statuses == ["ok", "failed", "ok"]


def test_dask_local_cluster_gives_the_same_table_as_the_process_pool():
    distributed = pytest.importorskip("dask.distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        on_dask = sweep(BASE, VARIATIONS, executor=client.get_executor(), seed=0)
    on_pool = sweep(BASE, VARIATIONS, seed=0)
    assert on_dask == on_pool


def test_sweep_cli_writes_its_table_and_plot(tmp_path, capsys):
    from rr_arm.cli import main

    output, plot = tmp_path / "sweep.csv", tmp_path / "sweep.png"
    status = main(
        [
            "sweep",
            "--scenario-text",
            "simulation: {duration: 1.0}",
            "--grid",
            "controller.R=0.1,1",
            "--workers",
            "2",
            "--output",
            str(output),
            "--plot",
            str(plot),
        ]
    )
    assert status == 0
    printed = capsys.readouterr().out
    assert "2 cases in" in printed and "2 ok, 0 failed" in printed
    with open(output) as f:
        assert len(list(csv.DictReader(f))) == 2
    assert plot.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "args, match",
    [
        (["--grid", "controller.R"], "--grid: expected KEY=V1,V2"),
        (["--random", "plant_link_lengths=lots"], "--random: expected KEY=±P%"),
        (["--grid", "controller.nope=1,2"], "sweep key controller.nope: not a scenario field"),
        (
            ["--random", "plant_link_lengths=±10%"],
            "sweep samples: random variations need samples ≥ 1",
        ),
        (["--workers", "0", "--grid", "controller.R=1"], "--workers: must lie in [1, "),
    ],
)
def test_sweep_cli_bad_arguments(capsys, args, match):
    from rr_arm.cli import main

    assert main(["sweep", *args]) == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1


def test_numpy_values_in_a_grid_are_carried_as_plain_numbers():
    # A grid built with numpy, as a notebook would: np.float64 inside lists.
    values = [list(0.5 * (1 + e) * np.ones(2)) for e in np.linspace(-0.1, 0.1, 2)]
    with concurrent.futures.ThreadPoolExecutor(1) as executor:
        rows = sweep(BASE, Variations(grid={"plant_link_lengths": values}), executor=executor)
    assert [row["status"] for row in rows] == ["ok", "ok"], [row["error"] for row in rows]
    assert rows[0]["plant_link_lengths"] == pytest.approx([0.45, 0.45])


# Outcomes: what happened in a run, beyond "it ran".

SHORT_ARM = [0.46821019865336566, 0.5060609980452634]  # reach 0.974 m, short of the 0.99 m start


def test_a_run_says_whether_it_converged_and_what_it_met_on_the_way():
    nominal = simulate(load_scenario(name="report"))
    assert nominal.outcome() == "converged"
    assert nominal.singular_time is None and nominal.limits_time is None
    flipped = simulate(load_scenario(text="plant_link_lengths: [0.468, 0.506]"))
    # Its elbow flips through the stretched pose at the start, and it still converges.
    assert flipped.outcome() == "converged after a singularity"
    assert flipped.singular_time < 0.1
    assert flipped.joint_positions[:, 1].min() < 0.0 < flipped.joint_positions[0, 1]
    assert "crossed a singularity at t = " in flipped.event_note()
    lost = simulate(load_scenario(text=f"plant_link_lengths: {SHORT_ARM}"))
    assert lost.outcome() == "not converged: joint limits"
    assert lost.metrics()["final_error"] > 1.0
    assert "a joint left its limits at t = " in lost.convergence_note()


def test_a_monte_carlo_summary_counts_outcomes_and_transients_against_the_nominal():
    variations = Variations(grid={"plant_link_lengths": [[0.5, 0.5], [0.468, 0.506], SHORT_ARM]})
    base = load_scenario(name="report")
    rows = sweep(base, variations, executor=InlineExecutor())
    assert [row["outcome"] for row in rows] == [
        "converged",
        "converged after a singularity",
        "not converged: joint limits",
    ]
    nominal = simulate(base).metrics()
    lines = summarize(rows, variations, nominal=nominal)
    assert lines[1] == (
        "  outcomes: 1 converged, 1 converged after a singularity, 1 not converged: joint limits"
    )
    speeds = [row["peak_joint_speed"] for row in rows]
    over = sum(speed > 1.5 * nominal["peak_joint_speed"] for speed in speeds)
    assert lines[2].startswith(f"  {over} cases exceed 1.5× the nominal peak joint speed")


def test_the_monte_carlo_plot_shows_a_lost_run_on_a_log_count_axis():
    from rr_arm.study_plots import plot_sweep

    rows = [{"final_error": 0.004, "outcome": "converged"}] * 999 + [
        {"final_error": 1.03, "outcome": "not converged: joint limits"}
    ]
    fig = plot_sweep(rows, Variations(random={"plant_link_lengths": UniformRelative(0.1)}))
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    (marks,) = [line for line in ax.lines if line.get_label() == "did not converge"]
    assert list(marks.get_xdata()) == [1030.0]
    assert "1 did not converge" in ax.get_title()


def test_a_resumed_sweep_says_its_rows_were_read_back_and_starts_its_bar_with_the_total(tmp_path):
    variations = Variations(grid={"controller.R": [1.0, 2.0]})
    base = load_scenario(name="report")
    results = tmp_path / "sweep.csv"
    sweep(base, variations, executor=InlineExecutor(), results=results)
    calls = []
    rows = sweep(
        base,
        variations,
        executor=InlineExecutor(),
        results=results,
        started=lambda count, done: calls.append((count, done)),
    )
    assert calls == [(2, 2)]
    assert summarize(rows, variations, seconds=0.1, read_back=2)[0] == (
        "2 cases in 0.1 s (2 read back from the results file, not run): 2 ok, 0 failed"
    )


# An SDF arm whose links and joints are an included URDF of a package of its own.
INCLUDING_SDF = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="arm">
    <include merge="true"><uri>package://included_arm/{name}</uri></include>
  </model>
</sdf>
"""


def _including_arm(folder):
    """An arm.sdf in ``folder`` that includes the spatial 3R's URDF, copied there as parts.urdf."""
    from rr_arm.arm import models_directory

    (folder / "package.xml").write_text(
        '<?xml version="1.0"?>\n<package format="2"><name>included_arm</name>'
        "<version>0.0.0</version><description>test</description>"
        '<maintainer email="a@example.invalid">a</maintainer><license>BSD</license></package>\n'
    )
    (folder / "parts.urdf").write_text((models_directory() / "spatial_3r.urdf").read_text())
    model = folder / "arm.sdf"
    model.write_text(INCLUDING_SDF.format(name="parts.urdf"))
    return model


def test_a_resumed_sweep_reruns_a_case_whose_model_includes_an_edited_file(tmp_path):
    model = _including_arm(tmp_path)
    base = load_scenario(
        name="spatial_3r",
        text=f"arm: {{model: {model}}}\n"
        "trajectory: {duration: 2.0}\nsimulation: {duration: 2.0}",
    )
    variations = Variations(grid={"controller.R": [1.0]})
    results = tmp_path / "sweep.csv"
    # The default pool: fresh processes, which keep nothing of the first run.
    (first,) = sweep(base, variations, results=results)
    included = tmp_path / "parts.urdf"
    # The forearm 2 cm longer, in the included file alone.
    included.write_text(included.read_text().replace('xyz="0.35 0 0"', 'xyz="0.37 0 0"'))
    ran = []
    (second,) = sweep(base, variations, results=results, progress=ran.append)
    assert [row["case"] for row in ran] == [0], "the case ran again"
    assert second["case_id"] != first["case_id"]
    assert second["status"] == first["status"] == "ok"
    assert second["final_error"] != first["final_error"]
    assert len(results.read_text().splitlines()) == 1 + 2
    # Unchanged since, it is read back.
    calls = []
    sweep(
        base,
        variations,
        executor=InlineExecutor(),
        results=results,
        started=lambda count, done: calls.append((count, done)),
    )
    assert calls == [(1, 1)]


def test_a_case_id_covers_every_file_drake_reads_for_the_model(tmp_path, monkeypatch):
    from rr_arm.model_includes import files_read
    from rr_arm.sweep_plan import model_digests

    model = _including_arm(tmp_path)
    folder = tmp_path / "parts_folder"
    folder.mkdir()
    (folder / "model.config").write_text(
        '<?xml version="1.0"?>\n'
        '<model><name>parts</name><sdf version="1.9">inner.sdf</sdf></model>\n'
    )
    # A model folder's files are from its folder; a relative <include>, from the working folder.
    (folder / "inner.sdf").write_text(
        INCLUDING_SDF.format(name="parts.urdf").replace(
            "</model>", "  <include><uri>relative.sdf</uri></include>\n  </model>"
        )
    )
    (tmp_path / "relative.sdf").write_text(INCLUDING_SDF.format(name="parts.urdf"))
    monkeypatch.chdir(tmp_path)
    model.write_text(
        model.read_text().replace(
            "</model>", f"  <include><uri>{folder.as_uri()}</uri></include>\n  </model>"
        )
    )
    base = load_scenario(name="spatial_3r", text=f"arm: {{model: {model}}}")
    read = files_read(make_arm_model(base.arm).source)
    expected = {
        tmp_path / "parts.urdf",
        folder / "model.config",
        folder / "inner.sdf",
        tmp_path / "relative.sdf",
    }
    assert set(map(str, read)) == set(map(str, expected))
    # An edit of any of them, and only that, makes another case.
    before = model_digests(base, {})
    assert model_digests(base, {}) == before
    for path in sorted(expected):
        path.write_text(path.read_text() + "\n")
        after = model_digests(base, {})
        assert after != before, path
        before = after


def test_an_error_carries_its_field_beside_an_unchanged_message():
    error = RrArmError("controller.R: must be positive definite", field="controller.R")
    assert str(error) == "controller.R: must be positive definite"
    assert error.field == "controller.R"
    assert RrArmError("no field").field is None


@pytest.mark.parametrize(
    "field, refused",
    [("controller.R", True), (("controller.R", "controller.Q"), False), (None, False)],
)
def test_a_grid_value_is_refused_by_the_field_its_error_is_about(monkeypatch, field, refused):
    from rr_arm import sweep_plan

    def load_scenario(**kwargs):
        raise RrArmError("controller.R: does not fit controller.Q", field=field)

    monkeypatch.setattr(sweep_plan, "load_scenario", load_scenario)
    variations = Variations(grid={"controller.R": [1.0], "controller.Q": [1.0]})
    sizes = dict.fromkeys(sweep_plan.MATRIX_KEYS, 2)
    if not refused:
        # About the other grid key too (by its field, or else by its message).
        sweep_plan.check_case_values(BASE, variations, sizes=sizes)
        return
    with pytest.raises(RrArmError, match=r"sweep grid controller\.R = .*: controller\.R") as e:
        sweep_plan.check_case_values(BASE, variations, sizes=sizes)
    assert e.value.field == "controller.R"


def test_a_command_line_sweep_checks_its_variations_and_values_once(tmp_path, monkeypatch):
    from rr_arm import sweep_plan
    from rr_arm.cli import main
    from rr_arm.commands import sweep as sweep_command

    sweep_module = importlib.import_module("rr_arm.sweep")
    calls = []
    for module, name in ((sweep_module, "check_variations"), (sweep_plan, "check_case_values")):
        real = getattr(module, name)
        monkeypatch.setattr(
            module, name, lambda *a, real=real, name=name, **k: calls.append(name) or real(*a, **k)
        )
    monkeypatch.setattr(sweep_command, "default_executor", lambda workers=None: InlineExecutor())
    status = main(
        ["sweep", "--scenario-text", "simulation: {duration: 0.2}", "--grid", "controller.R=1"]
    )
    assert status == 0
    assert calls == ["check_variations", "check_case_values"]


def test_booleans_are_written_true_and_false_and_read_back_in_either_spelling(tmp_path):
    base = load_scenario(text="simulation: {duration: 0.2}\ncontroller: {reference: continuous}")
    variations = Variations(grid={"controller.feedforward": [True, False]})
    results = tmp_path / "sweep.csv"
    rows = sweep(base, variations, executor=InlineExecutor(), results=results)
    assert [row["controller.feedforward"] for row in rows] == [True, False]
    with open(results, newline="") as f:
        written = list(csv.DictReader(f))
    # Rows are written as cases finish, in any order; case 0 is the first grid value.
    written.sort(key=lambda row: int(row["case"]))
    assert [row["controller.feedforward"] for row in written] == ["true", "false"]

    # A results file of an earlier version spelled them True and False.
    from rr_arm.sweep_results import row_checksum

    with open(results, newline="") as f:
        header, *cells = list(csv.reader(f))
    column = header.index("controller.feedforward")
    with open(results, "w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(header)
        for row in cells:
            row[column] = row[column].capitalize()
            writer.writerow([*row[:-1], row_checksum(row[:-1])])
    ran = []
    again = sweep(base, variations, executor=InlineExecutor(), results=results, progress=ran.append)
    assert ran == [], "every case was read back"
    assert [row["controller.feedforward"] for row in again] == [True, False]


def test_errors_come_back_from_a_worker_whole():
    # A worker sends its exception back pickled: the same type, message, field and path.
    import pickle

    from rr_arm.files import OutputError

    error = RrArmError("sensor.delay: must be a whole multiple", field=("sensor.delay", "x"))
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is RrArmError and str(back) == str(error) and back.field == error.field
    output = OutputError("/tmp/out.csv", "is a directory; give a file name")
    back = pickle.loads(pickle.dumps(output))
    assert type(back) is OutputError and str(back) == str(output)
    assert back.path == output.path


def test_a_dynamic_sweep_holds_each_cases_torques(tmp_path):
    base = load_scenario(name="torque_limited")
    variations = Variations(grid={"dynamics.torque_limits": [[2.0, 2.0], [50.0, 50.0]]})
    results = tmp_path / "sweep.csv"
    rows = sweep(base, variations, executor=InlineExecutor(), results=results)
    with open(results) as f:
        header = next(csv.reader(f))
    assert {"peak_joint_torque", "peak_torque_to_limit"} <= set(header)
    for row, limit in zip(rows, (2.0, 50.0), strict=True):
        scenario = load_scenario(
            name="torque_limited", text=f"dynamics: {{torque_limits: [{limit}, {limit}]}}"
        )
        metrics = simulate(scenario).metrics()
        assert row["peak_joint_torque"] == pytest.approx(metrics["peak_joint_torque"], rel=1e-9)
        assert row["peak_torque_to_limit"] == pytest.approx(
            metrics["peak_torque_to_limit"], rel=1e-9
        )
    assert rows[0]["peak_torque_to_limit"] == 1.0 and rows[1]["peak_torque_to_limit"] < 1.0
