"""Graphviz drawings of the closed-loop diagram, for ``diagrams/``."""

import re
import shutil
import subprocess
from pathlib import Path

from rr_arm.diagram import build_closed_loop
from rr_arm.errors import RrArmError
from rr_arm.files import atomic_output, write_text_atomically
from rr_arm.scenario import load_scenario

DOT_NAME = "closed_loop.dot"
SVG_NAME = "closed_loop.svg"

# Drake names graph nodes after system ids, which depend on how many systems the
# process made before, and lists edges in an order that follows memory
# addresses. Renumbering the ids in order of appearance and sorting the edges
# makes the DOT the same in every process.
_SYSTEM_ID = re.compile(r"(?<=\bdigraph _)\d+|(?<=\bcluster)\d+|\bs\d+(?=\b)")
_EDGE = re.compile(r"^s\d+:\S+ -> s\d+:\S+$")


def normalize_graphviz(dot):
    """Renumbers Drake's system ids in ``dot`` in order of appearance and sorts the edges."""
    numbers = {}

    def renumber(match):
        token = match.group(0)
        prefix, digits = ("s", token[1:]) if token.startswith("s") else ("", token)
        return prefix + str(numbers.setdefault(digits, len(numbers)))

    lines = _SYSTEM_ID.sub(renumber, dot).split("\n")
    edges = sorted(line for line in lines if _EDGE.match(line))
    if edges:
        first = next(i for i, line in enumerate(lines) if _EDGE.match(line))
        rest = [line for line in lines if not _EDGE.match(line)]
        lines = rest[:first] + edges + rest[first:]
    return "\n".join(lines)


def closed_loop_dot(scenario=None):
    """The closed-loop diagram's Graphviz DOT (``GetGraphvizString``), ids renumbered."""
    scenario = scenario or load_scenario(name="report")
    return normalize_graphviz(build_closed_loop(scenario).diagram.GetGraphvizString())


def write_diagram_drawings(output_dir):
    """Writes the DOT and, where graphviz's ``dot`` is installed, an SVG.

    Returns:
        (written paths, whether the SVG was rendered).
    """
    output_dir = Path(output_dir)
    if output_dir.exists() and not output_dir.is_dir():
        raise RrArmError(f"--output-dir: {output_dir} exists and is not a directory")
    output_dir.mkdir(parents=True, exist_ok=True)
    dot = closed_loop_dot()
    write_text_atomically(output_dir / DOT_NAME, dot, field_name="--output-dir")
    written = [output_dir / DOT_NAME]
    dot_program = shutil.which("dot")
    if dot_program is None:
        return written, False
    with atomic_output(output_dir / SVG_NAME, field_name="--output-dir") as temporary:
        subprocess.run(
            [dot_program, "-Tsvg", "-o", str(temporary)], input=dot, text=True, check=True
        )
    written.append(output_dir / SVG_NAME)
    return written, True
