"""What the commands share: how a command declares itself, its outputs, the scenario options.

A command is a ``Command``: its name and help, a function that adds its
options to its parser, the ``Output``s it writes (each named by one of its
options), and the function that runs it. rr_arm.cli checks every declared
output before any work (``Outputs``) and maps what goes wrong to an exit
status and one line on stderr.
"""

import contextlib
import dataclasses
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
    try:
        path.resolve()
    except (RuntimeError, OSError) as e:
        raise FlagError(flag, f"{path} cannot be resolved ({e}); name another file") from None


def _same_file_key(path):
    return str(path.resolve()) if path.exists() or path.parent.exists() else str(path)


def add_scenario_options(parser):
    """The --scenario-file, --scenario-name and --scenario-text options."""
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
def progress(desc, unit, *, total=None):
    """Yields a progress callback; its bar, with the total and an ETA, shows at once.

    The command's checks run before it, so that no message mixes with the
    bar; it is cleared when done. The callback takes a finished unit (any
    value); its ``start(total, done)`` sets the total and the units already
    done once the work knows them (a sweep's cases, those read back).
    """
    from tqdm import tqdm

    bar = tqdm(desc=desc, unit=unit, total=total, leave=False, disable=None)

    def update(row=None):
        bar.update()

    def start(count, done=0):
        bar.reset(total=count)
        bar.update(done)

    update.start = start
    try:
        yield update
    finally:
        bar.close()


def add_markdown_option(parser, page):
    """The --markdown option of a command that writes a generated table of ``page``."""
    parser.add_argument(
        "--markdown",
        metavar=Path(page).name,
        help=f"rewrite the generated table between its markers in this Markdown file ({page})",
    )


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
