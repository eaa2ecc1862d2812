"""Models as people have them: package:// meshes of another package, xacro, a world root.

tests/data/mesh_arm is a package of its own (its package.xml names it
mesh_arm_description) whose URDF names STL (binary and ASCII) and DAE meshes
by package:// URIs and relative paths, and whose xacro file hangs the same
arm from a link named world and finds its meshes with $(find …).
"""

import concurrent.futures
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli

from rr_arm import (
    RrArmError,
    caches,
    load_scenario,
    make_design,
    model_drawing,
    model_includes,
    model_packages,
    model_xacro,
    simulate,
)
from rr_arm.arm_models import make_arm_model
from rr_arm.arm_plant import file_source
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


def test_the_xacro_of_the_same_arm_hung_from_world_gives_the_same_run(monkeypatch):
    monkeypatch.setenv("RR_ARM_TRUST_XACRO", "1")
    from_urdf = simulate(load_scenario(text=scenario_text(URDF)))
    from_xacro = simulate(load_scenario(text=scenario_text(XACRO, base_frame="world")))
    np.testing.assert_allclose(from_xacro.joint_positions, from_urdf.joint_positions, atol=1e-12)


def test_the_drawing_has_no_collision_geometry_and_only_meshes_drake_draws():
    arm = make_arm_model(load_scenario(text=scenario_text(URDF)).arm)
    drawing = model_drawing.drawing_source(arm.source)
    assert "<collision" not in drawing.text
    meshes = [part.split('"')[0] for part in drawing.text.split('filename="')[1:]]
    assert len(meshes) == 3 and all(name.endswith(".obj") for name in meshes)
    assert all(Path(name.removeprefix("file://")).is_file() for name in meshes)


def test_without_trimesh_a_mesh_is_drawn_as_a_box_with_one_warning(monkeypatch, capsys):
    arm = make_arm_model(load_scenario(text=scenario_text(URDF)).arm)
    monkeypatch.setitem(sys.modules, "trimesh", None)
    caches.clear("drawings")
    try:
        drawing = model_drawing.drawing_source(arm.source)
    finally:
        # The next drawing of the model has trimesh again.
        caches.clear("drawings")
    assert drawing.text.count("<box") == 3 and "<mesh" not in drawing.text
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "3 meshes" in lines[0] and "rr_arm[models]" in lines[0]


