import shutil
from pathlib import Path

import pytest

from rr_arm.cli import main
from rr_arm.drawings import DOT_NAME, SVG_NAME, closed_loop_dot

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"


def test_committed_dot_is_what_the_code_builds():
    committed = (DIAGRAMS / DOT_NAME).read_text()
    assert committed == closed_loop_dot(), "run `rr-arm diagram` and commit diagrams/"


def test_dot_names_every_subsystem_and_port():
    dot = closed_loop_dot()
    for name in (
        "tvlqr_controller",
        "joint_integrator",
        "arm_kinematics",
        "path_source",
        "ee_position",
        "joint_velocity_command",
        "fixed_point",
        "joint_positions",
    ):
        assert name in dot


def test_committed_svg_exists():
    assert "tvlqr_controller" in (DIAGRAMS / SVG_NAME).read_text()


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz's dot is not installed")
def test_diagram_command_renders_the_svg(tmp_path, capsys):
    assert main(["diagram", "--output-dir", str(tmp_path)]) == 0
    assert (tmp_path / DOT_NAME).read_text() == closed_loop_dot()
    svg = (tmp_path / SVG_NAME).read_text()
    assert "<svg" in svg and "tvlqr_controller" in svg and "joint_integrator" in svg
