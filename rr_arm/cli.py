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
    print(f"  RMS error to held knot  {metrics['rms_error_to_reference'] * 1e3:9.3f} mm")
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

    from tqdm import tqdm

    from rr_arm.animation import (
        DEFAULT_FRAME_PERIOD,
        ffmpeg_available,
        record_animation,
        save_animation,
    )
    from rr_arm.errors import RrArmError
    from rr_arm.files import atomic_output, check_output_path
    from rr_arm.scenario import make_kinematics
    from rr_arm.simulation import simulate

    output = Path(args.output)
    if output.suffix.lower() != ".gif":
        raise RrArmError(f"--output: must end in .gif, got {output.name}")
    if not 1 <= args.fps <= 120:
        raise RrArmError(f"--fps: must lie in [1, 120] frames per second, got {args.fps}")
    check_output_path(output)
    scenario = _load(args)
    result = simulate(scenario)
    _, plant = make_kinematics(scenario)
    outputs = [output]
    if ffmpeg_available():
        outputs.append(output.with_suffix(".mp4"))
    for path in outputs:
        animation = record_animation(
            result,
            link_lengths=plant.link_lengths,
            workspace=plant.workspace,
            frame_period=DEFAULT_FRAME_PERIOD,
        )
        with (
            atomic_output(path) as temporary,
            tqdm(desc=f"encoding {path.name}", unit="frame", leave=True) as bar,
        ):

            def progress(frame, total, bar=bar):
                bar.total = total
                bar.update(frame + 1 - bar.n)

            save_animation(animation, temporary, fps=args.fps, progress=progress)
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
    report = run_benchmarks(repeats=repeats, cold_starts=cold_starts)
    print(format_benchmarks(report))
    if args.json is not None:
        write_json(report, args.json)
        print(f"wrote {args.json}")


def _diagram(args):
    from rr_arm.drawings import write_diagram_drawings

    written, rendered = write_diagram_drawings(args.output_dir)
    for path in written:
        print(f"wrote {path}")
    if not rendered:
        print("rr-arm: note: graphviz's dot is not installed; wrote the DOT only", file=sys.stderr)


def make_parser():
    parser = argparse.ArgumentParser(
        prog="rr-arm",
        description="TVLQR tracking for a 2R planar arm, on Drake's systems framework.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    simulate = commands.add_parser(
        "simulate",
        help="simulate one scenario; print its metrics and write its logs as CSV",
        description="Simulate one scenario, print its metrics, and write every logged "
        "signal as CSV (time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2).",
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
        "(0.55/0.45 m arm, 0.5/0.5 m model), print their metrics, and write "
        "figure2_configurations, figure3_tracking and figure_uncertainty (PNG and SVG), "
        "metrics.csv and run_<scenario>.csv.",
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
        "PlanarSceneGraphVisualizer in the x-y plane: the path, the tip's trail, the held "
        "fixed point and the time. Writes an MP4 beside the GIF where ffmpeg is installed.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_scenario_arguments(animate)
    animate.add_argument("--output", metavar="arm.gif", default="arm.gif", help="default: arm.gif")
    animate.add_argument(
        "--fps", type=int, default=32, help="frames per second (default 32: real time)"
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
        description="Write the closed-loop diagram's Graphviz DOT (GetGraphvizString) as "
        "closed_loop.dot and, where graphviz's dot is installed, closed_loop.svg.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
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
