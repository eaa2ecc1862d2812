"""What the commands share: how a command declares itself, its outputs, the scenario options.

A command is a ``Command``: its name and help, a function that adds its
options to its parser, the ``Output``s it writes (each named by one of its
options), and the function that runs it. rr_arm.cli checks every declared
output before any work (``Outputs``) and maps what goes wrong to an exit
status and one line on stderr.
"""

import contextlib
import dataclasses
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from rr_arm.files import check_output_folder, check_output_path


@dataclasses.dataclass(frozen=True)
class Output:
    """A file or folder that a command writes, named by one of its options.

    Attributes:
        option: the option that names it, e.g. "--output".
        kind: "file" (written whole, atomically), "appended" (a file added
            to and resumed, e.g. a sweep's results) or "folder" (files
            written into it).
        names: for a folder, the files the command writes there; for a
            file, a name it may have (its suffix one the command takes).
        suffixes: the suffixes a file may end in; empty for any.
    """

    option: str
    kind: str
    names: tuple = ()
    suffixes: tuple = ()

    @property
    def dest(self):
        """The argparse destination of the option."""
        return self.option.lstrip("-").replace("-", "_")


@dataclasses.dataclass(frozen=True)
class Command:
    """An ``rr-arm`` command, declared in one module.

    Attributes:
        name: the command, e.g. "simulate".
        doc: its module's docstring: the first line is its one line in
            ``rr-arm --help``, the rest the description of ``rr-arm NAME
            --help``.
        add_options: adds the command's own options to its parser.
        run: runs it: ``run(args, outputs)``, with the parsed arguments and
            the checked Outputs.
        outputs: the Outputs it writes.
        takes_scenario: whether it takes the --scenario-* options.
        epilog: more help text, after the exit statuses.
    """

    name: str
    doc: str
    add_options: Callable
    run: Callable
    outputs: tuple = ()
    takes_scenario: bool = True
    epilog: str = ""

    @property
    def help(self):
        """The first line of the docstring."""
        return self.doc.strip().splitlines()[0]

    @property
    def description(self):
        """The docstring after its first line, as one paragraph."""
        return " ".join(self.doc.strip().splitlines()[1:]).strip()


class FlagError(Exception):
    """An option's value that the command refuses: ``--flag: message``."""

    def __init__(self, flag, message):
        super().__init__(f"{flag}: {message}")


class Outputs:
    """The files a command will write, each with the option that named it.

    Checked before any work: each must be writable as a regular file and must
    not be one of the command's inputs. An OutputError from the library is
    reported with its option.
    """

    def __init__(self, args):
        self._inputs = [Path(args.scenario_file)] if getattr(args, "scenario_file", None) else []
        self._flags = {}
        # Every file the command writes: key → (path, option).
        self._files = {}

    def check(self, command, args):
        """Checks every Output that ``command`` declares and ``args`` names."""
        for output in command.outputs:
            path = getattr(args, output.dest, None)
            if path is None:
                continue
            if output.kind == "folder":
                self.add_folder(path, output.option, output.names)
            else:
                self.add(path, output.option, in_place=output.kind == "appended")
            if output.suffixes and Path(path).suffix.lower() not in output.suffixes:
                raise FlagError(
                    output.option,
                    f"must end in {_listed(output.suffixes)}, got {Path(path).name}",
                )

    def add(self, path, flag, *, in_place=False):
        """Checks a file the command writes (appends to, ``in_place``); returns its Path."""
        path = Path(path)
        _check_resolvable(path, flag)
        key = _same_file_key(path)
        if key in self._files and self._files[key][1] != flag:
            raise FlagError(
                flag, f"{path} is also {self._files[key][1]}; give each output a file of its own"
            )
        self._files[key] = (path, flag)
        self._flags[key] = flag
        self._check_not_input(path, flag)
        try:
            check_output_path(path, in_place=in_place)
        except Exception as e:
            raise FlagError(flag, str(e)) from None
        return path

    def add_folder(self, path, flag, names=()):
        """Checks a folder that the command writes files into, and the ``names`` it writes there.

        The folder may not exist yet (the command makes it).
        """
        path = Path(path)
        _check_resolvable(path, flag)
        self._flags[_same_file_key(path)] = flag
        try:
            check_output_folder(path)
        except Exception as e:
            raise FlagError(flag, str(e)) from None
        for name in names:
            self._check_not_input(path / name, flag)
            self._files.setdefault(_same_file_key(path / name), (path / name, flag))
            if path.is_dir():
                self.add(path / name, flag)

    def check_scenario(self, scenario):
        """Refuses an output that is one of ``scenario``'s model files (arm.model, plant_model)."""
        for field_name, model in (
            ("arm.model", scenario.arm.model),
            ("plant_model", scenario.plant_model),
        ):
            if model is None or model.startswith("package://"):
                continue
            key = _same_file_key(Path(model))
            if key in self._files:
                path, flag = self._files[key]
                raise FlagError(flag, f"{path} is the scenario's {field_name}; write elsewhere")

    def _check_not_input(self, path, flag):
        for given in self._inputs:
            if _same_file_key(given) == _same_file_key(path):
                raise FlagError(flag, f"{path} is the scenario file; write elsewhere")

    def flag(self, path):
        """The option that named ``path`` or a folder it is in, or None."""
        path = Path(path)
        for candidate in (path, *path.parents):
            if _same_file_key(candidate) in self._flags:
                return self._flags[_same_file_key(candidate)]
        return None


