"""The ``rr-arm`` command line.

Exit status: 0 on success, 2 for bad input (a one-line message naming the field),
1 for an internal error.
"""

import argparse
import sys

EXIT_OK = 0
EXIT_INTERNAL_ERROR = 1
EXIT_BAD_INPUT = 2

_EPILOG = """\
exit status:
  0  success
  1  internal error (a bug: please report it)
  2  bad input: the message names the field and the allowed range, or a
     simulation that cannot go on (it names the simulated time and the cause)
  130  interrupted (Ctrl-C); no partial file is left
"""


def _add_scenario_arguments(parser):
    group = parser.add_argument_group("scenario")
    group.add_argument(
        "--scenario-file",
        metavar="F",
        help="YAML file of named scenarios (default: the shipped rr_arm/scenarios.yaml)",
    )
    group.add_argument(
        "--scenario-name",
        metavar="N",
        help="scenario to run from the file (default: report)",
    )
    group.add_argument(
        "--scenario-text",
        metavar="YAML",
        help="YAML merged over the scenario, e.g. 'controller: {R: [[0.1, 0], [0, 0.1]]}'",
    )


def _load(args):
    from rr_arm.scenario import load_scenario

    return load_scenario(
        name=args.scenario_name, filename=args.scenario_file, text=args.scenario_text
    )


def _simulate(args):
    from rr_arm.files import check_output_path
    from rr_arm.simulation import simulate

    if args.output is not None:
        check_output_path(args.output)
    scenario = _load(args)
    result = simulate(scenario)
    metrics = result.metrics()
    name = args.scenario_name or ("report" if args.scenario_file is None else args.scenario_file)
    print(f"scenario {name}: {len(result.time)} samples over {result.time[-1]:g} s")
    print(f"  RMS error to reference  {metrics['rms_error_to_reference'] * 1e3:9.3f} mm")
    print(f"  RMS error to path       {metrics['rms_error_to_path'] * 1e3:9.3f} mm")
    print(f"  final error             {metrics['final_error'] * 1e3:9.3f} mm")
    print(f"  peak joint speed        {metrics['peak_joint_speed']:9.3f} rad/s")
    note = result.convergence_note()
    if note:
        print(f"note: {note}")
    if args.output is not None:
        result.to_csv(args.output)
        print(f"wrote {args.output}")


def _reproduce(args):
    from rr_arm.reproduce import format_metrics_table, reproduce

    rows, written = reproduce(args.output_dir)
    print(format_metrics_table(rows))
    print(f"wrote {len(written)} files to {args.output_dir}/:")
    for path in written:
        print(f"  {path.name}")


def _animate(args):
    from pathlib import Path

    from rr_arm.errors import RrArmError
    from rr_arm.files import check_output_path

    output = Path(args.output)
    if output.suffix.lower() not in (".gif", ".html"):
        raise RrArmError(f"--output: must end in .gif or .html, got {output.name}")
    if not 1 <= args.fps <= 120:
        raise RrArmError(f"--fps: must lie in [1, 120] frames per second, got {args.fps}")
    check_output_path(output)
    scenario = _load(args)
    if output.suffix.lower() == ".html":
        _animate_meshcat(scenario, output)
    else:
        _animate_gif(scenario, output, fps=args.fps)


def _simulated_arm(scenario):
    from rr_arm.arm import simulated_arm_config

    return simulated_arm_config(
        scenario.arm,
        plant_model=scenario.plant_model,
        plant_link_lengths=scenario.plant_link_lengths,
    )


def _animate_meshcat(scenario, output):
    from pydrake.geometry import StartMeshcat

    from rr_arm.files import write_text_atomically
    from rr_arm.replay import record_meshcat
    from rr_arm.simulation import simulate

    result = simulate(scenario)
    meshcat = StartMeshcat()
    record_meshcat(result, meshcat=meshcat, arm_config=_simulated_arm(scenario))
    write_text_atomically(output, meshcat.StaticHtml())
    print(f"wrote {output} (a Meshcat recording that plays offline)")


