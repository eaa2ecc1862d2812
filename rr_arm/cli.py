"""The ``rr-arm`` command line: it parses, runs a command, and reports.

Each command is a module of rr_arm.commands that declares itself (a
Command: its options, its outputs and what it runs); COMMANDS lists them.
Every output a command declares is checked before any work. Exit status: 0
on success, 2 for bad input (one line naming the field), 1 for an internal
error, 3 when the controller lost its driver, 130 when interrupted and 143
when terminated. Every message is one line on stderr.
"""

import argparse
import logging
import os
import signal
import sys

from rr_arm.commands import (
    animate,
    bench,
    compare,
    control,
    diagram,
    driver,
    margins,
    reproduce,
    simulate,
    sweep,
)
from rr_arm.commands.common import FlagError, Outputs, add_scenario_options

# The commands, in the order ``rr-arm --help`` lists them.
COMMANDS = tuple(
    module.COMMAND
    for module in (
        simulate,
        reproduce,
        animate,
        compare,
        sweep,
        bench,
        margins,
        diagram,
        driver,
        control,
    )
)

EXIT_OK = 0
EXIT_INTERNAL_ERROR = 1
EXIT_BAD_INPUT = 2
EXIT_LINK_LOST = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
EXIT_BROKEN_PIPE = 141

_EPILOG = """\
exit status:
  0  success
  1  internal error (a bug: please report it)
  2  bad input: the message names the field and the allowed range, or a
     simulation that cannot go on (it names the simulated time and the cause)
  3  the link was lost: `control` had no status within lcm.startup_timeout,
     or no new one within lcm.status_timeout, or another driver or
     controller is on its channels
  130  interrupted (Ctrl-C); no partial file is left
  141  the reader of the output went away (e.g. `| head`)
  143  terminated (SIGTERM); no partial file is left
"""


class _UsageError(Exception):
    """An argument the parser refuses; reported in one line, not with the usage."""


class _Terminated(BaseException):
    """SIGTERM, raised where the program is so that every temporary file is removed."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _UsageError(f"{message} (see {self.prog} --help)")


def make_parser():
    """The ``rr-arm`` parser: one subcommand per entry of COMMANDS."""
    parser = _Parser(
        prog="rr-arm",
        description="TVLQR tracking for an arm of your own (the report's 2R by default), "
        "on Drake's systems framework.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    subparsers = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=_Parser
    )
    for command in COMMANDS:
        subparser = subparsers.add_parser(
            command.name,
            help=command.help,
            description=command.description,
            epilog=_EPILOG + command.epilog,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        if command.takes_scenario:
            add_scenario_options(subparser)
        command.add_options(subparser)
        subparser.set_defaults(command_spec=command)
    return parser


def _run(args, outputs):
    from rr_arm.model_xacro import trusting_xacro

    command = args.command_spec
    outputs.check(command, args)
    with trusting_xacro(getattr(args, "trust_xacro", False)):
        command.run(args, outputs)


def _error(message):
    # One line, always: a message that spans lines is joined.
    print("rr-arm: " + " ".join(str(message).split()), file=sys.stderr)


def main(argv=None):
    """Runs the command line and returns its exit status."""
    parser = make_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as e:
        _error(f"error: {e}")
        return EXIT_BAD_INPUT
    from rr_arm.errors import RrArmError
    from rr_arm.files import OutputError
    from rr_arm.lcm_link import LinkLost

    # Drake's warnings (e.g. about a model's inertias) would print lines of
    # their own; the errors they lead to are reported here, in one.
    logging.getLogger("drake").setLevel(logging.CRITICAL)
    outputs = Outputs(args)

    def terminate(signum, frame):
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        _run(args, outputs)
    except FlagError as e:
        _error(f"error: {e}")
        return EXIT_BAD_INPUT
    except OutputError as e:
        flag = outputs.flag(e.path)
        _error(f"error: {flag + ': ' if flag else ''}{e}")
        return EXIT_BAD_INPUT
    except LinkLost as e:
        _error(str(e))
        return EXIT_LINK_LOST
    except RrArmError as e:
        _error(f"error: {e}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _error("interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader of our output went away (e.g. `| head`): stop quietly.
        # Python would report the failed flush at exit, so stdout goes nowhere.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except _Terminated:
        _error("terminated")
        return EXIT_TERMINATED
    except (Exception, SystemExit) as e:
        # SystemExit too: a failed assertion inside Drake ends in one.
        text = str(e).strip()
        first_line = text.splitlines()[0] if text else ""
        _error(f"internal error: {type(e).__name__}: {first_line}")
        return EXIT_INTERNAL_ERROR
    finally:
        signal.signal(signal.SIGTERM, previous)
    return EXIT_OK


def console_main():
    sys.exit(main())