def _listed(items):
    """ "a", "a or b", "a, b or c"."""
    return " or ".join([", ".join(items[:-1]), items[-1]] if len(items) > 1 else items)


def _check_resolvable(path, flag):
    """Refuses a path whose symbolic links loop (or that cannot be resolved at all)."""
    # Strict: Python 3.13's lenient resolve no longer raises on a loop. A
    # path that does not exist yet (an output to make) is no loop.
    try:
        os.path.realpath(path, strict=True)
    except FileNotFoundError:
        pass
    except (RuntimeError, OSError) as e:
        raise FlagError(flag, f"{path} cannot be resolved ({e}); name another file") from None


def _same_file_key(path):
    return str(path.resolve()) if path.exists() or path.parent.exists() else str(path)


def add_scenario_options(parser):
    """The --scenario-file, --scenario-name, --scenario-text and --trust-xacro options."""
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
    # On the command line, not in the scenario: a scenario from someone else
    # could say that it trusts itself.
    group.add_argument(
        "--trust-xacro",
        action="store_true",
        help="expand a xacro arm.model or plant_model, which runs the code the file holds: "
        "only for a file you trust (sets RR_ARM_TRUST_XACRO=1 for the run's processes)",
    )


def given_scenario(args):
    """Whether any --scenario-* option was given."""
    return args.scenario_file or args.scenario_name or args.scenario_text is not None


def load(args, outputs):
    """The scenario the arguments name; no output may be one of its model files."""
    from rr_arm.scenario import load_scenario

    scenario = load_scenario(
        name=args.scenario_name, filename=args.scenario_file, text=args.scenario_text
    )
    outputs.check_scenario(scenario)
    return scenario


def design(args, outputs):
    """The Design of the scenario the arguments name (rr_arm.design.make_design)."""
    from rr_arm.design import make_design

    return make_design(load(args, outputs))


@contextlib.contextmanager
def progress(desc, unit, *, total=None, stream=None):
    """Yields a progress callback: a bar on a terminal, plain lines elsewhere.

    On a terminal with a size, tqdm's bar, with the total and an ETA, shown
    at once and cleared when done. Elsewhere, ProgressLines: on a terminal
    without a size (a pseudo-terminal left at 0×0, where tqdm draws
    nothing), a line at once and every LINE_INTERVAL_TERMINAL seconds;
    where stderr is not a terminal (a CI log, a pipe), a line every
    LINE_INTERVAL_LOG seconds, so that a quick command writes none.

    The command's checks run before it, so that no message mixes with the
    bar. The callback takes a finished unit (any value); its
    ``start(total, done)`` sets the total and the units already done once
    the work knows them (a sweep's cases, those read back), and its
    ``set(done, total)`` both at once (an encoding's frames).
    """
    stream = sys.stderr if stream is None else stream
    if _sized_terminal(stream):
        from tqdm import tqdm

        bar = tqdm(desc=desc, unit=unit, total=total, leave=False, file=stream)
    else:
        terminal = _isatty(stream)
        interval = LINE_INTERVAL_TERMINAL if terminal else LINE_INTERVAL_LOG
        bar = ProgressLines(desc, unit, total, stream, interval=interval, at_once=terminal)
    try:
        yield _ProgressCallback(bar)
    finally:
        bar.close()