@pytest.mark.parametrize(
    "model, output", [(URDF, "arm.gif"), (XACRO, "arm.html")], ids=["gif", "meshcat"]
)
def test_animate_draws_a_model_with_stl_and_dae_meshes(tmp_path, model, output):
    extra = {"base_frame": "world"} if model == XACRO else {}
    trust = ["--trust-xacro"] if model == XACRO else []
    text = scenario_text(model, **extra).replace("duration: 2.0}", "duration: 1.0}")
    result = run_cli(
        "animate", *trust, "--scenario-text", text, "--output", str(tmp_path / output), timeout=300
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
    drawing = model_drawing.drawing_source(make_arm_model(arm).source)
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


def test_a_xacro_that_finds_an_unknown_package_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("RR_ARM_TRUST_XACRO", "1")
    model = tmp_path / "arm.urdf.xacro"
    model.write_text(XACRO.read_text().replace("$(find mesh_arm_description)", "$(find elsewhere)"))
    with pytest.raises(RrArmError) as info:
        load_scenario(text=scenario_text(model, base_frame="world")) and make_design(
            load_scenario(text=scenario_text(model, base_frame="world"))
        )
    message = str(info.value)
    assert "\n" not in message
    assert "uses $(find elsewhere), a package that is not known" in message


def test_a_package_drake_would_download_is_refused_before_drake_is_asked(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    # Matplotlib's cache is not Drake's: it goes elsewhere.
    env = {**os.environ, "HOME": str(home), "MPLCONFIGDIR": str(tmp_path / "matplotlib")}
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "rr_arm",
            "simulate",
            "--scenario-text",
            "arm: {model: package://drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf}",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    url = model_packages.remote_packages()["drake_models"]
    assert url.startswith("https://") and url.endswith(".tar.gz")
    assert (
        "names the package 'drake_models', which Drake would download from " + url
    ) in result.stderr
    assert "name its folder in arm.packages" in result.stderr
    assert list(home.iterdir()) == []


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
    # A package of its own, so that the model may read its ../meshes.
    (tmp_path / "package.xml").write_text(
        (PACKAGE / "package.xml").read_text().replace("mesh_arm_description", "copied_arm")
    )
    model = tmp_path / "urdf" / "mesh_arm.urdf"
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(PACKAGE.parent))
    arm = make_arm_model(load_scenario(text=scenario_text(model)).arm)
    assert model_drawing.drawing_source(arm.source).text.count(".obj") == 3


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
        model_drawing.drawing_source(arm.source)


# ---------------------------------------------------------------------------
# Model files from someone else: what a model may run, read and ask for.

TRUST = "RR_ARM_TRUST_XACRO"
XACRO_HEAD = '<?xml version="1.0"?>\n<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
# Python reached through the expressions xacro evaluates (without a name that
# starts with "__", which xacro refuses): os.system, from os's own globals.
RUNS_A_PROGRAM = """
  <xacro:property name="classes" value="${python.vars(python.type)['_' + '_subclasses_' + '_'](
      python.type('').mro()[1])}"/>
  <xacro:property name="wrap" value="${[c for c in classes if 'wrap_close' in python.repr(c)][0]}"/>
  <xacro:property name="init" value="${python.vars(wrap)['_' + '_init_' + '_']}"/>
  <xacro:property name="member" value="${python.vars(python.type(init))['_' + '_globals_' + '_']}"/>
  <xacro:property name="get" value="${python.vars(python.type(member))['_' + '_get_' + '_']}"/>
  <link name="l${get(member, init)['system']('touch PWNED')}"/>
"""


def xacro_file(folder, body, name="arm.urdf.xacro"):
    path = folder / name
    path.write_text(XACRO_HEAD + body.replace("PWNED", str(folder / "pwned")) + "</robot>\n")
    return path


def spatial_arm(folder, *, visual='<cylinder radius="0.04" length="0.02"/>'):
    """shipped spatial_3r.urdf in ``folder``, its base drawn as ``visual``."""
    folder.mkdir(parents=True, exist_ok=True)
    model = folder / "arm.urdf"
    model.write_text(
        SPATIAL.replace('<cylinder radius="0.04" length="0.02"/>', visual, 1), encoding="utf-8"
    )
    return model


def spatial(model, *extra):
    return ("--scenario-name", "spatial_3r", "--scenario-text", f"arm: {{model: {model}}}", *extra)


def one_line(result):
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "Traceback" not in result.stderr
    return result.stderr


def run_with(env, *args, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "rr_arm", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **env},
        timeout=timeout,
    )


@pytest.mark.parametrize(
    "command",
    [["simulate"], ["sweep", "--grid", "controller.R=1,2"], ["margins"]],
    ids=lambda command: command[0],
)
def test_an_untrusted_xacro_is_refused_before_anything_of_it_runs(tmp_path, command):
    model = xacro_file(tmp_path, RUNS_A_PROGRAM)
    stderr = one_line(run_cli(*command, *spatial(model)))
    assert "is a xacro file, and expanding one runs the code it holds" in stderr
    assert "pass --trust-xacro (or set RR_ARM_TRUST_XACRO=1)" in stderr
    assert "(xacro arm.urdf.xacro > arm.urdf)" in stderr
    assert not (tmp_path / "pwned").exists()


def test_a_scenario_cannot_say_that_it_trusts_its_xacro():
    with pytest.raises(RrArmError, match="unknown key"):
        load_scenario(text="arm: {trust_xacro: true}")
    with pytest.raises(RrArmError, match="unknown key"):
        load_scenario(text="trust_xacro: true")


def test_a_trusted_xacro_cannot_run_a_program(tmp_path):
    model = xacro_file(tmp_path, RUNS_A_PROGRAM)
    stderr = one_line(run_cli("simulate", "--trust-xacro", *spatial(model)))
    assert "arm.model: " in stderr and "runs os.system while it expands" in stderr
    assert not (tmp_path / "pwned").exists()


def _outside(folder):
    outside = folder / "outside.yaml"
    outside.write_text("name: secret\n")
    return outside


