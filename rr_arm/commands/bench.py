"""Time simulate, gain synthesis and the cold start against scipy and C loops.

Time simulate(report) with both implementations, interleaved with the same
closed loop in scipy (solve_ivp RK45, rtol 1e-6) and a bare C loop of the same
ODE; the gain synthesis; a 200-case Monte Carlo; the cost's growth with knots
and arms; and a fresh process from `import rr_arm` to the first simulate. Each
is the median of the runs after a warm-up, with min and max. Needs scipy (pip
install 'rr_arm[bench]').
"""

from rr_arm.commands.common import (
    Command,
    FlagError,
    Output,
    add_markdown_option,
    check_markdown,
    markdown_output,
    progress,
    write_markdown,
)
from rr_arm.tables import PERFORMANCE_TABLE, performance_markdown


def add_options(parser):
    parser.add_argument("--json", metavar="out.json", help="also write the results as JSON")
    add_markdown_option(parser, PERFORMANCE_TABLE)
    parser.add_argument(
        "--repeats", type=int, default=9, help="timed runs per measurement (default 9)"
    )
    parser.add_argument("--cold-starts", type=int, default=7, help="fresh processes (default 7)")
    parser.add_argument("--quick", action="store_true", help="a smoke run: 2 repeats, 1 cold start")
    parser.add_argument(
        "--blas-threads",
        type=int,
        default=1,
        metavar="N",
        help="the threads numpy's and scipy's BLAS may use, for every run (default 1: a "
        "multi-threaded BLAS spins on a loaded machine)",
    )


def run(args, outputs):
    from rr_arm.bench import STAGES, format_benchmarks, run_benchmarks, write_json

    check_markdown(args.markdown, PERFORMANCE_TABLE)
    if args.quick and args.markdown is not None:
        raise FlagError(
            "--markdown", "takes a full run's numbers, not a --quick smoke run's; drop --quick"
        )
    for flag, value, most in (
        ("--repeats", args.repeats, 1000),
        ("--cold-starts", args.cold_starts, 1000),
        ("--blas-threads", args.blas_threads, 256),
    ):
        if not 1 <= value <= most:
            raise FlagError(flag, f"must lie in [1, {most}], got {value}")
    repeats, cold_starts = (2, 1) if args.quick else (args.repeats, args.cold_starts)
    with progress("bench", "measurement", total=len(STAGES)) as update:
        report = run_benchmarks(
            repeats=repeats,
            cold_starts=cold_starts,
            quick=args.quick,
            progress=update,
            blas_threads=args.blas_threads,
        )
    print(format_benchmarks(report))
    if args.json is not None:
        write_json(report, args.json)
        print(f"wrote {args.json}")
    write_markdown(args.markdown, PERFORMANCE_TABLE, performance_markdown(report))


# The files and folders it writes, each named by one of its options.
OUTPUTS = (Output("--json", "file", names=("bench.json",)), markdown_output(PERFORMANCE_TABLE))

COMMAND = Command("bench", __doc__, add_options, run, OUTPUTS, takes_scenario=False)