def _animate_gif(scenario, output, *, fps):
    from tqdm import tqdm

    from rr_arm.animation import (
        ffmpeg_available,
        record_animation,
        save_animation,
    )
    from rr_arm.files import atomic_output
    from rr_arm.kinematics import make_arm_kinematics, rr_workspace
    from rr_arm.simulation import simulate

    result = simulate(scenario)
    arm = _simulated_arm(scenario)
    kinematics = make_arm_kinematics(arm)
    outputs = [output]
    if ffmpeg_available():
        outputs.append(output.with_suffix(".mp4"))
    for path in outputs:
        animation = record_animation(
            result,
            arm_config=arm,
            kinematics=kinematics,
            workspace=rr_workspace(arm),
            frame_period=1.0 / fps,
        )
        with (
            atomic_output(path) as temporary,
            tqdm(desc=f"encoding {path.name}", unit="frame", leave=True) as bar,
        ):

            def progress(frame, total, bar=bar):
                bar.total = total
                bar.update(frame + 1 - bar.n)

            save_animation(animation, temporary, fps=fps, progress=progress)
        print(f"wrote {path}")
    if len(outputs) == 1:
        print("(no MP4: ffmpeg is not installed)")


def _compare(args):
    import csv
    import io

    from tqdm import tqdm

    from rr_arm.compare import COLUMNS, compare, format_comparison
    from rr_arm.files import check_output_path, write_text_atomically

    if args.output is not None:
        check_output_path(args.output)
    with tqdm(desc="compare", unit="run", total=None, leave=False) as bar:
        rows = compare(
            name=args.scenario_name,
            filename=args.scenario_file,
            text=args.scenario_text,
            progress=lambda row: bar.update(),
        )
    print(format_comparison(rows))
    if args.output is not None:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow(
                {k: (f"{v:.9g}" if isinstance(v, float) else v) for k, v in row.items()}
            )
        write_text_atomically(args.output, buffer.getvalue())
        print(f"wrote {args.output} ({len(rows)} rows)")


def _bench(args):
    from rr_arm.bench import format_benchmarks, run_benchmarks, write_json
    from rr_arm.files import check_output_path

    if args.json is not None:
        check_output_path(args.json, field_name="--json")
    repeats, cold_starts = (2, 1) if args.quick else (args.repeats, args.cold_starts)
    report = run_benchmarks(repeats=repeats, cold_starts=cold_starts, quick=args.quick)
    print(format_benchmarks(report))
    if args.json is not None:
        write_json(report, args.json)
        print(f"wrote {args.json}")


def _parse_grid(items):
    from pydrake.common.yaml import yaml_load

    from rr_arm.errors import RrArmError

    grid = {}
    for item in items or []:
        key, _, values = item.partition("=")
        if not key or not values:
            raise RrArmError(f"--grid: expected KEY=V1,V2,…, got {item!r}")
        try:
            parsed = yaml_load(data=f"[{values}]")
        except Exception:
            raise RrArmError(f"--grid {key}: cannot read the values {values!r}") from None
        grid[key] = parsed
    return grid


def _parse_random(items):
    import re

    from rr_arm.errors import RrArmError
    from rr_arm.sweep import Uniform, UniformRelative

    random = {}
    for item in items or []:
        key, _, spec = item.partition("=")
        relative = re.fullmatch(r"(?:±|\+-|\+/-)(\d+(?:\.\d*)?)%", spec.strip())
        uniform = re.fullmatch(r"U\(([-+\d.e]+),([-+\d.e]+)\)", spec.replace(" ", ""))
        if key and relative:
            random[key] = UniformRelative(float(relative.group(1)) / 100.0)
        elif key and uniform:
            random[key] = Uniform(float(uniform.group(1)), float(uniform.group(2)))
        else:
            raise RrArmError(f"--random: expected KEY=±P% or KEY=U(low,high), got {item!r}")
    return random


