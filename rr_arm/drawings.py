"""Graphviz drawings of the closed-loop diagram, for ``diagrams/``."""

import importlib.metadata
import itertools
import re
import shutil
import subprocess
from pathlib import Path

from rr_arm.closed_loop import MakeClosedLoop
from rr_arm.design import make_design
from rr_arm.files import OutputError, atomic_output, write_text_atomically
from rr_arm.scenario import load_scenario

# File stem → the scenario text over the drawn scenario (``report`` by default)
# whose closed loop it draws.
DRAWINGS = {
    "closed_loop": None,
    "dynamic_closed_loop": "plant: dynamic",
}

# Drake names graph nodes after system ids, which depend on how many systems the
# process made before, and lists edges in an order that follows memory
# addresses. Renumbering the ids in order of appearance and sorting the edges
# makes the DOT the same in every process.
_SYSTEM_ID = re.compile(r"(digraph _|clusters|cluster|(?<![\w])s)(\d+)")
_EDGE = re.compile(r"^s\d+\w*:\S+ -> s\d+\w*:\S+( \[.*\])?;?$")
_DRAWN_BY = re.compile(r"// Drawn by rr-arm diagram with Drake (\S+)\.\n")
_CLUSTER = re.compile(r"^subgraph cluster(\d+)diagram \{")
_NODE = re.compile(r"^(s\w+) \[shape=")
_PORT = re.compile(r'PORT="(\w+)"[^>]*>([^<]*)</TD>')
_CONNECTION = re.compile(r"^(s\w+):(\w+):[ew] -> (s\w+):(\w+):[ew]", re.MULTILINE)


def normalize_graphviz(dot):
    """Renumbers Drake's system ids in ``dot`` in order of appearance and sorts the edges."""
    numbers = {}

    def renumber(match):
        prefix, digits = match.groups()
        return prefix + str(numbers.setdefault(digits, len(numbers)))

    lines = _SYSTEM_ID.sub(renumber, dot).split("\n")
    # Sort each run of edges where it stands: a run belongs to its subgraph.
    runs = itertools.groupby(lines, key=lambda line: bool(_EDGE.match(line)))
    return "\n".join(line for is_edge, run in runs for line in (sorted(run) if is_edge else run))


def closed_loop_dot(scenario=None):
    """A closed-loop diagram's Graphviz DOT (``GetGraphvizString``), ids renumbered.

    Its first line is a comment naming the Drake that drew it: Drake's own
    systems gain ports from one release to the next (a MultibodyPlant's
    list grew in 1.55), so only the same Drake draws the same DOT, while
    the wiring (``graphviz_wiring``) stays.
    """
    scenario = scenario or load_scenario(name="report")
    dot = MakeClosedLoop(make_design(scenario)).diagram.GetGraphvizString()
    return f"// Drawn by rr-arm diagram with Drake {drake_version()}.\n" + normalize_graphviz(dot)


def drake_version():
    """The installed Drake's version, e.g. ``1.51.1``."""
    return importlib.metadata.version("drake")


def dot_drake_version(dot):
    """The Drake version that drew ``dot`` (its first line's comment), or None."""
    match = _DRAWN_BY.match(dot)
    return match.group(1) if match else None


def graphviz_wiring(dot):
    """Each connection in a Drake DOT, as ``system.port -> system.port`` by name, sorted.

    Names, not Drake's port numbers: what is connected to what, whatever
    other ports a Drake release gives its systems.
    """
    names, ports, nodes = {}, {}, ()
    for line in dot.split("\n"):
        if match := _CLUSTER.match(line):
            # A diagram's exported ports are the nodes sNin and sNout.
            nodes = (f"s{match.group(1)}in", f"s{match.group(1)}out")
        elif match := _NODE.match(line):
            nodes = (match.group(1),)
        elif line.startswith("name="):
            for node in nodes:
                names.setdefault(node, line[len("name=") :])
        for port, label in _PORT.findall(line):
            ports[nodes[0], port] = label
    connections = []
    for a, pa, b, pb in _CONNECTION.findall(dot):
        source = f"{names.get(a, a)}.{ports.get((a, pa), pa)}"
        target = f"{names.get(b, b)}.{ports.get((b, pb), pb)}"
        connections.append(f"{source} -> {target}")
    return sorted(connections)


def drawing_dot(stem, scenario=None):
    """The DOT of one of DRAWINGS, over ``scenario`` (``report`` when None)."""
    base = scenario or load_scenario(name="report")
    return closed_loop_dot(load_scenario(base=base, text=DRAWINGS[stem]))


def drawing_svg(stem, scenario=None):
    """One of DRAWINGS as SVG text, rendered by graphviz's ``dot``; None where it cannot be.

    None where ``dot`` is missing, or fails (a broken or unconfigured
    graphviz, or one that takes more than 60 s), so that a notebook falls
    back to the DOT text. For a notebook: ``display(SVG(drawing_svg("closed_loop")))``.
    """
    dot_program = shutil.which("dot")
    if dot_program is None:
        return None
    try:
        svg = subprocess.run(
            [dot_program, "-Tsvg"],
            input=drawing_dot(stem, scenario),
            text=True,
            check=True,
            capture_output=True,
            timeout=60,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return svg if svg.lstrip().startswith(("<?xml", "<svg", "<!DOCTYPE")) else None


def write_diagram_drawings(output_dir, scenario=None):
    """Writes each of DRAWINGS of ``scenario`` as DOT and, where graphviz's ``dot`` is, SVG.

    Args:
        output_dir: the folder to write to (made if missing).
        scenario: the Scenario drawn; None for ``report``.

    Returns:
        (written paths, whether the SVGs were rendered).
    """
    output_dir = Path(output_dir)
    if output_dir.exists() and not output_dir.is_dir():
        raise OutputError(output_dir, "exists and is not a directory")
    output_dir.mkdir(parents=True, exist_ok=True)
    dot_program = shutil.which("dot")
    written = []
    for stem in DRAWINGS:
        dot = drawing_dot(stem, scenario)
        write_text_atomically(output_dir / f"{stem}.dot", dot)
        written.append(output_dir / f"{stem}.dot")
        if dot_program is None:
            continue
        with atomic_output(output_dir / f"{stem}.svg") as temporary:
            subprocess.run(
                [dot_program, "-Tsvg", "-o", str(temporary)], input=dot, text=True, check=True
            )
        written.append(output_dir / f"{stem}.svg")
    return written, dot_program is not None
