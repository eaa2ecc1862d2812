"""What the arms people ship have, and rr_arm must take: a gripper whose second
finger mimics the first, a flange and a base of mass 0, two transmissions with
one actuator's name, a material defined twice, joints with tags Drake ignores,
and a scenario file that names its model by a path relative to itself.

The gripper arm is the shipped spatial 3R with a flange and two fingers at its
tip; with the fingers locked it is the 3R, so its run is the 3R's run.
"""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli

from rr_arm import RrArmError, load_scenario, make_design, simulate

SPATIAL = (Path(__file__).parent.parent / "rr_arm" / "models" / "spatial_3r.urdf").read_text()

# A flange of mass 0 (with an inertia, as pybullet's Panda's panda_link8 has) and two
# fingers, the second mimicking the first; both fingers' transmissions name one motor;
# the flange's visual defines the material ee_red again in another colour.
GRIPPER = """
  <link name="flange">
    <inertial><mass value="0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><geometry><sphere radius="0.01"/></geometry>
      <material name="ee_red"><color rgba="0.9 0.9 0.1 1"/></material></visual>
  </link>
  <joint name="flange_joint" type="fixed">
    <origin xyz="0.35 0 0"/><parent link="forearm"/><child link="flange"/>
  </joint>
  <link name="finger_left">
    <inertial><mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <link name="finger_right">
    <inertial><mass value="0.05"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <joint name="finger_joint1" type="prismatic">
    <parent link="flange"/><child link="finger_left"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
  <joint name="finger_joint2" type="prismatic">
    <parent link="flange"/><child link="finger_right"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="finger_joint1" multiplier="1" offset="0"/>
  </joint>
  <transmission name="finger1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="finger_joint1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="finger_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="finger2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="finger_joint2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="finger_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
</robot>"""

LOCKED = "{finger_joint1: 0.01, finger_joint2: 0.01}"


def gripper_scenario(locked=LOCKED, model="gripper_3r.urdf", extra=""):
    return (
        "arm:\n"
        f"  model: {model}\n"
        "  task_coordinates: [x, y, z]\n"
        "  home: [0.0, -0.3, 0.6]\n"
        + (f"  locked_joints: {locked}\n" if locked else "")
        + "trajectory: {goal: [0.1, 0.45, 0.55], duration: 2.0, knot_period: 0.1}\n"
        "controller: {Q: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], R: [[1, 0, 0], [0, 1, 0], "
        "[0, 0, 1]], design_model: kinematic, reference: continuous, feedforward: true}\n"
        "simulation: {duration: 2.0}\n" + extra
    )


@pytest.fixture
def gripper(tmp_path):
    """A folder holding gripper_3r.urdf and a scenario file naming it by a relative path."""
    folder = tmp_path / "arm"
    folder.mkdir()
    model = folder / "gripper_3r.urdf"
    model.write_text(SPATIAL.replace("</robot>", GRIPPER))
    (folder / "scenario.yaml").write_text(gripper_scenario())
    return folder


def _line_of(text, needle, occurrence=0):
    """The 1-based line of ``text`` holding the ``occurrence``th ``needle``."""
    lines = [i + 1 for i, line in enumerate(text.splitlines()) if needle in line]
    return lines[occurrence]


