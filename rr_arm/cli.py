"""The ``rr-arm`` command line: it parses, runs a library function, and reports.

Exit status: 0 on success, 2 for bad input (one line naming the field), 1 for
an internal error, 130 when interrupted and 143 when terminated. Every
message is one line on stderr.
"""

import argparse
import contextlib
import logging
import os
import signal
import sys
from pathlib import Path

EXIT_OK = 0
EXIT_INTERNAL_ERROR = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
EXIT_BROKEN_PIPE = 141
# The image formats a plot is written in.
PLOT_SUFFIXES = (".png", ".svg", ".pdf")

_EPILOG = """\
exit status:
  0  success
  1  internal error (a bug: please report it)
  2  bad input: the message names the field and the allowed range, or a
     simulation that cannot go on (it names the simulated time and the cause)
  130  interrupted (Ctrl-C); no partial file is left
  141  the reader of the output went away (e.g. `| head`)
  143  terminated (SIGTERM); no partial file is left
"""


class _UsageError(Exception):
    """An argument the parser refuses; reported in one line, not with the usage."""


class _Terminated(BaseException):
    """SIGTERM, raised where the program is so that every temporary file is removed."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _UsageError(f"{message} (see {self.prog} --help)")


class _Outputs:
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

    def add(self, path, flag, *, in_place=False):
        """Checks a file the command writes (appends to, ``in_place``); returns its Path."""
        from rr_arm.files import check_output_path

        path = Path(path)
        key = _same_file_key(path)
        if key in self._files and self._files[key][1] != flag:
            raise _FlagError(
                flag, f"{path} is also {self._files[key][1]}; give each output a file of its own"
            )
        self._files[key] = (path, flag)
        self._flags[key] = flag
        self._check_not_input(path, flag)
        try:
            check_output_path(path, in_place=in_place)
        except Exception as e:
            raise _FlagError(flag, str(e)) from None
        return path

    def add_folder(self, path, flag, names=()):
        """Checks a folder that the command writes files into, and the ``names`` it writes there.

        The folder may not exist yet (the command makes it).
        """
        from rr_arm.files import check_output_folder

        path = Path(path)
        self._flags[_same_file_key(path)] = flag
        try:
            check_output_folder(path)
        except Exception as e:
            raise _FlagError(flag, str(e)) from None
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
                raise _FlagError(flag, f"{path} is the scenario's {field_name}; write elsewhere")

    def _check_not_input(self, path, flag):
        for given in self._inputs:
            if _same_file_key(given) == _same_file_key(path):
                raise _FlagError(flag, f"{path} is the scenario file; write elsewhere")

    def flag(self, path):
        """The option that named ``path`` or a folder it is in, or None."""
        path = Path(path)
        for candidate in (path, *path.parents):
            if _same_file_key(candidate) in self._flags:
                return self._flags[_same_file_key(candidate)]
        return None


class _FlagError(Exception):
    def __init__(self, flag, message):
        super().__init__(f"{flag}: {message}")


def _same_file_key(path):
    return str(path.resolve()) if path.exists() or path.parent.exists() else str(path)


def _command(commands, name, *, help, description, epilog=""):
    """A subcommand with the shared epilog and help format."""
    return commands.add_parser(
        name,
        help=help,
        description=description,
        epilog=_EPILOG + epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def _add_scenario_arguments(parser):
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


def _given_scenario(args):
    return args.scenario_file or args.scenario_name or args.scenario_text is not None


def _load(args, outputs):
    """The scenario the arguments name; no output may be one of its model files."""
    from rr_arm.scenario import load_scenario

    scenario = load_scenario(
        name=args.scenario_name, filename=args.scenario_file, text=args.scenario_text
    )
    outputs.check_scenario(scenario)
    return scenario


def _simulate(args, outputs):
    from rr_arm.simulation import simulate

    if args.output is not None:
        outputs.add(args.output, "--output")
    scenario = _load(args, outputs)
    result = simulate(scenario)
    metrics = result.metrics()
    name = args.scenario_name or ("report" if args.scenario_file is None else args.scenario_file)
    print(f"scenario {name}: {len(result.time)} samples over {result.time[-1]:g} s")
    print(f"  RMS error to reference  {metrics['rms_error_to_reference'] * 1e3:9.3f} mm")
    print(f"  RMS error to path       {metrics['rms_error_to_path'] * 1e3:9.3f} mm")
    print(f"  final error             {metrics['final_error'] * 1e3:9.3f} mm")
    print(f"  peak joint speed        {metrics['peak_joint_speed']:9.3f} rad/s")
    notes = [result.convergence_note(), result.margins and result.margins.note()]
    if notes[0] and notes[1] and notes[1] in notes[0]:
        notes.pop()
    for note in filter(None, notes):
        print(f"note: {note}")
    if args.output is not None:
        result.to_csv(args.output)
        print(f"wrote {args.output}")


def _margins(args, outputs):
    from rr_arm.margins import (
        control_periods,
        largest_stable_delay_samples,
        sampling_margins,
        scenario_schedule,
    )

    scenario = _load(args, outputs)
    schedule = scenario_schedule(scenario)
    margins = sampling_margins(
        schedule, control_period=scenario.controller.control_period, delay=scenario.sensor.delay
    )
    for line in margins.lines():
        print(line)
    print("control period (s)  largest stable delay (s)  (along the path / at the goal)")
    for period in control_periods(scenario.trajectory.knot_period):
        at = sampling_margins(schedule, control_period=period)
        goal = largest_stable_delay_samples(period * at.goal_rate)
        path = "unstable" if at.largest_stable_delay is None else f"{at.largest_stable_delay:.4g}"
        goal = "unstable" if goal < 0 else f"{goal * period:.4g}"
        print(f"  {period:<17.4g} {path:>10} / {goal}")


# The figures `rr-arm reproduce` writes (its help names them), each in FIGURE_FORMATS.
_REPRODUCE_FIGURES = (
    "figure2_configurations",
    "figure3_tracking",
    "figure_uncertainty",
    "figure_dynamic",
)


def _reproduce(args, outputs):
    from rr_arm.reproduce import FIGURE_FORMATS, RUNS, format_metrics_table, reproduce

    names = [f"{stem}.{suffix}" for stem in _REPRODUCE_FIGURES for suffix in FIGURE_FORMATS]
    names += ["metrics.csv", *(f"run_{run}.csv" for run, *_ in RUNS)]
    outputs.add_folder(args.output_dir, "--output-dir", names)
    rows, written = reproduce(args.output_dir)
    print(format_metrics_table(rows))
    print(f"wrote {len(written)} files to {args.output_dir}/:")
    for path in written:
        print(f"  {path.name}")


def _animate(args, outputs):
    from rr_arm.animation import ffmpeg_available, write_animation

    output = Path(args.output)
    if output.suffix.lower() not in (".gif", ".html"):
        raise _FlagError("--output", f"must end in .gif or .html, got {output.name}")
    if not 1 <= args.fps <= 120:
        raise _FlagError("--fps", f"must lie in [1, 120] frames per second, got {args.fps}")
    paths = [outputs.add(output, "--output")]
    if output.suffix.lower() == ".gif" and ffmpeg_available():
        paths.append(outputs.add(output.with_suffix(".mp4"), "--output (its .mp4)"))
    scenario = _load(args, outputs)
    for path in write_animation(scenario, paths, fps=args.fps, progress=_encoding_bar):
        print(f"wrote {path}")
    if len(paths) == 1 and output.suffix.lower() == ".gif":
        print("(no MP4: ffmpeg is not installed)")


def _encoding_bar(path):
    """A tqdm bar for encoding ``path``: a context manager yielding a (frame, total) callback."""
    from tqdm import tqdm

    @contextlib.contextmanager
    def bar():
        with tqdm(
            desc=f"encoding {path.name}", unit="frame", leave=False, disable=None
        ) as progress:

            def update(frame, total):
                progress.total = total
                progress.update(frame + 1 - progress.n)

            yield update

    return bar()


@contextlib.contextmanager
def _progress(desc, unit):
    """Yields a progress callback whose bar appears with the first finished unit.

    So an error before any unit is done (a bad scenario, a locked results
    file) prints alone on its line, not after a bar.
    """
    from tqdm import tqdm

    bar = None

    def update(row):
        nonlocal bar
        if bar is None:
            bar = tqdm(desc=desc, unit=unit, leave=False, disable=None)
        bar.update()

    try:
        yield update
    finally:
        if bar is not None:
            bar.close()


def _compare(args, outputs):
    from rr_arm.compare import compare, format_comparison, write_comparison
    from rr_arm.tables import RESULTS_TABLE, results_markdown, write_block

    if args.output is not None:
        outputs.add(args.output, "--output")
    _check_markdown(args.markdown, RESULTS_TABLE, outputs)
    # Checked once here, before the long loop (compare loads it again).
    _load(args, outputs)
    with _progress("compare", "run") as progress:
        rows = compare(
            name=args.scenario_name,
            filename=args.scenario_file,
            text=args.scenario_text,
            progress=progress,
        )
    print(format_comparison(rows))
    if args.output is not None:
        write_comparison(rows, args.output)
        print(f"wrote {args.output} ({len(rows)} rows)")
    if args.markdown is not None:
        write_block(args.markdown, RESULTS_TABLE, results_markdown(rows))
        print(f"wrote the table in {args.markdown}")


def _check_markdown(path, name, outputs):
    """Checks, before any work, that ``path`` (--markdown) holds the markers of table ``name``."""
    from rr_arm.errors import RrArmError
    from rr_arm.tables import generated_block

    if path is None:
        return
    outputs.add(path, "--markdown")
    try:
        generated_block(Path(path).read_text(encoding="utf-8"), name)
    except (OSError, UnicodeDecodeError) as e:
        raise _FlagError("--markdown", f"{path} cannot be read ({e})") from None
    except RrArmError as e:
        raise _FlagError("--markdown", f"{path}: {e}") from None


def _bench(args, outputs):
    from rr_arm.bench import format_benchmarks, run_benchmarks, write_json
    from rr_arm.tables import PERFORMANCE_TABLE, performance_markdown, write_block

    if args.json is not None:
        outputs.add(args.json, "--json")
    _check_markdown(args.markdown, PERFORMANCE_TABLE, outputs)
    if args.quick and args.markdown is not None:
        raise _FlagError(
            "--markdown", "takes a full run's numbers, not a --quick smoke run's; drop --quick"
        )
    for flag, value in (("--repeats", args.repeats), ("--cold-starts", args.cold_starts)):
        if not 1 <= value <= 1000:
            raise _FlagError(flag, f"must lie in [1, 1000], got {value}")
    repeats, cold_starts = (2, 1) if args.quick else (args.repeats, args.cold_starts)
    report = run_benchmarks(repeats=repeats, cold_starts=cold_starts, quick=args.quick)
    print(format_benchmarks(report))
    if args.json is not None:
        write_json(report, args.json)
        print(f"wrote {args.json}")
    if args.markdown is not None:
        write_block(args.markdown, PERFORMANCE_TABLE, performance_markdown(report))
        print(f"wrote the table in {args.markdown}")


def _parse_grid(items):
    from pydrake.common.yaml import yaml_load

    grid = {}
    for item in items or []:
        key, _, values = item.partition("=")
        if not key or not values:
            raise _FlagError("--grid", f"expected KEY=V1,V2,…, got {_shown(item)}")
        try:
            parsed = yaml_load(data=f"[{values}]")
        except Exception:
            raise _FlagError(f"--grid {key}", f"cannot read the values {_shown(values)}") from None
        grid[key] = parsed
    return grid


def _parse_random(items):
    import math
    import re

    from rr_arm.sweep import Uniform, UniformRelative

    number = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
    random = {}
    for item in items or []:
        key, _, spec = item.partition("=")
        relative = re.fullmatch(rf"(?:±|\+-|\+/-)({number})%", spec.strip())
        uniform = re.fullmatch(rf"U\(({number}),({number})\)", spec.replace(" ", ""))
        if key and relative:
            random[key] = UniformRelative(float(relative.group(1)) / 100.0)
        elif key and uniform:
            low, high = float(uniform.group(1)), float(uniform.group(2))
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise _FlagError(f"--random {key}", f"U(low, high) needs low < high, got {spec}")
            random[key] = Uniform(low, high)
        else:
            raise _FlagError("--random", f"expected KEY=±P% or KEY=U(low,high), got {_shown(item)}")
    return random


def _sweep(args, outputs):
    import time

    from rr_arm.limits import MAX_CASES, max_workers
    from rr_arm.sweep import (
        Variations,
        check_sweep,
        check_variations,
        default_executor,
        stop_executor,
        summarize,
        sweep,
    )

    if args.output is not None:
        outputs.add(args.output, "--output", in_place=True)
    if args.plot is not None:
        outputs.add(args.plot, "--plot")
        if Path(args.plot).suffix.lower() not in PLOT_SUFFIXES:
            raise _FlagError(
                "--plot", f"must end in {', '.join(PLOT_SUFFIXES)}, got {Path(args.plot).name}"
            )
    if args.seed < 0:
        raise _FlagError("--seed", f"must be a whole number ≥ 0, got {args.seed}")
    if not 0 <= args.samples <= MAX_CASES:
        raise _FlagError("--samples", f"must lie in [0, {MAX_CASES}], got {args.samples}")
    if args.workers is not None and not 1 <= args.workers <= max_workers():
        raise _FlagError(
            "--workers", f"must lie in [1, {max_workers()}] on this machine, got {args.workers}"
        )
    variations = Variations(
        grid=_parse_grid(args.grid), random=_parse_random(args.random), samples=args.samples
    )
    check_variations(variations)
    base = _load(args, outputs)
    # Every check before the progress bar starts, so that no message mixes with it.
    check_sweep(base, variations, seed=args.seed)
    client = None
    if args.scheduler:
        client = _dask_client(args.scheduler)
        executor = client.get_executor()
    else:
        executor = default_executor(args.workers)
    start = time.perf_counter()
    try:
        with _progress("sweep", "case") as progress:
            rows = sweep(
                base,
                variations,
                executor=executor,
                seed=args.seed,
                results=args.output,
                progress=progress,
            )
    except BaseException:
        # Ctrl-C or SIGTERM: end the workers now, not after their cases.
        stop_executor(executor)
        raise
    finally:
        _shut_down(executor, client)
    print("\n".join(summarize(rows, variations, seconds=time.perf_counter() - start)))
    if args.output is not None:
        print(f"wrote {args.output}")
    ok = [row for row in rows if row["status"] == "ok"]
    if args.plot is not None and ok:
        _plot_sweep(ok, variations, args.plot)
        print(f"wrote {args.plot}")


# A scheduler's address: a protocol that reaches another machine, a host name
# (dot-separated labels), an IPv4 or a bracketed IPv6 address, and the port,
# which Dask needs.
_SCHEDULER_ADDRESS = (
    r"(tcp|tls|ws|wss)://([A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*|\[[0-9A-Fa-f:.]+\]):(?P<port>\d+)"
)


def _dask_client(address):
    import re

    from rr_arm.limits import SCHEDULER_TIMEOUT

    match = re.fullmatch(_SCHEDULER_ADDRESS, address)
    if not match or not 1 <= int(match["port"]) <= 65535:
        raise _FlagError(
            "--scheduler",
            f"must be an address like tcp://host:8786 (tcp, tls, ws or wss; port in "
            f"[1, 65535]), got {_shown(address)}",
        )
    try:
        from dask.distributed import Client
    except ImportError:
        raise _FlagError("--scheduler", "needs Dask: pip install 'rr_arm[distributed]'") from None
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError) as e:
        raise _FlagError(
            "--scheduler",
            f"cannot reach {address} within {SCHEDULER_TIMEOUT:g} s ({type(e).__name__})",
        ) from None
    except (ValueError, TypeError) as e:
        # Dask's own parsing of the address (UnicodeError for a bad host name is a ValueError).
        raise _FlagError("--scheduler", f"{_shown(address)} is not an address: {e}") from None


def _shut_down(executor, client):
    executor.shutdown(wait=False, cancel_futures=True)
    if client is not None:
        client.close()


def _plot_sweep(rows, variations, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rr_arm.files import atomic_output
    from rr_arm.plotting import plot_sweep

    fig = plot_sweep(rows, variations)
    with atomic_output(path) as temporary:
        fig.savefig(temporary, dpi=150)
    plt.close(fig)


def _diagram(args, outputs):
    from rr_arm.drawings import DRAWINGS, write_diagram_drawings

    names = [f"{stem}.{suffix}" for stem in DRAWINGS for suffix in ("dot", "svg")]
    outputs.add_folder(args.output_dir, "--output-dir", names)
    scenario = _load(args, outputs) if _given_scenario(args) else None
    written, rendered = write_diagram_drawings(args.output_dir, scenario)
    for path in written:
        print(f"wrote {path}")
    if not rendered:
        print("rr-arm: note: graphviz's dot is not installed; wrote the DOT only", file=sys.stderr)


def _shown(value):
    from rr_arm.limits import shown

    return shown(value)


def make_parser():
    parser = _Parser(
        prog="rr-arm",
        description="TVLQR tracking for an arm of your own (the report's 2R by default), "
        "on Drake's systems framework.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    commands = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=_Parser
    )
    simulate = _command(
        commands,
        "simulate",
        help="simulate one scenario; print its metrics and write its samples as CSV",
        description="Simulate one scenario, print its metrics, and write every sampled "
        "signal as CSV (for the 2R: time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2; "
        "for other arms the task coordinates and joints it has).",
    )
    _add_scenario_arguments(simulate)
    simulate.add_argument(
        "--output", metavar="run.csv", help="CSV file to write (written atomically)"
    )
    simulate.set_defaults(run=_simulate)

    reproduce = _command(
        commands,
        "reproduce",
        help="run the report's cases and write its figures, metrics.csv and each run's CSV",
        description="Run report (R = I), report_low_r (R = 0.1 I) and model_uncertainty "
        "(0.55/0.45 m arm, 0.5/0.5 m model), and report and report_low_r on the dynamic "
        "arm; print their metrics, and write figure2_configurations, figure3_tracking, "
        "figure_uncertainty and figure_dynamic (PNG and SVG), metrics.csv and "
        "run_<run>.csv.",
    )
    reproduce.add_argument(
        "--output-dir", metavar="DIR", default="figures", help="default: figures"
    )
    reproduce.set_defaults(run=_reproduce)

    animate = _command(
        commands,
        "animate",
        help="write a GIF (and an MP4 where ffmpeg is installed) of the arm following the path",
        description="Simulate one scenario and animate it with Drake's "
        "PlanarSceneGraphVisualizer in the task plane (an oblique view for a spatial task): "
        "the path, the tip's trail, the reference and the time. Writes an MP4 beside the GIF "
        "where ffmpeg is installed. An --output ending in .html is a Meshcat recording that "
        "plays offline in a browser.",
    )
    _add_scenario_arguments(animate)
    animate.add_argument(
        "--output",
        metavar="arm.gif",
        default="arm.gif",
        help="a .gif (and an .mp4 beside it), or an .html Meshcat recording (default: arm.gif)",
    )
    animate.add_argument(
        "--fps",
        type=int,
        default=25,
        help="frames per second, recorded and played (default 25: 40 ms frames, real time)",
    )
    animate.set_defaults(run=_animate)

    compare = _command(
        commands,
        "compare",
        help="compare every valid controller combination and Drake's differential IK",
        description="For R = I and R = 0.1 I, on the nominal arm and on a mismatched arm "
        "(0.55/0.45 m for the 2R, plant_model for others), run every valid combination of "
        "design_model, reference, feedforward and synthesis, plus Drake's "
        "DifferentialInverseKinematicsIntegrator along the same path; print the table and "
        "write it as CSV. The scenario options give the base scenario that each row "
        "overrides.",
    )
    _add_scenario_arguments(compare)
    compare.add_argument("--output", metavar="table.csv", help="CSV file to write")
    compare.add_argument(
        "--markdown",
        metavar="results.md",
        help="rewrite the generated table between its markers in this Markdown file "
        "(docs/results.md)",
    )
    compare.set_defaults(run=_compare)

    sweep = _command(
        commands,
        "sweep",
        help="run a parameter grid and/or Monte Carlo samples on every core or a Dask cluster",
        description="Run the base scenario over a grid of values (--grid, every "
        "combination) and/or random draws (--random, --samples per grid point, seeded), "
        "one process per core or on a running Dask scheduler (--scheduler). Each case's "
        "metrics go to --output as it finishes; a rerun skips the cases already there. "
        "Keys are dotted scenario paths; a number for controller.Q, R or Qf means that "
        "number times I. Cases run the compiled law unless the scenario names "
        "controller.implementation.",
        epilog="\nexamples:\n  rr-arm sweep --grid controller.R=0.01,0.1,1,10 --output sweep.csv\n"
        "  rr-arm sweep --random plant_link_lengths=±10% --samples 200 \\\n"
        "      --output mc.csv --plot mc.png\n",
    )
    _add_scenario_arguments(sweep)
    sweep.add_argument(
        "--grid", action="append", metavar="KEY=V1,V2", help="grid values (repeatable)"
    )
    sweep.add_argument(
        "--random",
        action="append",
        metavar="KEY=±P%",
        help="random variation: ±P%% or U(low,high) (repeatable)",
    )
    sweep.add_argument("--samples", type=int, default=0, help="random draws per grid point")
    sweep.add_argument("--seed", type=int, default=0, help="seed of the random draws (default 0)")
    sweep.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    sweep.add_argument(
        "--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://host:8786"
    )
    sweep.add_argument("--output", metavar="sweep.csv", help="results CSV, appended to and resumed")
    sweep.add_argument(
        "--plot", metavar="FILE.png", help="draw the trade-off or the final-error histogram"
    )
    sweep.set_defaults(run=_sweep)

    bench = _command(
        commands,
        "bench",
        help="time simulate, gain synthesis and the cold start against scipy and C loops",
        description="Time simulate(report) with both implementations, interleaved with the "
        "same closed loop in scipy (solve_ivp RK45, rtol 1e-6) and a bare C loop of the "
        "same ODE; the gain synthesis; a 200-case Monte Carlo; the cost's growth with knots "
        "and arms; and a fresh process from `import rr_arm` to the first simulate. Each is "
        "the median of the runs after a warm-up, with min and max. Needs scipy "
        "(pip install 'rr_arm[bench]').",
    )
    bench.add_argument("--json", metavar="out.json", help="also write the results as JSON")
    bench.add_argument(
        "--markdown",
        metavar="performance.md",
        help="rewrite the generated table between its markers in this Markdown file "
        "(docs/performance.md)",
    )
    bench.add_argument(
        "--repeats", type=int, default=9, help="timed runs per measurement (default 9)"
    )
    bench.add_argument("--cold-starts", type=int, default=7, help="fresh processes (default 7)")
    bench.add_argument("--quick", action="store_true", help="a smoke run: 2 repeats, 1 cold start")
    bench.set_defaults(run=_bench)

    margins = _command(
        commands,
        "margins",
        help="print how slowly and how late the sampled controller may act",
        description="Print the stability margins of a scenario's controller when it samples "
        "at a fixed rate on a delayed measurement: the largest stable control period, the "
        "largest stable delay at the scenario's period, and a table over periods that divide "
        "the knot period. Predicted from the gains at every held knot (rr_arm.margins); "
        "without scenario options, the report's.",
    )
    _add_scenario_arguments(margins)
    margins.set_defaults(run=_margins)

    diagram = _command(
        commands,
        "diagram",
        help="write the closed-loop diagram as Graphviz DOT and SVG",
        description="Write a scenario's closed-loop diagrams (kinematic and dynamic arm) "
        "as Graphviz DOT (GetGraphvizString): closed_loop.dot and "
        "dynamic_closed_loop.dot, and, where graphviz's dot is installed, their SVG. "
        "Without scenario options, the report's.",
    )
    _add_scenario_arguments(diagram)
    diagram.add_argument(
        "--output-dir", metavar="DIR", default="diagrams", help="default: diagrams"
    )
    diagram.set_defaults(run=_diagram)
    return parser


def _error(message):
    # One line, always: a message that spans lines is joined.
    print("rr-arm: " + " ".join(str(message).split()), file=sys.stderr)


def main(argv=None):
    """Runs the command line and returns its exit status."""
    parser = make_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as e:
        _error(f"error: {e}")
        return EXIT_BAD_INPUT
    from rr_arm.errors import RrArmError
    from rr_arm.files import OutputError

    # Drake's warnings (e.g. about a model's inertias) would print lines of
    # their own; the errors they lead to are reported here, in one.
    logging.getLogger("drake").setLevel(logging.CRITICAL)
    outputs = _Outputs(args)

    def terminate(signum, frame):
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        args.run(args, outputs)
    except _FlagError as e:
        _error(f"error: {e}")
        return EXIT_BAD_INPUT
    except OutputError as e:
        flag = outputs.flag(e.path)
        _error(f"error: {flag + ': ' if flag else ''}{e}")
        return EXIT_BAD_INPUT
    except RrArmError as e:
        _error(f"error: {e}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _error("interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader of our output went away (e.g. `| head`): stop quietly.
        # Python would report the failed flush at exit, so stdout goes nowhere.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except _Terminated:
        _error("terminated")
        return EXIT_TERMINATED
    except (Exception, SystemExit) as e:
        # SystemExit too: a failed assertion inside Drake ends in one.
        text = str(e).strip()
        first_line = text.splitlines()[0] if text else ""
        _error(f"internal error: {type(e).__name__}: {first_line}")
        return EXIT_INTERNAL_ERROR
    finally:
        signal.signal(signal.SIGTERM, previous)
    return EXIT_OK


def console_main():
    sys.exit(main())
