"""Run the report's cases and write its figures, metrics.csv and each run's CSV.

Run report (R = I), report_low_r (R = 0.1 I) and model_uncertainty (0.55/0.45
m arm, 0.5/0.5 m model), and report and report_low_r on the dynamic arm;
print their metrics, and write the figures (PNG and SVG), metrics.csv and
run_<run>.csv.
"""

from rr_arm.commands.common import Command, Output
from rr_arm.reproduce import FIGURES, format_metrics_table, output_names, reproduce


def add_options(parser):
    parser.add_argument("--output-dir", metavar="DIR", default="figures", help="default: figures")


def run(args, outputs):
    rows, written = reproduce(args.output_dir)
    print(format_metrics_table(rows))
    print(f"wrote {len(written)} files to {args.output_dir}/:")
    for path in written:
        print(f"  {path.name}")


# The files and folders it writes, each named by one of its options.
OUTPUTS = (Output("--output-dir", "folder", names=output_names()),)

COMMAND = Command(
    "reproduce",
    __doc__,
    add_options,
    run,
    OUTPUTS,
    takes_scenario=False,
    epilog=f"\nfigures: {', '.join(FIGURES)}\n",
)
