"""Run a parameter grid and/or Monte Carlo samples on every core or a Dask cluster.

Run the base scenario over a grid of values (--grid, every combination) and/or
random draws (--random, --samples per grid point, seeded), one process per
core or on a running Dask scheduler (--scheduler). Each case's metrics go to
--output as it finishes; a rerun skips the cases already there. Keys are
dotted scenario paths; a number for controller.Q, R or Qf means that number
times I. Cases run the compiled law unless the scenario names
controller.implementation.
"""

import concurrent.futures
import math
import re
import threading
import time

from pydrake.common.yaml import yaml_load

from rr_arm.commands.common import Command, FlagError, Output, load, progress
from rr_arm.executors import default_executor, shut_down, stop_executor
from rr_arm.limits import MAX_CASES, SCHEDULER_TIMEOUT, max_workers, shown
from rr_arm.sweep import (
    Uniform,
    UniformRelative,
    Variations,
    plan_sweep,
    run_plan,
    summarize,
)


def add_options(parser):
    parser.add_argument(
        "--grid", action="append", metavar="KEY=V1,V2", help="grid values (repeatable)"
    )
    parser.add_argument(
        "--random",
        action="append",
        metavar="KEY=±P%",
        help="random variation: ±P%% or U(low,high) (repeatable)",
    )
    parser.add_argument("--samples", type=int, default=0, help="random draws per grid point")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random draws (default 0)")
    parser.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://host:8786"
    )
    parser.add_argument(
        "--output", metavar="sweep.csv", help="results CSV, appended to and resumed"
    )
    parser.add_argument(
        "--plot", metavar="FILE.png", help="draw the trade-off or the final-error histogram"
    )


def _parse_grid(items):
    grid = {}
    for item in items or []:
        key, _, values = item.partition("=")
        if not key or not values:
            raise FlagError("--grid", f"expected KEY=V1,V2,…, got {shown(item)}")
        try:
            parsed = yaml_load(data=f"[{values}]")
        except Exception:
            raise FlagError(f"--grid {key}", f"cannot read the values {shown(values)}") from None
        grid[key] = parsed
    return grid


def _parse_random(items):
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
                raise FlagError(f"--random {key}", f"U(low, high) needs low < high, got {spec}")
            random[key] = Uniform(low, high)
        else:
            raise FlagError("--random", f"expected KEY=±P% or KEY=U(low,high), got {shown(item)}")
    return random


def run(args, outputs):
    if args.seed < 0:
        raise FlagError("--seed", f"must be a whole number ≥ 0, got {args.seed}")
    if not 0 <= args.samples <= MAX_CASES:
        raise FlagError("--samples", f"must lie in [0, {MAX_CASES}], got {args.samples}")
    if args.workers is not None and not 1 <= args.workers <= max_workers():
        raise FlagError(
            "--workers", f"must lie in [1, {max_workers()}] on this machine, got {args.workers}"
        )
    variations = Variations(
        grid=_parse_grid(args.grid), random=_parse_random(args.random), samples=args.samples
    )
    base = load(args, outputs)
    # Every check before the progress bar starts, so that no message mixes with it.
    plan = plan_sweep(base, variations, seed=args.seed)
    client = None
    if args.scheduler:
        client = _dask_client(args.scheduler)
        executor = client.get_executor()
    else:
        executor = default_executor(args.workers)
    start = time.perf_counter()
    try:
        read_back = 0
        with progress("sweep", "case") as update:

            def started(count, done):
                nonlocal read_back
                read_back = done
                update.start(count, done)

            rows = run_plan(
                plan, executor=executor, results=args.output, progress=update, started=started
            )
    except BaseException:
        # Ctrl-C or SIGTERM: end the workers now, not after their cases.
        if client is not None:
            _quiet_dask()
        stop_executor(executor)
        raise
    finally:
        _shut_down(executor, client)
    seconds = time.perf_counter() - start
    summary = summarize(
        rows, variations, seconds=seconds, nominal=_nominal(base), read_back=read_back
    )
    print("\n".join(summary))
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
    match = re.fullmatch(_SCHEDULER_ADDRESS, address)
    if not match or not 1 <= int(match["port"]) <= 65535:
        raise FlagError(
            "--scheduler",
            f"must be an address like tcp://host:8786 (tcp, tls, ws or wss; port in "
            f"[1, 65535]), got {shown(address)}",
        )
    try:
        from dask.distributed import Client
    except ImportError:
        raise FlagError("--scheduler", "needs Dask: pip install 'rr_arm[distributed]'") from None
    try:
        return _connected(Client, address)
    except (OSError, TimeoutError) as e:
        raise FlagError(
            "--scheduler",
            f"cannot reach {address} within {SCHEDULER_TIMEOUT:g} s: no Dask scheduler "
            f"answered ({type(e).__name__})",
        ) from None
    except (ValueError, TypeError) as e:
        # Dask's own parsing of the address (UnicodeError for a bad host name is a ValueError).
        raise FlagError("--scheduler", f"{shown(address)} is not an address: {e}") from None


def _connected(Client, address):
    """``Client(address)``; TimeoutError once SCHEDULER_TIMEOUT has passed without one.

    Dask's own timeout bounds the TCP connection, not the handshake after
    it: a peer that accepts the connection and never answers would hold the
    Client for ever. So the Client is made in a thread of its own and given
    up on at the deadline; the thread is a daemon, which the exit ends.
    """
    made = concurrent.futures.Future()

    def connect():
        try:
            made.set_result(Client(address, timeout=SCHEDULER_TIMEOUT))
        except BaseException as e:
            made.set_exception(e)

    threading.Thread(target=connect, name="dask-client", daemon=True).start()
    try:
        return made.result(timeout=SCHEDULER_TIMEOUT)
    except concurrent.futures.TimeoutError:
        raise TimeoutError from None


def _quiet_dask():
    """Keeps Dask's and tornado's loggers from printing the shutdown of an interrupted client.

    Cancelling its futures and closing it races its own callbacks, which
    then log tracebacks that say nothing to a user who asked to stop.
    """
    import logging

    for name in ("distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _shut_down(executor, client):
    shut_down(executor, wait=False)
    if client is not None:
        client.close()


def _nominal(base):
    """The base scenario's own run's metrics, for the transients the summary counts; or None."""
    from rr_arm.errors import RrArmError
    from rr_arm.run import simulate

    try:
        return simulate(base).metrics()
    except RrArmError:
        return None


def _plot_sweep(rows, variations, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rr_arm.files import atomic_output
    from rr_arm.study_plots import plot_sweep

    fig = plot_sweep(rows, variations)
    with atomic_output(path) as temporary:
        fig.savefig(temporary, dpi=150)
    plt.close(fig)


# The files and folders it writes, each named by one of its options.
OUTPUTS = (
    Output("--output", "appended", names=("sweep.csv",)),
    Output("--plot", "file", names=("sweep.png",), suffixes=(".png", ".svg", ".pdf")),
)

COMMAND = Command(
    "sweep",
    __doc__,
    add_options,
    run,
    OUTPUTS,
    epilog="\nexamples:\n  rr-arm sweep --grid controller.R=0.01,0.1,1,10 --output sweep.csv\n"
    "  rr-arm sweep --random plant_link_lengths=±10% --samples 200 \\\n"
    "      --output mc.csv --plot mc.png\n",
)