def _sweep(args):
    import time

    import numpy as np
    from tqdm import tqdm

    from rr_arm.errors import RrArmError
    from rr_arm.files import check_output_path
    from rr_arm.sweep import Variations, default_executor, sweep

    if args.output is not None:
        check_output_path(args.output)
    if args.plot is not None:
        check_output_path(args.plot, field_name="--plot")
    if args.workers is not None and args.workers < 1:
        raise RrArmError(f"--workers: must be at least 1, got {args.workers}")
    variations = Variations(
        grid=_parse_grid(args.grid), random=_parse_random(args.random), samples=args.samples
    )
    base = _load(args)
    from pydrake.common.yaml import yaml_dump_typed

    from rr_arm.sweep import expand_cases, matrix_sizes

    # Refuse bad keys and counts before any worker starts.
    count = len(
        expand_cases(yaml_dump_typed(base), variations, seed=args.seed, sizes=matrix_sizes(base))
    )
    if args.scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise RrArmError("--scheduler: needs Dask: pip install 'rr_arm[distributed]'") from None
        client = Client(args.scheduler)
        executor = client.get_executor()
    else:
        client, executor = None, default_executor(args.workers)
    start = time.perf_counter()
    try:
        with tqdm(desc="sweep", unit="case", total=count) as bar:
            rows = sweep(
                base,
                variations,
                executor=executor,
                seed=args.seed,
                results=args.output,
                progress=lambda row: bar.update(),
            )
    finally:
        executor.shutdown()
        if client is not None:
            client.close()
    elapsed = time.perf_counter() - start
    ok = [row for row in rows if row["status"] == "ok"]
    print(f"{len(rows)} cases in {elapsed:.1f} s: {len(ok)} ok, {len(rows) - len(ok)} failed")
    if ok:
        finals = np.array([row["final_error"] for row in ok]) * 1e3
        print(
            f"  final error (mm): median {np.median(finals):.3f}, 95th percentile "
            f"{np.percentile(finals, 95):.3f}, max {finals.max():.3f}"
        )
        best = min(ok, key=lambda row: row["rms_error_to_path"])
        varied = {k: v for k, v in best.items() if k in variations.grid or k in variations.random}
        print(
            f"  lowest RMS error to the path: {best['rms_error_to_path'] * 1e3:.2f} mm at {varied}"
        )
    for row in rows:
        if row["status"] != "ok":
            print(f"  case {row['case']} failed: {row['error']}")
            break
    if args.output is not None:
        print(f"wrote {args.output}")
    if args.plot is not None and ok:
        _plot_sweep(ok, variations, args.plot)
        print(f"wrote {args.plot}")


