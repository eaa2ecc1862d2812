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
  2  bad input: the message names the field and the allowed range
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
    if args.output is not None:
        result.to_csv(args.output)
        print(f"wrote {args.output}")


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
