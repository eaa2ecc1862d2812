"""Helpers that several test modules share (tests import them from here, not from each other)."""

import csv
import subprocess
import sys

from hypothesis import HealthCheck, settings

from rr_arm import load_scenario, make_design

# Hypothesis settings of the property tests: deterministic, no database.
PROPERTY = settings(
    derandomize=True,
    database=None,
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


def designed(**load):
    """make_design(load_scenario(**load)): a scenario loaded and designed, every check passed."""
    return make_design(load_scenario(**load))


def run_cli(*args, timeout=120):
    """Runs ``python -m rr_arm`` as a user would, in a fresh process."""
    return subprocess.run(
        [sys.executable, "-m", "rr_arm", *args], capture_output=True, text=True, timeout=timeout
    )


def start_cli(*args):
    """Starts ``python -m rr_arm`` in a fresh process, its output piped."""
    return subprocess.Popen(
        [sys.executable, "-m", "rr_arm", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def assert_no_partial_files(folder):
    """Every file in ``folder`` is whole, and no temporary file is left."""
    for path in folder.iterdir():
        assert not path.name.startswith("."), f"temporary file left: {path.name}"
        if path.suffix == ".png":
            assert path.read_bytes().endswith(b"IEND\xaeB`\x82"), f"truncated {path.name}"
        elif path.suffix == ".gif":
            assert path.read_bytes().endswith(b";"), f"truncated {path.name}"
        elif path.suffix == ".csv":
            with path.open() as f:
                rows = list(csv.reader(f))
            assert all(len(row) == len(rows[0]) for row in rows), f"truncated {path.name}"
        elif path.suffix == ".svg":
            assert path.read_text().rstrip().endswith("</svg>"), f"truncated {path.name}"


# (scenario text, what the one-line message must say): one of each kind of
# mistake a user makes in a scenario, refused when it is loaded and designed.
BAD_SCENARIOS = [
    (
        "trajectory: {goal: [1.5, 0.0]}",
        r"trajectory\.goal: \(1\.5, 0\) has radius 1\.5 m, outside.*\[0\.0499792, 0\.99875\] m",
    ),
    ("trajectory: {goal: [0.01, 0.02]}", r"trajectory\.goal: .*radius 0\.0223607 m, outside"),
    (
        "trajectory: {waypoints: [[0.5, 0.5], [0.0, 1.2]]}",
        r"trajectory\.waypoints\[1\]: \(0, 1\.2\) has radius 1\.2 m",
    ),
    (
        "trajectory: {goal: [-0.9, -0.1]}",
        r"trajectory: the straight segment from \(0\.9875, 0\.1493\) to \(-0\.9, -0\.1\) "
        r"crosses the inner hole at t = 2\.5\d* s",
    ),
    (
        "trajectory: {waypoints: [[-0.3, -0.3]], goal: [0.5, 0.5]}",
        r"crosses the inner hole at t = ",
    ),
    (
        "arm: {link_lengths: [0.5, 0.0]}",
        r"arm\.link_lengths\[1\]: must be positive \(> 0 m\), got 0\.0",
    ),
    ("arm: {link_lengths: [-0.5, 0.5]}", r"arm\.link_lengths\[0\]: must be positive"),
    ("plant_link_lengths: [0.55, -0.45]", r"plant_link_lengths\[1\]: must be positive"),
    ("arm: {link_lengths: [0.5]}", r"arm\.link_lengths: must hold two link lengths"),
    ("controller: {Q: [[1, 0], [0, -1]]}", r"controller\.Q: must be positive semidefinite"),
    ("controller: {Q: [[1, 2], [0, 1]]}", r"controller\.Q: must be symmetric"),
    ("controller: {Q: [[1, 0, 0], [0, 1, 0]]}", r"controller\.Q: must be 2×2 \(one row and"),
    (
        "controller: {Q: [[1, 0], [0, 0]]}",
        r"controller\.Q: must be positive definite for the report design model",
    ),
    ("controller: {R: [[1, 0], [0, 0]]}", r"controller\.R: must be positive definite"),
    ("controller: {R: [[1, 0], [0, -2]]}", r"controller\.R: must be positive definite"),
    ("controller: {R: [[1]]}", r"controller\.R: must be 2×2"),
    ("controller: {R: [[1, 0.1], [0, 1]]}", r"controller\.R: must be symmetric"),
    (
        "controller: {R: [[1, 0], [0, .nan]]}",
        r"controller\.R\[1\]\[1\]: must be a finite number, got nan",
    ),
    ("trajectory: {goal: [.inf, 0.5]}", r"trajectory\.goal\[0\]: must be a finite number, got inf"),
    ("arm: {home_bend: .nan}", r"arm\.home_bend: must be a finite number"),
    (
        "simulation: {simulator: {accuracy: .nan}}",
        r"simulation\.simulator\.accuracy: must be a finite number",
    ),
    (
        "controller: {design_model: lqr}",
        r"controller\.design_model: must be one of report, kinematic, discrete, got 'lqr'",
    ),
    (
        "arm: {lenghts: [0.5, 0.5]}",
        r"arm\.lenghts: unknown key; allowed keys here are model, packages, base_frame",
    ),
    ("speed: 3", r"speed: unknown key; allowed keys here are arm, plant_model"),
    (
        "simulation: {simulator: {integrator: rk3}}",
        r"simulation\.simulator\.integrator: unknown key",
    ),
    ("trajectory: {goal: [0.5, 0.5", r"scenario text: malformed YAML at line 1"),
    ("controller: {Q: [[1, 0], [0, 1]]\n  R: 3", r"scenario text: malformed YAML at line \d"),
    ("- just\n- a list", r"scenario text: must be a YAML mapping"),
    ("arm: {home_bend: big}", r"arm\.home_bend: must be a number, got 'big'"),
    ("trajectory: {goal: 0.5}", r"trajectory\.goal: must be a list of numbers, got 0\.5"),
    ("trajectory: {duration: 0}", r"trajectory\.duration: must be positive \(> 0\), got 0"),
    ("trajectory: {duration: -5}", r"trajectory\.duration: must be positive"),
    ("trajectory: {knot_period: 0.0}", r"trajectory\.knot_period: must be positive"),
    (
        "trajectory: {knot_period: 0.3}",
        r"trajectory\.knot_period: 0\.3 s does not divide trajectory\.duration 5\.0 s",
    ),
    ("simulation: {duration: 0}", r"simulation\.duration: must be positive"),
    ("simulation: {log_period: -0.01}", r"simulation\.log_period: must be positive"),
    (
        "simulation: {simulator: {max_step_size: 0}}",
        r"simulation\.simulator\.max_step_size: must be positive",
    ),
    (
        "simulation: {simulator: {integration_scheme: rk45}}",
        r"simulation\.simulator\.integration_scheme: must be one of .*runge_kutta3",
    ),
    ("arm: {home_bend: 1.6}", r"arm\.home_bend: must lie in \(0, π/2\)"),
    ("arm: {home_bend: 0}", r"arm\.home_bend: must lie in \(0, π/2\)"),
]
