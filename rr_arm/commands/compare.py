"""Compare every valid controller combination and Drake's differential IK.

For R = I and R = 0.1 I, on the nominal arm and on a mismatched arm (0.55/0.45
m for the 2R, plant_model for others), run every valid combination of
design_model, reference, feedforward and synthesis, plus Drake's
DifferentialInverseKinematicsIntegrator along the same path; print the table
and write it as CSV. The scenario options give the base scenario that each row
overrides.
"""

from rr_arm.commands.common import (
    Command,
    Output,
    add_markdown_option,
    check_markdown,
    design,
    markdown_output,
    progress,
    write_markdown,
)
from rr_arm.compare import compare, comparison_size, format_comparison, write_comparison
from rr_arm.tables import RESULTS_TABLE, results_markdown


def add_options(parser):
    parser.add_argument("--output", metavar="table.csv", help="CSV file to write")
    add_markdown_option(parser, RESULTS_TABLE)


def run(args, outputs):
    check_markdown(args.markdown, RESULTS_TABLE)
    # Designed once here, before the long loop.
    base = design(args, outputs)
    with progress("compare", "run", total=comparison_size(base)) as update:
        rows = compare(base, progress=update)
    print(format_comparison(rows))
    write_markdown(args.markdown, RESULTS_TABLE, results_markdown(rows))
    if args.output is not None:
        write_comparison(rows, args.output)
        print(f"wrote {args.output} ({len(rows)} rows)")


# The files and folders it writes, each named by one of its options.
OUTPUTS = (Output("--output", "file", names=("table.csv",)), markdown_output(RESULTS_TABLE))

COMMAND = Command("compare", __doc__, add_options, run, OUTPUTS)
