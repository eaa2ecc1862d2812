"""Drake's warnings and errors about a model, each one line that cites the user's file.

``drake_message`` makes one of Drake's messages a ``ModelWarning``: one line,
Drake's build paths cut, the line it cites being the line of the model's file
(what Drake parses keeps every element on its line: rr_arm.plant_source), of
its xacro expansion or of a file it includes. ``DrakeWarnings`` keeps Drake's
warnings while a model is parsed; ``show_model_warnings`` prints each once per
model and process, one given at several lines as one line listing them;
``model_error`` is Drake's error about a model as one line.
"""

import dataclasses
import logging
import os
import re
import sys

from rr_arm.caches import Cache
from rr_arm.errors import RrArmError
from rr_arm.limits import shown_text


@dataclasses.dataclass(frozen=True)
class ModelWarning:
    """One of Drake's messages about a model, in one line.

    Attributes:
        text: what Drake says, its build paths cut (drake_message).
        line: the line it cites, or None.
        place: where that line is, when not in the model's own file: " of
            its xacro expansion", " of FILE" (a file it includes); "".
    """

    text: str
    line: int | None = None
    place: str = ""

    @property
    def in_model(self):
        """Whether ``line`` is a line of the model's own text (its file's or its expansion's)."""
        return self.line is not None and self.place in ("", _EXPANSION)

    def __str__(self):
        if self.line is None:
            return self.text
        return f"{_lines([self.line])}{self.place}: {self.text}"


# Where Drake says its message is: "/arm.urdf:25: warning: …", "<literal-string>.urdf:25:
# error: …" for a model given as text.
_DRAKE_PLACE = re.compile(r"(?P<file>.+?):(?P<line>\d+): (?:warning|error): ")
# A path of Drake's own build ("bazel-out/k8-opt/bin/external/drake+/…/unit_inertia.h"),
# all but its file's name.
_BUILD_PATH = re.compile(r"\S*(?:bazel-out|_virtual_includes|external/drake)\S*/")
# Where a line of a xacro file's expansion is, for messages.
_EXPANSION = " of its xacro expansion"
# How many line numbers a grouped warning lists.
_LISTED_LINES = 8


def drake_message(text, *, source=None):
    """One of Drake's messages about ``source`` (a ModelSource, or None) as a ModelWarning.

    Drake says why on the lines after the first (an inertia's "do not
    satisfy the triangle inequality"), between the rows of a matrix, which
    are left out. A line of the text Drake parsed is the same line of the
    model's file (plant_source and drawing_source keep every line where it
    is), or of its xacro expansion.
    """
    first, *rest = text.strip().splitlines() or [""]
    kept = [first, *(part for part in rest if not part.strip().startswith("["))]
    line = _BUILD_PATH.sub("", " ".join(" ".join(kept).split()))
    match = _DRAKE_PLACE.match(line)
    if match is None:
        return ModelWarning(line)
    file, number, what = match["file"], int(match["line"]), line[match.end() :]
    if source is not None and _is_model_text(file, source):
        return ModelWarning(what, number, _EXPANSION if source.expanded else "")
    return ModelWarning(what, number, f" of {shown_text(_drake_path(file))}")


def _drake_path(file):
    # Drake writes an SDF file's absolute path with two or three slashes.
    return "/" + file.lstrip("/") if file.startswith("/") else file


def _is_model_text(file, source):
    if file.startswith("<"):
        return True
    own = source.filename or source.origin
    return own is not None and os.path.realpath(_drake_path(file)) == os.path.realpath(own)


def _lines(numbers):
    """ "line 25", or "lines 25, 31 and 40" (the first _LISTED_LINES, then how many more)."""
    numbers = sorted(set(numbers))
    if len(numbers) == 1:
        return f"line {numbers[0]}"
    listed = [str(number) for number in numbers[:_LISTED_LINES]]
    if len(numbers) > _LISTED_LINES:
        return f"lines {', '.join(listed)} and {len(numbers) - _LISTED_LINES} more"
    return f"lines {', '.join(listed[:-1])} and {listed[-1]}"


class DrakeWarnings(logging.Handler):
    """Drake's warnings while a model is parsed, kept instead of printed.

    Use as a context manager; ``messages`` holds each warning as a
    ModelWarning (drake_message).

    Args:
        source: the ModelSource Drake parses, whose lines the warnings cite.
    """

    def __init__(self, source=None):
        super().__init__(level=logging.WARNING)
        self.source = source
        self.messages = []

    def emit(self, record):
        self.messages.append(drake_message(record.getMessage(), source=self.source))

    def __enter__(self):
        logger = logging.getLogger("drake")
        self._saved = logger.level, logger.propagate
        logger.setLevel(logging.WARNING)
        logger.propagate = False
        logger.addHandler(self)
        return self

    def __exit__(self, *exc):
        logger = logging.getLogger("drake")
        logger.removeHandler(self)
        logger.setLevel(self._saved[0])
        logger.propagate = self._saved[1]
        return False


# The warnings printed, as (model name, text): bounded, a warning comes back
# only after this many others.
_shown_warnings = Cache("shown_model_warnings", size=4096)


def show_model_warnings(messages, *, name):
    """Prints each of Drake's warnings about a model once per process, in one line.

    ``messages`` are ModelWarnings. One that Drake gives at several lines
    (a friction attribute on every joint) is one line that lists them;
    printed once, it is not printed again for the model, from whichever of
    its plants (kinematic, dynamic, drawn) it comes.
    """
    grouped = {}
    for message in messages:
        grouped.setdefault((message.text, message.place), []).append(message.line)
    for (text, place), lines in grouped.items():
        if _shown_warnings.kept((name, text)):
            continue
        _shown_warnings.keep((name, text), True)
        numbers = [line for line in lines if line is not None]
        where = f"{_lines(numbers)}{place}: " if numbers else ""
        print(f"warning: arm.model: {shown_text(name)}: {where}{text}", file=sys.stderr)


def model_error(error, *, name, field_name="arm.model", doing="does not parse", source=None):
    """A one-line RrArmError for Drake's error about a model: its whole cause (drake_message).

    ``source`` is the ModelSource Drake parsed, whose lines the error cites.
    """
    text = str(error).strip() or type(error).__name__
    return RrArmError(
        f"{field_name}: {shown_text(name)} {doing}: {drake_message(text, source=source)}"
    )
