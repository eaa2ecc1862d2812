"""``rr-arm reproduce``: the report's runs, its figures, ``metrics.csv`` and each run's CSV."""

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


COMMAND = Command(
    name="reproduce",
    help="run the report's cases and write its figures, metrics.csv and each run's CSV",
    description="Run report (R = I), report_low_r (R = 0.1 I) and model_uncertainty "
    "(0.55/0.45 m arm, 0.5/0.5 m model), and report and report_low_r on the dynamic "
    f"arm; print their metrics, and write {', '.join(FIGURES)} (PNG and SVG), "
    "metrics.csv and run_<run>.csv.",
    add_options=add_options,
    run=run,
    outputs=(Output("--output-dir", "folder", names=output_names()),),
    takes_scenario=False,
)