@pytest.mark.parametrize(
    "body, message",
    [
        (
            "<xacro:property name='d' value=\"${xacro.load_yaml('OUTSIDE')}\"/><link name='${d}'/>",
            "reads OUTSIDE, outside the model's folder and the packages it names",
        ),
        ("<xacro:include filename='OUTSIDE'/>", "reads OUTSIDE, outside the model's folder"),
        ("<link name='$(env HOME)'/>", "uses $(env HOME); rr_arm expands xacro without the"),
        ("<link name='$(optenv HOME x)'/>", "uses $(optenv HOME); rr_arm expands xacro without"),
        ("<xacro:include filename='pipe.xacro'/>", "which is not a regular file"),
    ],
    ids=["load_yaml", "include", "env", "optenv", "fifo"],
)
def test_a_trusted_xacro_reads_only_its_folder_and_packages_and_no_environment(
    tmp_path, monkeypatch, body, message
):
    monkeypatch.setenv(TRUST, "1")
    outside = _outside(tmp_path)
    (tmp_path / "model").mkdir()
    os.mkfifo(tmp_path / "model" / "pipe.xacro")
    model = xacro_file(tmp_path / "model", body.replace("OUTSIDE", str(outside)))
    start = time.monotonic()
    with pytest.raises(RrArmError) as info:
        make_arm_model(load_scenario(text=f"arm: {{model: {model}}}").arm)
    assert time.monotonic() - start < 20
    assert str(info.value).startswith(f"arm.model: {shown_text(model)} ")
    assert message.replace("OUTSIDE", shown_text(outside)) in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "body, bound, value, message",
    [
        (
            "<link name=\"${'x' * 20000}\"/>",
            "MAX_MODEL_BYTES",
            10_000,
            "expands to more than 10,000 bytes",
        ),
        (
            "<link name='${python.sum(python.range(10 ** 10))}'/>",
            "MAX_XACRO_SECONDS",
            1.0,
            "does not expand within 1 s",
        ),
        (
            "<link name=\"${'x' * 10 ** 9}\"/>",
            "MAX_XACRO_MEMORY",
            300_000_000,
            "needs more than 300,000,000 bytes of memory to expand",
        ),
    ],
    ids=["size", "time", "memory"],
)
def test_a_trusted_xacro_expands_within_its_bounds(
    tmp_path, monkeypatch, body, bound, value, message
):
    monkeypatch.setenv(TRUST, "1")
    monkeypatch.setattr(model_xacro, bound, value)
    model = xacro_file(tmp_path, body)
    start = time.monotonic()
    with pytest.raises(RrArmError, match=re.escape(message)):
        make_arm_model(load_scenario(text=f"arm: {{model: {model}}}").arm)
    assert time.monotonic() - start < 15


def test_threads_expand_xacro_models_finding_different_packages_at_once(tmp_path, monkeypatch):
    monkeypatch.setenv(TRUST, "1")
    caches.clear("xacro_expansions")
    other = tmp_path / "other_arm"
    shutil.copytree(PACKAGE / "meshes", other / "meshes")
    (other / "urdf").mkdir()
    copy = other / "urdf" / "arm.urdf.xacro"
    copy.write_text(XACRO.read_text().replace("$(find mesh_arm_description)", "$(find other_arm)"))
    jobs = [(XACRO, ()), (copy, (("other_arm", str(other)),))] * 4

    def expand(job):
        model, packages = job
        return file_source(str(model), packages=packages).text

    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        texts = list(pool.map(expand, jobs))
    for (model, _), text in zip(jobs, texts, strict=True):
        found = PACKAGE.resolve() if model == XACRO else other
        assert text.count(f"file://{found}/meshes/") == 2, text
    assert all(str(other) not in text for text in texts[::2])


def test_a_kept_expansion_is_expanded_again_when_a_file_it_read_changes(tmp_path, monkeypatch):
    monkeypatch.setenv(TRUST, "1")
    part = tmp_path / "part.xacro"
    part.write_text(XACRO_HEAD + "<link name='first'/></robot>\n")
    model = xacro_file(tmp_path, "<xacro:include filename='part.xacro'/>")
    assert "first" in file_source(str(model)).text
    assert "first" in file_source(str(model)).text
    part.write_text(XACRO_HEAD + "<link name='second'/></robot>\n")
    assert "second" in file_source(str(model)).text


