"""``rr-arm diagram``: the closed-loop diagrams as Graphviz DOT and SVG."""

import sys

from rr_arm.commands.common import Command, Output, given_scenario, load
from rr_arm.drawings import DRAWINGS, write_diagram_drawings


def add_options(parser):
    parser.add_argument("--output-dir", metavar="DIR", default="diagrams", help="default: diagrams")


def run(args, outputs):
    scenario = load(args, outputs) if given_scenario(args) else None
    written, rendered = write_diagram_drawings(args.output_dir, scenario)
    for path in written:
        print(f"wrote {path}")
    if not rendered:
        print("rr-arm: note: graphviz's dot is not installed; wrote the DOT only", file=sys.stderr)


COMMAND = Command(
    name="diagram",
    help="write the closed-loop diagram as Graphviz DOT and SVG",
    description="Write a scenario's closed-loop diagrams (kinematic and dynamic arm) "
    "as Graphviz DOT (GetGraphvizString): "
    + " and ".join(f"{stem}.dot" for stem in DRAWINGS)
    + ", and, where graphviz's dot is installed, their SVG. Without scenario options, "
    "the report's.",
    add_options=add_options,
    run=run,
    outputs=(
        Output(
            "--output-dir",
            "folder",
            names=tuple(f"{stem}.{suffix}" for stem in DRAWINGS for suffix in ("dot", "svg")),
        ),
    ),
)