def _plot_sweep(rows, variations, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rr_arm.files import atomic_output
    from rr_arm.plotting import plot_final_error_histogram, plot_tradeoff

    if variations.random:
        fig = plot_final_error_histogram([row["final_error"] for row in rows])
    else:
        key = next(iter(variations.grid))
        labelled = [{**row, "value": _scalar(row[key])} for row in rows]
        fig = plot_tradeoff(labelled, label="value")
        fig.axes[0].set_title(f"Tracking error against control effort, varying {key}")
    with atomic_output(path, field_name="--plot") as temporary:
        fig.savefig(temporary, dpi=150)
    plt.close(fig)


def _scalar(value):
    import numpy as np

    array = np.asarray(value, dtype=float)
    return float(array.ravel()[0]) if array.size else float("nan")


def _diagram(args):
    from rr_arm.drawings import write_diagram_drawings

    scenario = None
    if args.scenario_file or args.scenario_name or args.scenario_text:
        scenario = _load(args)
    written, rendered = write_diagram_drawings(args.output_dir, scenario)
    for path in written:
        print(f"wrote {path}")
    if not rendered:
        print("rr-arm: note: graphviz's dot is not installed; wrote the DOT only", file=sys.stderr)


def make_parser():
    parser = argparse.ArgumentParser(
        prog="rr-arm",
        description="TVLQR tracking for an arm of your own (the report's 2R by default), "
        "on Drake's systems framework.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    simulate = commands.add_parser(
        "simulate",
        help="simulate one scenario; print its metrics and write its logs as CSV",
        description="Simulate one scenario, print its metrics, and write every logged "
        "signal as CSV (for the 2R: time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2; "
        "for other arms the task coordinates and joints it has).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_scenario_arguments(simulate)
    simulate.add_argument(
        "--output", metavar="run.csv", help="CSV file to write (written atomically)"
    )
    simulate.set_defaults(run=_simulate)

    reproduce = commands.add_parser(
        "reproduce",
        help="run the report's cases and write its figures, metrics.csv and each run's CSV",
        description="Run report (R = I), report_low_r (R = 0.1 I) and model_uncertainty "
        "(0.55/0.45 m arm, 0.5/0.5 m model), and report and report_low_r on the dynamic "
        "arm; print their metrics, and write figure2_configurations, figure3_tracking, "
        "figure_uncertainty and figure_dynamic (PNG and SVG), metrics.csv and "
        "run_<run>.csv.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    reproduce.add_argument(
        "--output-dir", metavar="DIR", default="figures", help="default: figures"
    )
    reproduce.set_defaults(run=_reproduce)

    animate = commands.add_parser(
        "animate",
        help="write a GIF (and an MP4 where ffmpeg is installed) of the arm following the path",
        description="Simulate one scenario and animate it with Drake's "
        "PlanarSceneGraphVisualizer in the task plane (an oblique view for a spatial task): "
        "the path, the tip's trail, the reference and the time. Writes an MP4 beside the GIF "
        "where ffmpeg is installed. An --output ending in .html is a Meshcat recording that "
        "plays offline in a browser.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_scenario_arguments(animate)
    animate.add_argument(
        "--output",
        metavar="arm.gif",
        default="arm.gif",
        help="a .gif (and an .mp4 beside it), or an .html Meshcat recording (default: arm.gif)",
    )
    animate.add_argument(
        "--fps", type=int, default=25, help="frames per second (default 25: real time)"
    )
    animate.set_defaults(run=_animate)

    compare = commands.add_parser(
        "compare",
        help="compare every valid controller combination and Drake's differential IK",
        description="For R = I and R = 0.1 I, on the nominal arm and on the mismatched "
        "0.55/0.45 m arm, run every valid combination of design_model, reference, "
        "feedforward and synthesis, plus Drake's DifferentialInverseKinematicsIntegrator "
        "along the same path; print the table and write it as CSV. The scenario options "
        "give the base scenario that each row overrides.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_scenario_arguments(compare)
    compare.add_argument("--output", metavar="table.csv", help="CSV file to write")
    compare.set_defaults(run=_compare)

    sweep = commands.add_parser(
        "sweep",
        help="run a parameter grid and/or Monte Carlo samples on every core or a Dask cluster",
        description="Run the base scenario over a grid of values (--grid, every "
        "combination) and/or random draws (--random, --samples per grid point, seeded), "
        "one process per core or on a running Dask scheduler (--scheduler). Each case's "
        "metrics go to --output as it finishes; a rerun skips the cases already there. "
        "Keys are dotted scenario paths; a number for controller.Q, R or Qf means that "
        "number times I.",
        epilog=_EPILOG
        + "\nexamples:\n  rr-arm sweep --grid controller.R=0.01,0.1,1,10 --output sweep.csv\n"
        "  rr-arm sweep --random plant_link_lengths=±10% --samples 200 \\\n"
        "      --output mc.csv --plot mc.png\n",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_scenario_arguments(sweep)
    sweep.add_argument(
        "--grid", action="append", metavar="KEY=V1,V2", help="grid values (repeatable)"
    )
    sweep.add_argument(
        "--random",
        action="append",
        metavar="KEY=±P%",
        help="random variation: ±P%% or U(low,high) (repeatable)",
    )
    sweep.add_argument("--samples", type=int, default=0, help="random draws per grid point")
    sweep.add_argument("--seed", type=int, default=0, help="seed of the random draws (default 0)")
    sweep.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    sweep.add_argument(
        "--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://host:8786"
    )
    sweep.add_argument("--output", metavar="sweep.csv", help="results CSV, appended to and resumed")
    sweep.add_argument(
        "--plot", metavar="FILE.png", help="draw the trade-off or the final-error histogram"
    )
    sweep.set_defaults(run=_sweep)

    bench = commands.add_parser(
        "bench",
        help="time simulate, gain synthesis and the cold start against a scipy baseline",
        description="Time simulate(report) interleaved with the same closed loop in "
        "scipy (solve_ivp RK45, rtol 1e-6), the gain synthesis (knot_lqr and "
        "finite_horizon), and a fresh process from `import rr_arm` to the first "
        "simulate. Each is the median of the runs after a warm-up, with min and max. "
        "Needs scipy (pip install 'rr_arm[bench]').",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    bench.add_argument("--json", metavar="out.json", help="also write the results as JSON")
    bench.add_argument(
        "--repeats", type=int, default=9, help="timed runs per measurement (default 9)"
    )
    bench.add_argument("--cold-starts", type=int, default=7, help="fresh processes (default 7)")
    bench.add_argument("--quick", action="store_true", help="a smoke run: 2 repeats, 1 cold start")
    bench.set_defaults(run=_bench)

    diagram = commands.add_parser(
        "diagram",
        help="write the closed-loop diagram as Graphviz DOT and SVG",
        description="Write a scenario's closed-loop diagrams (kinematic and dynamic arm) "
        "as Graphviz DOT (GetGraphvizString): closed_loop.dot and "
        "dynamic_closed_loop.dot, and, where graphviz's dot is installed, their SVG. "
        "Without scenario options, the report's.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_scenario_arguments(diagram)
    diagram.add_argument(
        "--output-dir", metavar="DIR", default="diagrams", help="default: diagrams"
    )
    diagram.set_defaults(run=_diagram)
    return parser


def main(argv=None):
    """Runs the command line and returns its exit status."""
    args = make_parser().parse_args(argv)
    from rr_arm.errors import RrArmError

    try:
        args.run(args)
    except RrArmError as e:
        print(f"rr-arm: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("rr-arm: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        first_line = str(e).splitlines()[0] if str(e) else ""
        print(f"rr-arm: internal error: {type(e).__name__}: {first_line}", file=sys.stderr)
        return EXIT_INTERNAL_ERROR
    return EXIT_OK


def console_main():
    sys.exit(main())