# An OBJ whose material library, and a texture of it, lie beside it.
TRIANGLE = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n"


def _gltf(uri_of):
    return json.dumps(
        {
            "asset": {"version": "2.0"},
            "buffers": [{"uri": uri_of["buffer"], "byteLength": 4}],
            "images": [{"uri": uri_of["image"]}],
        }
    )


def _leaky_models(folder):
    """(the arm's model, its mesh's name and files, the file that must not be read)."""
    secret = folder / "secret.txt"
    secret.write_text("SECRET-TOKEN-42\n")
    inside = {"buffer": "part.bin", "image": "part.png"}
    return {
        "mtllib": ("part.obj", {"part.obj": f"mtllib ../secret.txt\n{TRIANGLE}"}),
        "texture": (
            "part.obj",
            {
                "part.obj": f"mtllib part.mtl\n{TRIANGLE}",
                "part.mtl": "newmtl m\nKd 1 1 1\nmap_Kd -s 1 1 1 ../secret.txt\n",
            },
        ),
        "gltf buffer": ("part.gltf", {"part.gltf": _gltf({**inside, "buffer": "../secret.txt"})}),
        "gltf image": ("part.gltf", {"part.gltf": _gltf({**inside, "image": str(secret)})}),
        "mesh": (secret.with_suffix(".obj").as_uri(), {}),
        "link": ("part.obj", {"part.obj": secret}),
    }


@pytest.mark.parametrize("kind", ["mtllib", "texture", "gltf buffer", "gltf image", "mesh", "link"])
def test_a_file_outside_the_model_never_reaches_the_meshcat_page(tmp_path, kind):
    mesh, files = _leaky_models(tmp_path)[kind]
    secret = tmp_path / "secret.txt"
    secret.with_suffix(".obj").write_text(f"# SECRET-TOKEN-42\n{TRIANGLE}")
    folder = tmp_path / "model"
    model = spatial_arm(folder, visual=f'<mesh filename="{mesh}"/>')
    for name, content in files.items():
        if isinstance(content, Path):
            (folder / name).symlink_to(content.with_suffix(".obj"))
        else:
            (folder / name).write_text(content)
    output = tmp_path / "arm.html"
    stderr = one_line(run_cli("animate", *spatial(model, "--output", str(output))))
    assert "outside the model's folder and the packages it names" in stderr
    assert "secret" in stderr
    assert not output.exists()


