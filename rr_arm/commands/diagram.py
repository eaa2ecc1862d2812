"""Write the closed-loop diagram as Graphviz DOT and SVG.

Write a scenario's closed-loop diagrams (kinematic and dynamic arm) as
Graphviz DOT (GetGraphvizString) and, where graphviz's dot is installed, their
SVG. Without scenario options, the report's.
"""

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


# The files and folders it writes, each named by one of its options.
OUTPUTS = (
    Output(
        "--output-dir",
        "folder",
        names=tuple(f"{stem}.{suffix}" for stem in DRAWINGS for suffix in ("dot", "svg")),
    ),
)

COMMAND = Command(
    "diagram",
    __doc__,
    add_options,
    run,
    OUTPUTS,
    epilog=f"\nfiles: {', '.join(f'{stem}.dot' for stem in DRAWINGS)} and their SVG\n",
)