def _run_elsewhere(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "rr_arm", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


def test_a_gripper_with_its_mimic_fingers_locked_runs_as_the_arm_without_them(gripper):
    with_gripper = simulate(load_scenario(filename=gripper / "scenario.yaml"))
    plain = simulate(
        load_scenario(
            text=gripper_scenario(locked=None, model="package://rr_arm/models/spatial_3r.urdf")
        )
    )
    assert with_gripper.joint_positions.shape == plain.joint_positions.shape == (201, 3)
    np.testing.assert_allclose(with_gripper.ee_position, plain.ee_position, atol=1e-12)
    assert with_gripper.metrics()["max_error_to_path"] < 1e-6


@pytest.mark.parametrize(
    "locked, message",
    [
        (None, "joint 'finger_joint2' of .* mimics joint 'finger_joint1', .* lock both"),
        ("{finger_joint2: 0.01}", "leaves 'finger_joint1' moving, .* lock 'finger_joint1' too"),
        (
            "{finger_joint1: 0.01, finger_joint2: 0.02}",
            r"arm.locked_joints.finger_joint2: must be 0.01, .* locked at 0.01, got 0.02",
        ),
    ],
)
def test_a_mimic_left_to_move_or_locked_off_its_coupling_is_one_line(gripper, locked, message):
    (gripper / "scenario.yaml").write_text(gripper_scenario(locked=locked))
    result = run_cli("simulate", "--scenario-file", str(gripper / "scenario.yaml"))
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert re.search(message, result.stderr), result.stderr


def test_a_scenario_files_relative_model_path_is_from_its_folder(gripper, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    output = elsewhere / "run.csv"
    result = _run_elsewhere(
        "simulate",
        "--scenario-file",
        str(gripper / "scenario.yaml"),
        "--output",
        str(output),
        cwd=elsewhere,
    )
    assert result.returncode == 0, result.stderr
    assert output.exists()
    # In scenario text, a relative path is from the working folder, and the
    # message says where it was looked for.
    missing = _run_elsewhere(
        "simulate", "--scenario-text", gripper_scenario(), "--output", str(output), cwd=elsewhere
    )
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1, missing.stderr
    assert f"{elsewhere} holds no gripper_3r.urdf" in missing.stderr
    assert "a relative path is from the working folder" in missing.stderr


def test_two_transmissions_of_one_motor_run_kinematics_and_draw_but_refuse_dynamics(
    gripper, tmp_path
):
    scenario = str(gripper / "scenario.yaml")
    kinematic = run_cli("simulate", "--scenario-file", scenario)
    assert kinematic.returncode == 0, kinematic.stderr
    page = tmp_path / "arm.html"
    # The material defined twice is drawn, each visual in its own colour.
    drawn = run_cli("animate", "--scenario-file", scenario, "--output", str(page))
    assert drawn.returncode == 0, drawn.stderr
    assert page.stat().st_size > 0
    dynamic = run_cli("simulate", "--scenario-file", scenario, "--scenario-text", "plant: dynamic")
    assert dynamic.returncode == 2 and dynamic.stderr.count("\n") == 1, dynamic.stderr
    text = (gripper / "gripper_3r.urdf").read_text()
    first = _line_of(text, '<actuator name="finger_motor">', 0)
    second = _line_of(text, '<actuator name="finger_motor">', 1)
    assert f"names the actuator 'finger_motor' in two transmissions (lines {first} and " in (
        dynamic.stderr
    )
    assert f"{second})" in dynamic.stderr


def test_links_of_mass_0_that_cannot_move_run_dynamically(gripper):
    # A base of mass 0 with an inertia too (as pybullet's iiwa has), welded to the world.
    model = gripper / "gripper_3r.urdf"
    text = model.read_text().replace(
        '<link name="base">',
        '<link name="base"><inertial><mass value="0"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>',
    )
    # One motor a finger, so that the model's actuators can be made.
    model.write_text(text.replace('"finger_motor"', '"finger1_motor"', 1))
    result = simulate(load_scenario(filename=gripper / "scenario.yaml", text="plant: dynamic"))
    # The dynamic arm (its inverse-dynamics servo) follows the kinematic run.
    kinematic = simulate(load_scenario(filename=gripper / "scenario.yaml"))
    assert np.abs(result.ee_position - kinematic.ee_position).max() < 0.01
    assert result.metrics()["final_error"] < 0.005


def test_a_moving_link_of_mass_0_on_its_own_joint_names_the_joint_and_the_link(gripper):
    model = gripper / "gripper_3r.urdf"
    text = model.read_text().replace('"finger_motor"', '"finger1_motor"', 1)
    # The fingers locked, a wrist of mass 0 carrying nothing on a joint of its own.
    wrist = (
        '<link name="wrist"><inertial><mass value="0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>'
        '<joint name="wrist_joint" type="revolute"><parent link="ee"/><child link="wrist"/>'
        '<axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        '<transmission name="wrist_transmission">'
        "<type>transmission_interface/SimpleTransmission</type>"
        '<joint name="wrist_joint"/><actuator name="wrist_motor"/></transmission>'
        "</robot>"
    )
    model.write_text(text.replace("</robot>", wrist))
    (gripper / "scenario.yaml").write_text(
        gripper_scenario().replace("[0.0, -0.3, 0.6]", "[0.0, -0.3, 0.6, 0.0]")
    )
    with pytest.raises(RrArmError) as refused:
        simulate(
            load_scenario(
                filename=gripper / "scenario.yaml",
                text=f"{{plant: dynamic, controller: {{R: {np.eye(4).tolist()}}}}}",
            )
        )
    message = str(refused.value)
    assert message.startswith("plant: dynamic needs inertia in what each joint moves")
    assert "joint 'wrist_joint'" in message and "link 'wrist'" in message
    assert "no mass, nor has anything it carries" in message


def test_drakes_warnings_are_said_once_per_model_in_one_line_at_the_files_lines(tmp_path):
    # Tags Drake ignores, on every joint (pybullet's Panda has safety_controller).
    text = SPATIAL.replace(
        '<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><safety_controller k_velocity="1"/>'
    )
    model = tmp_path / "tagged.urdf"
    model.write_text(text)
    # Drake cites the line of each tag: joint2's and joint3's axes are +y.
    expected = [i + 1 for i, line in enumerate(text.splitlines()) if "safety_controller" in line]
    assert len(expected) == 2
    script = (
        "from rr_arm import load_scenario, simulate\n"
        f"scenario = load_scenario(name='spatial_3r', text='arm: {{model: {model}}}')\n"
        "simulate(scenario)\n"
        "simulate(scenario)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    (warning,) = result.stderr.splitlines()
    assert warning.startswith(
        f"warning: arm.model: {model}: lines {expected[0]} and {expected[1]}:"
    )
    assert "safety_controller" in warning
    assert "bazel" not in warning and "external/drake" not in warning


def test_an_invalid_inertia_is_cited_at_the_line_of_the_users_file(tmp_path):
    # A flange of mass 0 before it: rr_arm rewrites that link for Drake, and the
    # line Drake cites is still the file's.
    text = SPATIAL.replace(
        "</robot>",
        '<link name="flange"><inertial><mass value="0"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
        '<joint name="flange_joint" type="fixed"><parent link="forearm"/>'
        '<child link="flange"/></joint></robot>',
    ).replace('izz="0.01066666666666667"', 'izz="0.1"', 1)
    model = tmp_path / "inertia.urdf"
    model.write_text(text)
    inertial = _line_of(text, "<inertial>", 1)  # upper_arm's, the second link with one
    with pytest.raises(RrArmError) as refused:
        make_design(
            load_scenario(name="spatial_3r", text=f"{{arm: {{model: {model}}}, plant: dynamic}}")
        )
    message = str(refused.value)
    assert "that of link 'upper_arm'" in message, message
    assert f"line {inertial}: While parsing inertia" in message, message


def test_a_plant_model_of_the_shipped_2r_starts_at_home_and_runs_as_the_2r():
    shipped = load_scenario(name="finite_horizon")
    as_file = load_scenario(
        name="finite_horizon", text="plant_model: package://rr_arm/models/rr_arm.urdf"
    )
    design = make_design(as_file)
    np.testing.assert_allclose(design.initial_joint_positions, [0.1, 0.1])
    np.testing.assert_allclose(
        simulate(as_file).ee_position, simulate(shipped).ee_position, atol=1e-9
    )


@pytest.mark.parametrize(
    "mesh",
    ['<mesh filename=""/>', '<mesh filename="  "/>'],
)
def test_a_mesh_that_names_no_file_is_one_line_when_drawn(tmp_path, mesh):
    model = tmp_path / "empty_mesh.urdf"
    model.write_text(
        SPATIAL.replace(
            '<geometry><sphere radius="0.02"/></geometry>', f"<geometry>{mesh}</geometry>"
        )
    )
    page = tmp_path / "arm.html"
    result = run_cli(
        "animate",
        "--scenario-name",
        "spatial_3r",
        "--scenario-text",
        f"{{arm: {{model: {model}}}, simulation: {{duration: 0.3}}}}",
        "--output",
        str(page),
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "has a <mesh> that names no file" in result.stderr
    assert not page.exists()