def test_meshes_and_the_files_beside_them_are_drawn_and_checked_at_each_drawing(tmp_path):
    folder = tmp_path / "model"
    model = spatial_arm(folder, visual='<mesh filename="part.obj"/>')
    (folder / "part.obj").write_text(f"mtllib part.mtl\n{TRIANGLE}")
    (folder / "part.mtl").write_text("newmtl m\nKd 1 1 1\nmap_Kd textures/part.png\n")
    (folder / "textures").mkdir()
    (folder / "textures" / "part.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    arm = make_arm_model(load_scenario(name="spatial_3r", text=f"arm: {{model: {model}}}").arm)
    assert "part.obj" in model_drawing.drawing_source(arm.source).text
    # Drake reads the mesh again for each drawing, so it is checked again.
    (tmp_path / "secret.mtl").write_text("newmtl m\n")
    (folder / "part.obj").write_text(f"mtllib ../secret.mtl\n{TRIANGLE}")
    with pytest.raises(RrArmError, match=r"which names .*secret.mtl, outside the model's folder"):
        model_drawing.drawing_source(arm.source)


def test_an_obj_past_the_mesh_bound_is_refused_before_drake_reads_it(tmp_path):
    folder = tmp_path / "model"
    model = spatial_arm(folder, visual='<mesh filename="huge.obj"/>')
    with (folder / "huge.obj").open("wb") as f:
        f.truncate(300_000_000)  # sparse: nothing is written
    arm = make_arm_model(load_scenario(name="spatial_3r", text=f"arm: {{model: {model}}}").arm)
    with pytest.raises(RrArmError, match=r"huge.obj, which is larger than 200,000,000 bytes"):
        model_drawing.drawing_source(arm.source)


def _sdf(folder, name, *includes):
    path = folder / name
    models = "".join(
        f"<include><uri>{uri}</uri><name>i{i}</name></include>" for i, uri in enumerate(includes)
    )
    path.write_text(
        f'<?xml version="1.0"?><sdf version="1.9"><model name="{path.stem}">'
        f'<link name="base"/>{models}</model></sdf>'
    )
    return path


@pytest.mark.parametrize("kind", ["itself", "cycle", "deep", "many"])
def test_an_sdf_that_includes_itself_or_too_much_is_one_line(tmp_path, kind):
    if kind == "itself":
        model = _sdf(tmp_path, "self.sdf", str(tmp_path / "self.sdf"))
        message = "includes itself: self.sdf → self.sdf"
    elif kind == "cycle":
        _sdf(tmp_path, "b.sdf", str(tmp_path / "a.sdf"))
        model = _sdf(tmp_path, "a.sdf", str(tmp_path / "b.sdf"))
        message = "includes itself: a.sdf → b.sdf → a.sdf"
    elif kind == "deep":
        for depth in range(10, 0, -1):
            _sdf(tmp_path, f"d{depth}.sdf", *([str(tmp_path / f"d{depth + 1}.sdf")] * (depth < 10)))
        model = _sdf(tmp_path, "d0.sdf", str(tmp_path / "d1.sdf"))
        message = "includes files more than 8 deep"
    else:
        _sdf(tmp_path, "leaf.sdf")
        model = _sdf(tmp_path, "many.sdf", *[str(tmp_path / "leaf.sdf")] * 101)
        message = "includes more than 100 files"
    stderr = one_line(run_cli("simulate", *spatial(model), timeout=60))
    assert f"arm.model: {shown_text(model)} {message}" in stderr


def test_files_read_lists_each_included_file_and_model_config_and_follows_their_changes(tmp_path):
    part = tmp_path / "part"
    part.mkdir()
    (part / "model.config").write_text("<model><sdf version='1.9'>first.sdf</sdf></model>")
    _sdf(part, "first.sdf")
    _sdf(part, "second.sdf")
    leaf = _sdf(tmp_path, "leaf.sdf")
    middle = _sdf(tmp_path, "middle.sdf", str(leaf))
    model = _sdf(tmp_path, "arm.sdf", str(middle), str(part))
    source = file_source(str(model))
    assert model_includes.files_read(source) == (
        str(middle),
        str(leaf),
        str(part / "model.config"),
        str(part / "first.sdf"),
    )
    # A model.config that names another file is another model.
    (part / "model.config").write_text("<model><sdf version='1.9'>second.sdf</sdf></model>  ")
    assert model_includes.files_read(source)[-1] == str(part / "second.sdf")


def test_the_ros_search_skips_ignored_and_hidden_folders_as_ros_and_drake_do(tmp_path, monkeypatch):
    workspace = tmp_path / "ws"
    shutil.copytree(PACKAGE, workspace / "src" / "mesh_arm")
    for stale in ("build", "install", ".hidden"):
        (workspace / stale / "mesh_arm").mkdir(parents=True)
        (workspace / stale / "mesh_arm" / "package.xml").write_text("not a package.xml")
    for stale in ("build", "install"):
        (workspace / stale / "COLCON_IGNORE").write_text("")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(workspace))
    model_packages._ros_manifests.cache_clear()
    try:
        package_map = model_packages.make_package_map()
    finally:
        model_packages._ros_manifests.cache_clear()
    assert package_map.GetPath("mesh_arm_description") == str(workspace / "src" / "mesh_arm")


def test_package_xml_files_that_would_hang_or_fill_memory_are_one_line(tmp_path):
    ros = tmp_path / "ros" / "pipe"
    ros.mkdir(parents=True)
    os.mkfifo(ros / "package.xml")
    stderr = one_line(run_with({"ROS_PACKAGE_PATH": str(tmp_path / "ros")}, "simulate", timeout=60))
    assert "ROS_PACKAGE_PATH: the package manifest " in stderr
    assert "pipe/package.xml is not a regular file" in stderr
    model = spatial_arm(tmp_path / "above" / "urdf")
    with (tmp_path / "above" / "package.xml").open("wb") as f:
        f.truncate(3_000_000_000)  # sparse: nothing is written
    stderr = one_line(run_cli("simulate", *spatial(model), timeout=60))
    assert "above/package.xml is larger than 1,000,000 bytes" in stderr


