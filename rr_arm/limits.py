"""The bounds that keep the work of every input finite, in one place.

Each is enforced where its input is checked, by an error that names the
field and the bound; the README lists them all.
"""

import os
import reprlib

from rr_arm.errors import RrArmError

# A scenario file or text (bytes), and its values once YAML aliases are
# expanded (an alias "bomb" of a few hundred bytes can stand for billions).
MAX_SCENARIO_BYTES = 1_000_000
MAX_SCENARIO_VALUES = 100_000
# A model file (URDF, SDF, xacro) and a mesh file it names (bytes): read
# only if regular files, and no more than this.
MAX_MODEL_BYTES = 20_000_000
MAX_MESH_BYTES = 200_000_000
# A package.xml (bytes), read only if a regular file.
MAX_MANIFEST_BYTES = 1_000_000
# The search of ROS_PACKAGE_PATH for package.xml files: how many folders deep
# below each entry, and how many entries (files and folders) in all.
MAX_PACKAGE_SEARCH_DEPTH = 8
MAX_PACKAGE_SEARCH_ENTRIES = 100_000
# An SDF model's <include>s: how deep, and how many in all (a file that
# includes itself would recurse in Drake until its stack overflows).
MAX_INCLUDE_DEPTH = 8
MAX_INCLUDES = 100
# A trusted xacro file's expansion, in a child process: its wall time (s) and
# its address space (bytes).
MAX_XACRO_SECONDS = 30.0
MAX_XACRO_MEMORY = 1 << 30
# Values shown in a message are cut to this many characters.
MAX_SHOWN_CHARACTERS = 80

# The path: its joint path checked every millisecond (and solved every
# 5 ms for any arm but the 2R), so its duration is bounded; each knot
# solves an LQR.
MAX_PATH_DURATION = 120.0
MAX_KNOTS = 10_000
MIN_KNOT_PERIOD = 1e-3

# The simulation: samples are kept in memory; the integrator takes at least
# duration / min(max_step_size, knot_period) steps (the knots are events);
# a real-time rate paces the run to the wall clock.
MAX_SAMPLES = 1_000_000
MIN_LOG_PERIOD = 1e-4
MAX_STEPS = 1_000_000
MAX_PACED_SECONDS = 600.0
# The longest `rr-arm driver --duration` (s): a day.
MAX_DRIVER_SECONDS = 86400.0

# Sampled control: the control period's smallest value (s), and the
# measurement delay's largest, in control periods (its buffer is state).
MIN_CONTROL_PERIOD = 1e-4
MAX_DELAY_SAMPLES = 10_000
# The measurement noise's standard deviation (m): more is not a sensor.
MAX_NOISE_STD = 1.0

# The weights: every entry of Q, R and Qf within ±MAX_WEIGHT, and R's (and
# Q's) smallest eigenvalue at least MIN_WEIGHT; beyond these Drake's Riccati
# solvers return zero gains or abort.
MAX_WEIGHT = 1e12
MIN_WEIGHT = 1e-12
# The integrator's accuracy: below this its steps shrink to nothing.
MIN_ACCURACY = 1e-12
# The closed loop at the knots must close at a rate in this range (1/s): a
# slower one is no feedback, a faster one needs steps below the integrator's
# minimum.
MIN_CLOSED_LOOP_RATE = 1e-6
MAX_CLOSED_LOOP_RATE = 1e5
# The finite-horizon synthesis integrates a Riccati equation as stiff as the
# loop it designs: beyond this rate (1/s) it takes minutes, or fails.
MAX_FINITE_HORIZON_RATE = 1e3

# A point of the path (the goal, a waypoint): each coordinate within this
# distance of the world origin (m).
MAX_POINT_COORDINATE = 1000.0

# The shipped 2R's link lengths (m).
MIN_LINK_LENGTH = 1e-3
MAX_LINK_LENGTH = 100.0

# Sweeps: cases in all (grid combinations × random draws), and worker
# processes per core.
MAX_CASES = 100_000
MAX_WORKERS_PER_CORE = 4
# How long to wait for a Dask scheduler (s).
SCHEDULER_TIMEOUT = 5.0


def max_workers():
    """The most worker processes a sweep may start on this machine."""
    return MAX_WORKERS_PER_CORE * (os.cpu_count() or 1)


# A repr that stops at a few levels and items, so that even a value that
# YAML aliases made exponentially large is shown in bounded time.
_repr = reprlib.Repr()
_repr.maxlevel = 3
_repr.maxlist = _repr.maxtuple = _repr.maxdict = 6
_repr.maxstring = MAX_SHOWN_CHARACTERS
_repr.maxother = 40


def shown(value):
    """``value`` for a message: a repr bounded in depth, items and MAX_SHOWN_CHARACTERS."""
    text = _repr.repr(value)
    if len(text) > MAX_SHOWN_CHARACTERS:
        return text[: MAX_SHOWN_CHARACTERS - 1] + "…"
    return text


def shown_text(text):
    """A name or path for a message: as it is, or cut to MAX_SHOWN_CHARACTERS in the middle.

    The end is kept (a path's file name), and as much of the start as fits.
    """
    text = str(text)
    if len(text) > MAX_SHOWN_CHARACTERS:
        tail = min(len(text.rsplit("/", 1)[-1]) + 1, MAX_SHOWN_CHARACTERS // 2)
        tail = max(tail, MAX_SHOWN_CHARACTERS // 3)
        head = MAX_SHOWN_CHARACTERS - tail - 1
        return text[:head] + "…" + text[-tail:]
    return text


def check_range(field_name, value, low, high, *, unit="", low_open=False):
    """Raises unless ``value`` lies in [low, high] ((low, high] if ``low_open``).

    Raises:
        RrArmError: "FIELD: must lie in [LOW, HIGH] UNIT, got VALUE", naming
            the field; a NaN lies in no range.
    """
    inside = (low < value if low_open else low <= value) and value <= high
    if not inside:
        bounds = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise RrArmError(
            f"{field_name}: must lie in {bounds}{' ' + unit if unit else ''}, got {value!r}",
            field=field_name,
        )
