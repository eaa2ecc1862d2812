"""Property-based tests: kinematics over the whole workspace, random valid scenarios
that converge or say why, and random invalid input that fails cleanly.

Hypothesis runs derandomized with bounded examples, so the suite is repeatable
and stays within CI's time.
"""

import contextlib
import io
import math

import numpy as np
import pytest
from helpers import PROPERTY, designed
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from rr_arm import ArmConfig, RrArmError, load_scenario, make_arm_kinematics, simulate
from rr_arm.arm_models import make_arm_model
from rr_arm.cli import main
from rr_arm.planar_2r import rr_inverse
from rr_arm.scipy_loop import fk

SIMULATING = settings(PROPERTY, max_examples=12)

lengths = st.floats(0.2, 1.5)
bends = st.floats(0.02, 1.2)
unit = st.floats(0.0, 1.0)
angles = st.floats(-math.pi, math.pi)


@PROPERTY
@given(l1=lengths, l2=lengths, bend=bends, fraction=unit, angle=angles)
def test_fk_of_ik_is_the_point_over_the_whole_workspace(l1, l2, bend, fraction, angle):
    config = ArmConfig(link_lengths=[l1, l2], home_bend=bend)
    kinematics = make_arm_kinematics(config)
    ring = make_arm_model(config).workspace
    radius = ring.inner_radius + fraction * (ring.outer_radius - ring.inner_radius)
    p = radius * np.array([math.cos(angle), math.sin(angle)])
    theta = rr_inverse(p, link_lengths=(l1, l2), home_bend=bend)
    assert bend - 1e-9 <= theta[1] <= math.pi - bend + 1e-9
    np.testing.assert_allclose(fk(theta, (l1, l2)), p, atol=1e-9)
    np.testing.assert_allclose(kinematics.forward(theta), p, atol=1e-9)


@PROPERTY
@given(
    l1=lengths,
    l2=lengths,
    bend=bends,
    outside=st.floats(1e-6, 1.0),
    inward=st.booleans(),
    angle=angles,
)
def test_a_goal_outside_the_ring_always_raises_our_error(l1, l2, bend, outside, inward, angle):
    ring = make_arm_model(ArmConfig(link_lengths=[l1, l2], home_bend=bend)).workspace
    if inward:
        assume(ring.inner_radius > 1e-3)
        radius = ring.inner_radius * (1.0 - min(outside, 0.999)) - 1e-8
    else:
        radius = ring.outer_radius * (1.0 + outside) + 1e-8
    p = radius * np.array([math.cos(angle), math.sin(angle)])
    text = (
        f"arm: {{link_lengths: [{l1!r}, {l2!r}], home_bend: {bend!r}}}\n"
        f"trajectory: {{goal: [{float(p[0])!r}, {float(p[1])!r}]}}"
    )
    with pytest.raises(RrArmError, match=r"trajectory\.goal: .* outside the constrained workspace"):
        designed(text=text)


def point_in_ring(fraction, angle, *, inner=0.05, outer=0.99875, margin=0.05):
    radius = inner + margin + fraction * (outer - inner - 2 * margin)
    return [radius * math.cos(angle), radius * math.sin(angle)]


def decade_weight(draw):
    """A random symmetric positive definite 2×2 matrix with eigenvalues within a decade."""
    scale = draw(st.floats(0.1, 1.0))
    ratio = draw(st.floats(1.0, 10.0))
    rotation = draw(angles)
    c, s = math.cos(rotation), math.sin(rotation)
    V = np.array([[c, -s], [s, c]])
    M = V @ np.diag([scale, scale * ratio]) @ V.T
    M = (M + M.T) / 2
    return [[float(M[0, 0]), float(M[0, 1])], [float(M[0, 1]), float(M[1, 1])]]


@st.composite
def valid_scenarios(draw):
    goal = point_in_ring(draw(unit), draw(angles))
    waypoints = [point_in_ring(draw(unit), draw(angles)) for _ in range(draw(st.integers(0, 2)))]
    design_model = draw(st.sampled_from(["report", "kinematic", "discrete"]))
    return {
        "goal": goal,
        "waypoints": waypoints,
        "design_model": design_model,
        "Q": decade_weight(draw),
        "R": decade_weight(draw),
    }


def scenario_text(case):
    return (
        f"trajectory: {{goal: {case['goal']}, waypoints: {case['waypoints']}}}\n"
        f"controller: {{Q: {case['Q']}, R: {case['R']}, design_model: {case['design_model']}}}\n"
    )


