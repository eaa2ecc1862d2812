"""Run the simulated arm as an LCM driver: joint status out, joint position commands in.

Run the scenario's simulated arm (plant: kinematic or dynamic) in real time
and speak Drake's arm-driver messages on the scenario's lcm section: it
publishes lcmt_iiwa_status every lcm.status_period and follows the joint
positions of lcmt_iiwa_command, and holds the arm when no command has
arrived for lcm.command_timeout. It refuses commands that do not fit the
arm (another joint count, a value that is not finite, a position outside
the joint limits), and holds the arm while a second controller is on the
command channel. The scenario's faults section drops, delays
and freezes messages on purpose. Runs until --duration, Ctrl-C or SIGTERM;
pair it with `rr-arm control` in another shell.
"""

from rr_arm.commands.common import Command, FlagError, load
from rr_arm.lcm_runs import run_driver
from rr_arm.limits import MAX_DRIVER_SECONDS


def add_options(parser):
    parser.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help=f"stop after this many seconds, in (0, {MAX_DRIVER_SECONDS:g}] (default: run "
        "until interrupted)",
    )


def run(args, outputs):
    if args.duration is not None and not 0.0 < args.duration <= MAX_DRIVER_SECONDS:
        raise FlagError(
            "--duration", f"must lie in (0, {MAX_DRIVER_SECONDS:g}] s, got {args.duration!r}"
        )
    scenario = load(args, outputs)
    run = run_driver(scenario, duration=args.duration, say=lambda text: print(text, flush=True))
    print(
        f"driver: stopped after {args.duration:g} s; it held the arm {run.holds} time(s) for "
        f"want of commands; its clock ended {1e3 * abs(run.lag):.1f} ms "
        f"{'behind' if run.lag > 0 else 'ahead of'} the wall clock; CPU "
        f"{100 * run.cpu_share:.0f}% of one core" + (f"; {run.refusal}" if run.refusal else ""),
        flush=True,
    )


COMMAND = Command("driver", __doc__, add_options, run)
