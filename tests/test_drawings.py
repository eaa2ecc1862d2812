import os
import shutil
from pathlib import Path

import pytest

from rr_arm.cli import main
from rr_arm.drawings import (
    DRAWINGS,
    closed_loop_dot,
    dot_drake_version,
    drake_version,
    drawing_dot,
    graphviz_wiring,
)

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"


@pytest.mark.parametrize("stem", DRAWINGS)
def test_committed_dot_is_what_the_code_builds(stem):
    committed, built = (DIAGRAMS / f"{stem}.dot").read_text(), drawing_dot(stem)
    # Every Drake wires the same systems; the Drake that drew the file draws it byte for byte.
    assert graphviz_wiring(committed) == graphviz_wiring(built), "run `rr-arm diagram`"
    if dot_drake_version(committed) == drake_version():
        assert committed == built, "run `rr-arm diagram` and commit diagrams/"


def test_the_wiring_names_each_connection_by_its_systems_and_ports():
    wiring = graphviz_wiring(drawing_dot("dynamic_closed_loop"))
    assert "tvlqr_controller.joint_velocity_command -> joint_integrator.u0" in wiring
    assert "inverse_dynamics_controller.actuation -> arm_plant.actuation" in wiring
    # A port of a diagram inside the diagram: its exported name.
    assert "arm_plant.state -> inverse_dynamics_controller.estimated_state" in wiring
    assert len(wiring) == len(set(wiring)) == 18


def test_dot_names_every_subsystem_and_the_blocks_ports():
    dot = closed_loop_dot()
    for name in (
        "tvlqr_controller",
        "joint_integrator",
        "arm_kinematics",
        "ee_position",
        "joint_velocity_command",
        "reference",
    ):
        assert name in dot
    # One level: the block's and the tip kinematics' systems are in the
    # closed loop itself, not in diagrams of their own.
    assert "TvlqrController" not in dot and "EndEffectorPosition" not in dot


@pytest.mark.parametrize("stem", DRAWINGS)
def test_committed_svg_exists(stem):
    assert "tvlqr_controller" in (DIAGRAMS / f"{stem}.svg").read_text()


def test_dynamic_drawing_shows_the_torque_loop():
    dot = drawing_dot("dynamic_closed_loop")
    for name in (
        "inverse_dynamics_controller",
        "arm_plant",
        "desired_joint_state",
        "arm_state_split",
    ):
        assert name in dot


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz's dot is not installed")
def test_diagram_command_renders_the_svg(tmp_path, capsys):
    assert main(["diagram", "--output-dir", str(tmp_path)]) == 0
    assert (tmp_path / "closed_loop.dot").read_text() == closed_loop_dot()
    for stem in DRAWINGS:
        svg = (tmp_path / f"{stem}.svg").read_text()
        assert "<svg" in svg and "tvlqr_controller" in svg and "joint_integrator" in svg


def test_a_broken_dot_falls_back_to_none_for_the_notebooks(tmp_path, monkeypatch):
    from rr_arm.drawings import drawing_dot, drawing_svg

    broken = tmp_path / "dot"
    broken.write_text("#!/bin/sh\necho 'Format: \"svg\" not recognized' >&2\nexit 1\n")
    broken.chmod(0o755)
    monkeypatch.setenv("PATH", f"{tmp_path}:{os.environ['PATH']}")
    assert drawing_svg("closed_loop") is None
    assert drawing_dot("closed_loop").split("\n", 1)[1].startswith("digraph")