@SIMULATING
@given(case=valid_scenarios())
def test_random_valid_scenarios_converge_or_say_why(case):
    try:
        scenario = load_scenario(text=scenario_text(case))
        designed(base=scenario)
    except RrArmError as e:
        # Only a segment through the hole, or two equal points in a row, may
        # make a drawn scenario invalid.
        assert "crosses the inner hole" in str(e) or "repeats point" in str(e)
        assume(False)
    result = simulate(scenario)
    assert np.isfinite(result.ee_position).all()
    note = result.convergence_note(tolerance=0.01)
    final = result.metrics()["final_error"]
    if note is None:
        assert final <= 0.01
        return
    if result.limits_time is not None or result.singular_time is not None:
        # Past a joint limit or a singularity the designed gains no longer
        # hold: the note says which, and when.
        assert "left its limits at t = " in note or "a singularity at t = " in note
        return
    left = np.linalg.norm(result.ee_position[result.time >= result.path_duration][0] - result.goal)
    if final > left:
        # Too far from the goal for its linearization: the note says so.
        assert "the error grew" in note and "too far from the goal" in note
        return
    # Otherwise the explanation holds: what was left when the path ended
    # decays no slower than the slowest closed-loop mode at the goal (with
    # margin for the non-normal gain and the nonlinearity).
    assert "lengthen simulation.duration" in note
    hold = result.time[-1] - result.path_duration
    assert final <= 1.5 * left * math.exp(-result.goal_convergence_rate * hold) + 1e-3


# Invalid scenario texts, each drawn from one family of mistakes.
KEYS = ["arm", "trajectory", "controller", "simulation", "dynamics"]
FIELDS = {
    "arm": [
        "model",
        "base_frame",
        "end_effector_frame",
        "task_coordinates",
        "home",
        "min_singular_value",
        "link_lengths",
        "home_bend",
    ],
    "trajectory": ["goal", "waypoints", "duration", "knot_period"],
    "controller": ["Q", "R", "design_model", "reference", "synthesis", "max_joint_speed"],
    "simulation": ["duration", "log_period"],
    "dynamics": ["natural_frequency", "damping_ratio"],
}
BAD_VALUES = st.sampled_from(
    [
        ".nan",
        ".inf",
        "-.inf",
        "-1",
        "0",
        "'text'",
        "[1, 2, 3]",
        "[[1, 2], [3]]",
        "{a: 1}",
        "[[.nan, 0], [0, 1]]",
        "[[1, 0], [0, -1]]",
        "[[1, 2], [3, 4]]",
        "1.0e9",
        "true",
        "[]",
    ]
)


@st.composite
def invalid_texts(draw):
    family = draw(st.sampled_from(["unknown_key", "bad_value", "truncated", "not_a_mapping"]))
    if family == "unknown_key":
        section = draw(st.sampled_from(KEYS))
        name = draw(st.from_regex(r"[a-z]{3,10}", fullmatch=True))
        assume(
            name not in FIELDS[section]
            and name not in ("yes", "no", "on", "off", "true", "false", "null")
        )
        return f"{section}: {{{name}: 1}}"
    if family == "bad_value":
        section = draw(st.sampled_from(KEYS))
        field = draw(st.sampled_from(FIELDS[section]))
        value = draw(BAD_VALUES)
        # The two draws that are valid: no waypoints, and a very high speed limit.
        assume((field, value) not in {("waypoints", "[]"), ("max_joint_speed", "1.0e9")})
        return f"{section}: {{{field}: {value}}}"
    if family == "truncated":
        text = "controller: {Q: [[1, 0], [0, 1]], R: [[0.1, 0], [0, 0.1]], design_model: report}"
        # Cut inside the flow mapping, after its opening brace: never valid YAML.
        cut = draw(st.integers(text.index("{") + 1, len(text) - 1))
        return text[:cut]
    return draw(st.sampled_from(["- 1\n- 2", "3", "'just a string'", "[arm, trajectory]"]))


@PROPERTY
@given(text=invalid_texts())
def test_random_invalid_input_fails_cleanly_through_the_cli(tmp_path_factory, text):
    output = tmp_path_factory.mktemp("out") / "run.csv"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(["simulate", "--scenario-text", text, "--output", str(output)])
    err = stderr.getvalue()
    assert status == 2, f"{text!r}: exit {status}, {err}"
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rr-arm: error: "), err
    assert "Traceback" not in err
    assert not output.exists()
    assert not list(output.parent.iterdir())
