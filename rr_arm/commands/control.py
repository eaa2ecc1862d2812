"""Run the TVLQR block as an LCM controller against a driver: status in, commands out.

Wait for the driver's joint status on the scenario's lcm section, plan the
path from the measured joints to the goal, and run the scenario's law in
real time (it needs controller.control_period): the tool's pose from the
measured joints, a joint position command every control period. Stops
commanding, writes what it recorded and exits with status 3 when no new
status came for lcm.status_timeout. Writes the run as simulate's CSV plus status_time,
receive_time and send_time (wall clock, s from the run's start), optionally an LCM log
of every message (needs the lcm package: pip install 'rr_arm[lcm]') and a
figure of the run against the same scenario simulated in one process.
With --in-process the driver runs in the same process, on an in-process
memq:// bus and not in real time (no network needed); with --markdown too,
it runs the fault study of docs/lcm.md and rewrites its table.
"""

import contextlib
from pathlib import Path

from rr_arm.commands.common import (
    Command,
    FlagError,
    Output,
    add_markdown_option,
    check_markdown,
    load,
    markdown_output,
    write_markdown,
)
from rr_arm.lcm_link import LinkLost
from rr_arm.lcm_runs import control_summary, fault_study, run_control, run_in_process
from rr_arm.tables import LCM_FAULTS_TABLE, lcm_faults_markdown


def add_options(parser):
    parser.add_argument("--output", metavar="run.csv", help="the run's CSV (written atomically)")
    parser.add_argument(
        "--lcm-log", metavar="run.lcmlog", help="an LCM event log of every message on the link"
    )
    parser.add_argument(
        "--figure",
        metavar="run.png",
        help="a figure of the run: its tracking against the in-process run, the latency "
        "and the statuses lost",
    )
    parser.add_argument(
        "--in-process",
        action="store_true",
        help="run the scenario's driver in this process too, on memq:// and as fast as it can",
    )
    add_markdown_option(parser, LCM_FAULTS_TABLE)


@contextlib.contextmanager
def _event_log(path):
    if path is None:
        yield None
        return
    try:
        import lcm
    except ImportError:
        raise FlagError("--lcm-log", "needs the lcm package: pip install 'rr_arm[lcm]'") from None
    from rr_arm.files import atomic_output

    with atomic_output(path) as temporary:
        log = lcm.EventLog(str(temporary), "w", overwrite=True)
        try:
            yield log
        finally:
            log.close()


def say(text):
    print(text, flush=True)


def run(args, outputs):
    if args.markdown is not None and not args.in_process:
        raise FlagError("--markdown", "writes the in-process fault study: add --in-process")
    if args.lcm_log is not None and args.in_process:
        raise FlagError("--lcm-log", "logs a real link, not an in-process one: drop --in-process")
    check_markdown(args.markdown, LCM_FAULTS_TABLE)
    scenario = load(args, outputs)
    if args.markdown is not None:
        table = lcm_faults_markdown(fault_study(scenario))
        print(table)
        write_markdown(args.markdown, LCM_FAULTS_TABLE, table)
        return
    if args.in_process:
        run = run_in_process(scenario, say=say)
    else:
        with _event_log(args.lcm_log) as log:
            run = run_control(scenario, say=say, lcm_log=log)
    for line in control_summary(run):
        print(line)
    if args.output is not None:
        run.to_csv(args.output)
        print(f"wrote {args.output}")
    if args.lcm_log is not None:
        print(f"wrote {args.lcm_log}")
    if args.figure is not None:
        from rr_arm.files import atomic_output
        from rr_arm.lcm_runs import in_process_run
        from rr_arm.study_plots import plot_lcm_run

        figure = plot_lcm_run(run, in_process_run(scenario, run))
        with atomic_output(args.figure) as temporary:
            figure.savefig(temporary, dpi=150, format=Path(args.figure).suffix[1:])
        print(f"wrote {args.figure}")
    if run.ended_by is not None:
        raise LinkLost(run.ended_by)


COMMAND = Command(
    "control",
    __doc__,
    add_options,
    run,
    outputs=(
        Output("--output", "file", names=("run.csv",)),
        Output("--lcm-log", "file", names=("run.lcmlog",)),
        Output("--figure", "file", names=("run.png",), suffixes=(".png", ".svg")),
        markdown_output(LCM_FAULTS_TABLE),
    ),
)