# How often progress is said as plain lines (s): on a terminal without a
# size, and in a log.
LINE_INTERVAL_TERMINAL = 2.0
LINE_INTERVAL_LOG = 5.0


def _sized_terminal(stream):
    """Whether ``stream`` is a terminal with a width: where tqdm draws its bar."""
    try:
        return stream.isatty() and os.get_terminal_size(stream.fileno()).columns > 0
    except (AttributeError, OSError, ValueError):
        return False


def _isatty(stream):
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


class _ProgressCallback:
    """The callback ``progress`` yields, on a tqdm bar or ProgressLines (the same interface)."""

    def __init__(self, bar):
        self._bar = bar

    def __call__(self, row=None):
        self._bar.update()

    def start(self, count, done=0):
        self._bar.reset(total=count)
        self._bar.update(done)

    def set(self, done, total):
        self._bar.total = total
        self._bar.update(done - self._bar.n)


class ProgressLines:
    """Progress as a plain line every ``interval`` seconds, formatted as tqdm formats its meter.

    The lines come from a thread of their own, so they keep coming while one
    unit takes long; ``at_once`` says the first at the start, and then one
    each time the total becomes known. ``close`` says a last line if any
    was said. It has the interface of the tqdm bar it stands in for:
    ``n``, ``total``, ``update``, ``reset``, ``close``.
    """

    FORMAT = "{desc}: {percentage:3.0f}% {n_fmt}/{total_fmt} {unit}s [{elapsed}<{remaining}]"
    FORMAT_UNKNOWN = "{desc}: {n_fmt} {unit}s [{elapsed}]"

    def __init__(self, desc, unit, total, stream, *, interval, at_once):
        self.desc, self.unit, self.total, self.n = desc, unit, total, 0
        self._stream, self._at_once = stream, at_once
        self._started = time.monotonic()
        self._said = False
        self._closed = threading.Event()
        if at_once:
            self._say()
        self._thread = threading.Thread(target=self._every, args=(interval,), daemon=True)
        self._thread.start()

    def update(self, n=1):
        self.n += n

    def reset(self, total=None):
        self.total, self.n = total, 0
        if self._at_once:
            self._say()

    def close(self):
        self._closed.set()
        self._thread.join()
        if self._said:
            self._say()

    def line(self):
        """The line said now."""
        from tqdm import tqdm

        return tqdm.format_meter(
            self.n,
            self.total,
            time.monotonic() - self._started,
            prefix=self.desc,
            unit=self.unit,
            bar_format=self.FORMAT if self.total else self.FORMAT_UNKNOWN,
        )

    def _every(self, interval):
        while not self._closed.wait(interval):
            self._say()

    def _say(self):
        self._said = True
        print(self.line(), file=self._stream, flush=True)


def add_markdown_option(parser, table):
    """The --markdown option of a command that writes the generated ``table`` of its page."""
    from rr_arm.tables import PAGES

    parser.add_argument(
        "--markdown",
        metavar=Path(PAGES[table]).name,
        help=f"rewrite the generated table between its markers in this Markdown file "
        f"({PAGES[table]})",
    )


def markdown_output(table):
    """The Output that the --markdown option of ``table`` names (add_markdown_option)."""
    from rr_arm.tables import PAGES

    return Output("--markdown", "file", names=(Path(PAGES[table]).name,))


def write_markdown(path, name, table):
    """Rewrites the generated table ``name`` in ``path`` (--markdown) with ``table``, if given."""
    from rr_arm.tables import write_block

    if path is not None:
        write_block(path, name, table)
        print(f"wrote the table in {path}")


def check_markdown(path, name):
    """Checks, before any work, that ``path`` (--markdown) holds the markers of table ``name``."""
    from rr_arm.errors import RrArmError
    from rr_arm.tables import generated_block

    if path is None:
        return
    try:
        generated_block(Path(path).read_text(encoding="utf-8"), name)
    except (OSError, UnicodeDecodeError) as e:
        raise FlagError("--markdown", f"{path} cannot be read ({e})") from None
    except RrArmError as e:
        raise FlagError("--markdown", f"{path}: {e}") from None