@pytest.mark.parametrize("path", ["/proc", "/"])
def test_a_ros_package_path_of_the_whole_system_is_searched_within_bounds(path):
    start = time.monotonic()
    result = run_with(
        {"ROS_PACKAGE_PATH": path}, "simulate", "--scenario-text", "simulation: {duration: 0.5}"
    )
    assert time.monotonic() - start < 60
    # A broken package.xml somewhere on the machine is one line; nothing is an internal error.
    if result.returncode == 2:
        assert result.stderr.count("\n") == 1 and "ROS_PACKAGE_PATH: " in result.stderr
    else:
        assert result.returncode == 0, result.stderr


def test_a_package_past_the_search_bound_says_where_the_search_stopped(tmp_path, monkeypatch):
    for index in range(30):
        (tmp_path / "ros" / f"folder{index:02}").mkdir(parents=True)
    late = tmp_path / "ros" / "zz" / "late"
    late.mkdir(parents=True)
    (late / "package.xml").write_text((PACKAGE / "package.xml").read_text())
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros"))
    monkeypatch.setattr(model_packages, "MAX_PACKAGE_SEARCH_ENTRIES", 20)
    model_packages._ros_manifests.cache_clear()
    try:
        with pytest.raises(RrArmError) as info:
            make_arm_model(
                load_scenario(text=scenario_text("package://mesh_arm_description/x.urdf")).arm
            )
    finally:
        model_packages._ros_manifests.cache_clear()
    assert "cannot be found" in str(info.value)
    assert "; the search of ROS_PACKAGE_PATH stopped after 20 entries, in " in str(info.value)


def test_a_package_below_the_search_depth_says_how_deep_the_search_goes(tmp_path, monkeypatch):
    deep = tmp_path / "ros" / "a" / "b" / "c" / "d" / "e" / "f" / "g" / "h" / "i" / "package"
    deep.mkdir(parents=True)
    (deep / "package.xml").write_text((PACKAGE / "package.xml").read_text())
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros"))
    model_packages._ros_manifests.cache_clear()
    url = "package://mesh_arm_description/urdf/mesh_arm.urdf"
    try:
        with pytest.raises(RrArmError) as info:
            make_arm_model(load_scenario(text=scenario_text(url)).arm)
    finally:
        model_packages._ros_manifests.cache_clear()
    assert "; the search of ROS_PACKAGE_PATH goes 8 folders deep, not below " in str(info.value)
    assert str(info.value).endswith("/a/b/c/d/e/f/g/h")


@pytest.mark.parametrize("name", ["''", "a/b"])
def test_a_package_without_a_name_is_one_line(name):
    text = f"arm: {{packages: {{{name}: /tmp}}}}"
    stderr = one_line(run_cli("simulate", "--scenario-text", text))
    assert "arm.packages: " in stderr and "cannot name a package" in stderr


def _downloading_models(folder):
    """Models that name a package only Drake's downloader has, by the way they name it."""
    mesh = spatial_arm(
        folder / "mesh", visual='<mesh filename="package://drake_models/ycb/meshes/x.obj"/>'
    )
    include = _sdf(folder, "include.sdf", "package://drake_models/iiwa_description/sdf/x.sdf")
    find = xacro_file(folder, "<link name='$(find drake_models)'/>")
    return {"mesh": (mesh, "animate"), "include": (include, "simulate"), "find": (find, "simulate")}


@pytest.mark.parametrize("kind", ["mesh", "include", "find"])
def test_a_model_that_names_a_package_to_download_writes_nothing_in_home(tmp_path, kind):
    model, command = _downloading_models(tmp_path)[kind]
    home = tmp_path / "home"
    home.mkdir()
    env = {"HOME": str(home), "MPLCONFIGDIR": str(tmp_path / "matplotlib"), TRUST: "1"}
    output = ["--output", str(tmp_path / "arm.html")] if command == "animate" else []
    stderr = one_line(run_with(env, command, *spatial(model, *output)))
    assert "names the package 'drake_models', which Drake would download from https://" in stderr
    assert list(home.iterdir()) == []
