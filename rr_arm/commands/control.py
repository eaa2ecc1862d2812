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
"""

import contextlib
from pathlib import Path

from rr_arm.commands.common import Command, FlagError, Output, load
from rr_arm.lcm_link import LinkLost
from rr_arm.lcm_runs import control_summary, run_control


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


def run(args, outputs):
    scenario = load(args, outputs)
    with _event_log(args.lcm_log) as log:
        run = run_control(scenario, say=lambda text: print(text, flush=True), lcm_log=log)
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
    ),
)
