"""Models as people have them: package:// meshes of another package, xacro, a world root.

tests/data/mesh_arm is a package of its own (its package.xml names it
mesh_arm_description) whose URDF names STL (binary and ASCII) and DAE meshes
by package:// URIs and relative paths, and whose xacro file hangs the same
arm from a link named world and finds its meshes with $(find …).
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli

from rr_arm import RrArmError, load_scenario, make_design, model_files, simulate
from rr_arm.arm_models import make_arm_model
from rr_arm.limits import MAX_SHOWN_CHARACTERS, shown_text

PACKAGE = Path(__file__).parent / "data" / "mesh_arm"
URDF = PACKAGE / "urdf" / "mesh_arm.urdf"
XACRO = PACKAGE / "urdf" / "mesh_arm.urdf.xacro"


def scenario_text(model, **arm):
    keys = ", ".join(f"{key}: {value}" for key, value in arm.items())
    return (
        f"arm: {{model: {model}, end_effector_frame: tool0, task_coordinates: [x, y, z], "
        f"home: [0.0, -0.3, 0.8]{', ' + keys if keys else ''}}}\n"
        "trajectory: {goal: [0.1, 0.35, 0.3], duration: 2.0, knot_period: 0.1}\n"
        "controller: {design_model: kinematic, reference: continuous, feedforward: true}\n"
        "simulation: {duration: 2.0}"
    )


def test_a_model_with_meshes_of_another_package_simulates_and_its_tip_is_the_closed_form():
    result = simulate(load_scenario(text=scenario_text(URDF)))
    assert result.metrics()["max_error_to_path"] < 1e-6
    # Its tip in closed form: a column of 0.3 m, then 0.3 m and 0.25 m links.
    q1, q2, q3 = result.joint_positions[-1]
    reach = 0.3 * np.cos(q2) + 0.25 * np.cos(q2 + q3)
    expected = [
        reach * np.cos(q1),
        reach * np.sin(q1),
        0.3 - 0.3 * np.sin(q2) - 0.25 * np.sin(q2 + q3),
    ]
    np.testing.assert_allclose(result.ee_position[-1], expected, atol=1e-12)


def test_the_xacro_of_the_same_arm_hung_from_world_gives_the_same_run():
    from_urdf = simulate(load_scenario(text=scenario_text(URDF)))
    from_xacro = simulate(load_scenario(text=scenario_text(XACRO, base_frame="world")))
    np.testing.assert_allclose(from_xacro.joint_positions, from_urdf.joint_positions, atol=1e-12)


def test_the_drawing_has_no_collision_geometry_and_only_meshes_drake_draws():
    arm = make_arm_model(load_scenario(text=scenario_text(URDF)).arm)
    drawing = model_files.drawing_source(arm.source)
    assert "<collision" not in drawing.text
    meshes = [part.split('"')[0] for part in drawing.text.split('filename="')[1:]]
    assert len(meshes) == 3 and all(name.endswith(".obj") for name in meshes)
    assert all(Path(name.removeprefix("file://")).is_file() for name in meshes)


def test_without_trimesh_a_mesh_is_drawn_as_a_box_with_one_warning(monkeypatch, capsys):
    arm = make_arm_model(load_scenario(text=scenario_text(URDF)).arm)
    monkeypatch.setitem(sys.modules, "trimesh", None)
    monkeypatch.setattr(model_files, "_drawings", {})
    drawing = model_files.drawing_source(arm.source)
    assert drawing.text.count("<box") == 3 and "<mesh" not in drawing.text
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "3 meshes" in lines[0] and "rr_arm[models]" in lines[0]


@pytest.mark.parametrize(
    "model, output", [(URDF, "arm.gif"), (XACRO, "arm.html")], ids=["gif", "meshcat"]
)
def test_animate_draws_a_model_with_stl_and_dae_meshes(tmp_path, model, output):
    extra = {"base_frame": "world"} if model == XACRO else {}
    text = scenario_text(model, **extra).replace("duration: 2.0}", "duration: 1.0}")
    result = run_cli(
        "animate", "--scenario-text", text, "--output", str(tmp_path / output), timeout=300
    )
    assert result.returncode == 0, result.stderr
    written = (tmp_path / output).read_bytes()
    if output.endswith(".html"):
        # Meshcat's page carries the converted meshes themselves.
        assert written.count(b"obj") >= 3
    else:
        assert written.startswith(b"GIF8")


def test_arm_packages_names_a_package_no_package_xml_finds(tmp_path):
    copy = tmp_path / "models"
    shutil.copytree(PACKAGE / "urdf", copy / "urdf")
    shutil.copytree(PACKAGE / "meshes", copy / "meshes")
    model = copy / "urdf" / "mesh_arm.urdf"
    # The kinematics need no geometry; a drawing does, and says so before simulating.
    assert make_design(load_scenario(text=scenario_text(model))).kinematics.num_joints == 3
    result = run_cli(
        "animate", "--scenario-text", scenario_text(model), "--output", str(tmp_path / "a.gif")
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "package://mesh_arm_description/meshes/column.dae cannot be found" in result.stderr
    assert not (tmp_path / "a.gif").exists()
    arm = load_scenario(text=scenario_text(model, packages=f"{{mesh_arm_description: {copy}}}")).arm
    drawing = model_files.drawing_source(make_arm_model(arm).source)
    assert drawing.text.count(".obj") == 3


@pytest.mark.parametrize(
    "arm, message",
    [
        (
            {"packages": "{mesh_arm_description: /no/such/folder}"},
            "arm.packages.mesh_arm_description: must be a folder holding the package, "
            "got /no/such/folder",
        ),
        (
            {"model": "package://nowhere/arm.urdf"},
            "arm.model: package://nowhere/arm.urdf cannot be found",
        ),
        ({"base_frame": "link9"}, "arm.base_frame: "),
        (
            {"model": str(PACKAGE / "package.xml")},
            "arm.model: must be a .urdf, .sdf or .xacro file",
        ),
    ],
)
def test_bad_model_keys_are_one_line_each(arm, message):
    model = arm.pop("model", URDF)
    result = run_cli("simulate", "--scenario-text", scenario_text(model, **arm))
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert message in result.stderr


def test_a_xacro_that_finds_an_unknown_package_is_one_line(tmp_path):
    model = tmp_path / "arm.urdf.xacro"
    model.write_text(XACRO.read_text().replace("$(find mesh_arm_description)", "$(find elsewhere)"))
    with pytest.raises(RrArmError) as info:
        load_scenario(text=scenario_text(model, base_frame="world")) and make_design(
            load_scenario(text=scenario_text(model, base_frame="world"))
        )
    message = str(info.value)
    assert "\n" not in message
    assert "uses $(find elsewhere), a package that is not known" in message


def test_a_package_drake_would_download_says_so_in_one_line():
    # Drake's own message when its downloader cannot reach the network.
    drake_message = (
        "PackageMap: when downloading 'drake_models', the downloader experienced an error: "
        "All downloads failed:\n\nCandidate https://github.com/RobotLocomotion/models/archive/"
        "deee02d.tar.gz failed:\n<urlopen error [Errno -2] Name or service not known>\n\n"
        "Candidate https://drake-mirror.csail.mit.edu/x.tar.gz failed:\n<urlopen error>"
    )
    error = model_files.model_error(
        RuntimeError(drake_message), name="package://drake_models/iiwa.urdf"
    )
    assert str(error) == (
        "arm.model: package://drake_models/iiwa.urdf needs Drake to download the package "
        "'drake_models' from https://github.com/RobotLocomotion/models/archive/deee02d.tar.gz, "
        "which failed (<urlopen error [Errno -2] Name or service not known>); put the package "
        "on this machine and name its folder in arm.packages"
    )


def test_a_long_path_is_shortened_in_the_middle_keeping_its_file_name():
    path = "/home/someone/" + "deep/" * 30 + "panda_description/urdf/panda_arm_hand.urdf"
    shown = shown_text(path)
    assert len(shown) == MAX_SHOWN_CHARACTERS
    assert shown.startswith("/home/someone/deep/") and shown.endswith("/urdf/panda_arm_hand.urdf")


def test_a_joint_with_a_transmission_locks_its_actuator_away(tmp_path):
    # planar_3r's joints each have a <transmission>, as ROS arms do.
    from rr_arm.arm import ArmConfig

    base = dict(model="package://rr_arm/models/planar_3r.urdf", task_coordinates=["x", "y"])
    full = make_arm_model(ArmConfig(**base, home=[0.2, 0.3, 0.3])).kinematics()
    arm = make_arm_model(ArmConfig(**base, home=[0.2, 0.3], locked_joints={"joint3": 0.3}))
    locked = arm.kinematics()
    np.testing.assert_allclose(locked.forward([0.4, -0.2]), full.forward([0.4, -0.2, 0.3]))
    dynamic = arm.dynamic_plant(gravity=[0, 0, -9.81])
    assert dynamic.num_actuators() == 2


def test_a_bad_package_xml_on_ros_package_path_is_one_line(tmp_path):
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "package.xml").write_text("<package><oops")
    env = {**os.environ, "ROS_PACKAGE_PATH": f"/no/such/folder:{tmp_path}"}
    result = subprocess.run(
        [sys.executable, "-m", "rr_arm", "simulate"], capture_output=True, text=True, env=env
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "ROS_PACKAGE_PATH: " in result.stderr and "broken/package.xml" in result.stderr


def test_ros_package_path_names_the_meshes_package(tmp_path, monkeypatch):
    shutil.copytree(PACKAGE / "urdf", tmp_path / "urdf")
    shutil.copytree(PACKAGE / "meshes", tmp_path / "meshes")
    model = tmp_path / "urdf" / "mesh_arm.urdf"
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(PACKAGE.parent))
    arm = make_arm_model(load_scenario(text=scenario_text(model)).arm)
    assert model_files.drawing_source(arm.source).text.count(".obj") == 3


def test_an_empty_mesh_is_refused_before_the_run(tmp_path):
    shutil.copytree(PACKAGE, tmp_path / "mesh_arm")
    (tmp_path / "mesh_arm" / "meshes" / "upper_arm.stl").write_bytes(b"")
    model = tmp_path / "mesh_arm" / "urdf" / "mesh_arm.urdf"
    result = run_cli(
        "animate", "--scenario-text", scenario_text(model), "--output", str(tmp_path / "a.gif")
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "names an empty mesh file: package://mesh_arm_description/meshes/upper_arm.stl" in (
        result.stderr
    )
    assert not (tmp_path / "a.gif").exists()


def test_the_urdfs_joint_efforts_are_the_torque_limits_without_transmissions():
    design = make_design(
        load_scenario(
            name="industrial_6r_pose", text="plant: dynamic\ndynamics: {torque_limits: urdf}"
        )
    )
    plant = design.arm.dynamic_plant(gravity=[0, 0, -9.81])
    limits = design.arm.torque_limits("urdf", plant)
    np.testing.assert_array_equal(limits, [150, 150, 80, 30, 30, 20])


def test_a_zero_velocity_limit_cannot_be_the_speed_limit(tmp_path):
    shutil.copytree(PACKAGE, tmp_path / "mesh_arm")
    model = tmp_path / "mesh_arm" / "urdf" / "mesh_arm.urdf"
    model.write_text(model.read_text().replace('velocity="5"', 'velocity="0"', 1))
    with pytest.raises(RrArmError, match=r"positive velocity limit .* joint1 \(0\) would never"):
        make_design(
            load_scenario(
                text=scenario_text(model).replace(
                    "feedforward: true}", "feedforward: true, max_joint_speed: urdf}"
                )
            )
        )


@pytest.mark.parametrize(
    "text, message",
    [
        ("arm: {task_coordinates: [x]}\ntrajectory: {goal: [0.6]}", "tracks [x, y]"),
        (
            "arm: {end_effector_offset: {xyz: [-0.05, 0, 0]}}",
            "arm.end_effector_offset: the shipped 2R",
        ),
        ("arm: {locked_joints: {joint2: 0.5}}", "arm.locked_joints: the shipped 2R"),
        (
            "controller: {design_model: kinematic, design_model: report}",
            "key 'design_model' is given twice in one mapping",
        ),
    ],
)
def test_what_the_shipped_2r_or_yaml_cannot_take_is_one_line(text, message):
    result = run_cli("simulate", "--scenario-text", text)
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert message in result.stderr


def test_a_sweep_reruns_its_cases_when_the_model_file_changes(tmp_path):
    from rr_arm.executors import InlineExecutor
    from rr_arm.sweep import Variations, sweep

    model = tmp_path / "arm.urdf"
    model.write_text(URDF.read_text().replace("../meshes/", str(PACKAGE / "meshes") + "/"))
    base = load_scenario(text=scenario_text(model))
    variations = Variations(grid={"controller.R": [1.0, 2.0]})
    results = tmp_path / "sweep.csv"
    first = sweep(base, variations, executor=InlineExecutor(), results=results)
    # The forearm 5 cm longer: another arm, whose cases are not the rows already written.
    model.write_text(
        model.read_text().replace('<origin xyz="0.25 0 0"/>', '<origin xyz="0.3 0 0"/>')
    )
    second = sweep(base, variations, executor=InlineExecutor(), results=results)
    assert [row["case_id"] for row in first] != [row["case_id"] for row in second]
    assert all(a["final_error"] != b["final_error"] for a, b in zip(first, second, strict=True))
    assert len(results.read_text().splitlines()) == 1 + 4


# Model files that a careless or hostile scenario names.

SPATIAL = (Path(__file__).parent.parent / "rr_arm" / "models" / "spatial_3r.urdf").read_text()


def _bad_models(folder):
    """(name, make it in ``folder``, what the one line says)."""
    import os as _os

    def text(name, content, encoding="utf-8"):
        path = folder / name
        path.write_bytes(content.encode(encoding))
        return path

    def fifo():
        path = folder / "pipe.urdf"
        _os.mkfifo(path)
        return path

    def zero():
        path = folder / "zero.urdf"
        path.symlink_to("/dev/zero")
        return path

    def sparse():
        path = folder / "huge.urdf"
        with path.open("wb") as f:
            f.truncate(9_000_000_000)
        return path

    loop = SPATIAL.replace(
        "</robot>",
        '<joint name="loop" type="revolute"><parent link="forearm"/><child link="column"/>'
        '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        "</robot>",
    )
    return [
        (fifo, "is not a regular file"),
        (zero, "is not a regular file"),
        (sparse, "is larger than 20,000,000 bytes"),
        (
            lambda: text(
                "limits.urdf",
                SPATIAL.replace(
                    'lower="-3.141592653589793" upper="3.141592653589793"',
                    'lower="1.0" upper="-1.0"',
                    1,
                ),
            ),
            "joint 'joint1' of",
        ),
        (lambda: text("loop.urdf", loop), "form one or more loops"),
        (
            lambda: text("latin1.urdf", SPATIAL.replace('"joint2"', '"joint\xff2"'), "latin-1"),
            "is not UTF-8 text (byte",
        ),
        (
            lambda: text(
                "mimic.urdf",
                SPATIAL.replace(
                    '<joint name="joint3" type="revolute">',
                    '<joint name="joint3" type="revolute"><mimic joint="joint2"/>',
                ),
            ),
            "joint 'joint3' of",
        ),
        (
            lambda: text(
                "far.urdf",
                SPATIAL.replace('<origin xyz="0 0 0.3"/>', '<origin xyz="1e308 0 0.3"/>'),
            ),
            "every point must lie within ±1000 m",
        ),
    ]


@pytest.mark.parametrize("index", range(8))
def test_a_bad_model_file_is_one_line_in_bounded_time(tmp_path, index):
    make, message = _bad_models(tmp_path)[index]
    model = make()
    result = run_cli(
        "simulate",
        "--scenario-name",
        "spatial_3r",
        "--scenario-text",
        f"arm: {{model: {model}}}",
        timeout=60,
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "arm.model: " in result.stderr and message in result.stderr


def test_an_invalid_inertia_is_a_warning_for_kinematics_and_a_refusal_for_dynamics(tmp_path):
    model = tmp_path / "inertia.urdf"
    model.write_text(
        SPATIAL.replace(
            '<inertia ixx="0.0045" ixy="0" ixz="0" iyy="0.0045" iyz="0" izz="1e-06"/>',
            '<inertia ixx="0.0045" ixy="0" ixz="0" iyy="0.0045" iyz="0" izz="1"/>',
            1,
        )
    )
    text = f"arm: {{model: {model}}}"
    kinematic = run_cli("simulate", "--scenario-name", "spatial_3r", "--scenario-text", text)
    assert kinematic.returncode == 0, kinematic.stderr
    (warning,) = kinematic.stderr.splitlines()
    assert (
        warning.startswith("warning: arm.model: ") and "line 25: While parsing inertia" in warning
    )
    dynamic = run_cli(
        "simulate", "--scenario-name", "spatial_3r", "--scenario-text", text + "\nplant: dynamic"
    )
    assert dynamic.returncode == 2, dynamic.stderr
    assert "plant: dynamic needs physically valid inertias" in dynamic.stderr.splitlines()[-1]


@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_an_output_whose_links_loop_is_one_line(tmp_path, command):
    (tmp_path / "a.csv").symlink_to(tmp_path / "b.csv")
    (tmp_path / "b.csv").symlink_to(tmp_path / "a.csv")
    extra = ["--grid", "controller.R=1,2"] if command == "sweep" else []
    result = run_cli(command, *extra, "--output", str(tmp_path / "a.csv"))
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "--output: " in result.stderr and "cannot be resolved" in result.stderr


def test_the_summary_names_a_custom_arm_and_its_joints_in_the_csvs_order():
    result = run_cli("simulate", "--scenario-text", scenario_text(URDF))
    assert result.returncode == 0, result.stderr
    header, joints = result.stdout.splitlines()[:2]
    assert header.startswith("scenario ") and "mesh_arm.urdf (text over report)" in header
    assert header.endswith("; converged")
    assert joints == "joints, as the CSV's theta1…theta3 and u1…u3: joint1, joint2, joint3"


def test_every_gif_frame_lasts_one_frame_period(tmp_path):
    from PIL import Image

    result = run_cli(
        "animate",
        "--output",
        str(tmp_path / "arm.gif"),
        "--scenario-text",
        "simulation: {duration: 1.0}",
    )
    assert result.returncode == 0, result.stderr
    with Image.open(tmp_path / "arm.gif") as image:
        durations = []
        for frame in range(image.n_frames):
            image.seek(frame)
            durations.append(image.info["duration"])
    # 25 frames per second from t = 0 to 1 s, the first no longer than the rest.
    assert durations == [40] * 26


def test_a_mesh_past_the_bound_is_refused_before_it_is_read(tmp_path):
    shutil.copytree(PACKAGE, tmp_path / "mesh_arm")
    with (tmp_path / "mesh_arm" / "meshes" / "upper_arm.stl").open("r+b") as f:
        f.truncate(300_000_000)  # sparse: nothing is written
    model = tmp_path / "mesh_arm" / "urdf" / "mesh_arm.urdf"
    arm = make_arm_model(load_scenario(text=scenario_text(model)).arm)
    with pytest.raises(RrArmError, match=r"is larger than 200,000,000 bytes"):
        model_files.drawing_source(arm.source)
