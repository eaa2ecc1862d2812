import numpy as np
import pytest
from PIL import Image

from rr_arm.animation import ffmpeg_available
from rr_arm.cli import main
from rr_arm.plot_layout import TaskView


def test_animate_writes_a_gif_of_at_least_50_frames(tmp_path, capsys):
    output = tmp_path / "arm.gif"
    status = main(
        ["animate", "--scenario-text", "simulation: {duration: 2.0}", "--output", str(output)]
    )
    assert status == 0
    with Image.open(output) as gif:
        assert gif.n_frames >= 50
        assert gif.size[0] >= 400 and gif.size[1] >= 400
        first = gif.convert("RGB").getcolors(maxcolors=1 << 16)
        gif.seek(gif.n_frames - 1)
        last = gif.convert("RGB").getcolors(maxcolors=1 << 16)
    assert first != last, "the arm moves between the first and last frames"
    names = {path.name for path in tmp_path.iterdir()}
    assert names == ({"arm.gif", "arm.mp4"} if ffmpeg_available() else {"arm.gif"})


@pytest.mark.skipif(not ffmpeg_available(), reason="ffmpeg is not installed")
def test_animate_also_writes_mp4_with_ffmpeg(tmp_path):
    output = tmp_path / "arm.gif"
    assert (
        main(["animate", "--scenario-text", "simulation: {duration: 0.5}", "--output", str(output)])
        == 0
    )
    mp4 = tmp_path / "arm.mp4"
    assert mp4.stat().st_size > 1000
    assert mp4.read_bytes()[4:8] == b"ftyp"


@pytest.mark.parametrize(
    "args, match",
    [
        (["--output", "arm.png"], "--output: must end in .gif"),
        (["--fps", "0"], "--fps: must lie in [1, 120]"),
        (
            ["--output", "/no/such/dir/arm.gif"],
            "--output: /no/such/dir/arm.gif: its directory /no/such/dir does not exist",
        ),
    ],
)
def test_animate_bad_arguments(capsys, args, match):
    assert main(["animate", *args]) == 2
    assert match in capsys.readouterr().err


def test_the_meshcat_path_is_a_tube_of_its_radius_around_the_path():
    from rr_arm.replay import path_tube

    # A quarter circle of radius 0.5 m with a repeated end (the path held at the goal).
    angles = np.linspace(0.0, np.pi / 2, 50)
    points = np.c_[0.5 * np.cos(angles), 0.5 * np.sin(angles), np.zeros(50)]
    points = np.vstack([points, points[-1:], points[-1:]])
    sides = 12
    vertices, faces = path_tube(points, radius=0.01, sides=sides)
    assert vertices.shape == (50 * sides, 3)
    assert faces.shape == (2 * sides * 49, 3) and faces.min() == 0
    assert faces.max() == len(vertices) - 1
    rings = vertices.reshape(50, sides, 3)
    offsets = rings - points[:50, None, :]
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=2), 0.01, rtol=1e-12)
    # Each ring is square to the circle: its offsets have no tangential part
    # (central differences are exact on a circle; the end rings lean by half a step).
    tangents = np.c_[-np.sin(angles), np.cos(angles), np.zeros(50)]
    along = np.abs(np.einsum("kjs,ks->kj", offsets, tangents))
    assert along[1:-1].max() < 1e-9
    assert along.max() < 0.01 * np.sin(angles[1] / 2 + 1e-9)
    # Every triangle faces away from the path.
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    normals = np.cross(b - a, c - a)
    centre_of_ring = points[:50][faces[:, 0] // sides]
    assert (np.einsum("fs,fs->f", normals, a - centre_of_ring) > 0).all()


# Joint points spread square to the path, more than the path spreads along
# it: the plane that best fits the points alone would hide the path.
_ARM_ACROSS = {
    "x": [[0.0, 0.0, 0.0], [0.0, 0.0, 0.8], [0.0, 0.6, 0.8], [0.0, -0.6, 0.4]],
    "y": [[0.0, 0.0, 0.0], [0.0, 0.0, 0.8], [0.6, 0.0, 0.8], [-0.6, 0.0, 0.4]],
    "z": [[0.0, 0.0, 0.3], [0.8, 0.0, 0.3], [0.8, 0.6, 0.3], [-0.4, -0.6, 0.3]],
}


@pytest.mark.parametrize("axis", "xyz")
def test_a_spatial_view_draws_a_straight_path_at_its_full_length(axis):
    direction = np.eye(3)["xyz".index(axis)]
    path = np.array([0.3, 0.1, 0.4]) + np.linspace(0.0, 0.39, 50)[:, None] * direction
    view = TaskView.facing(("x", "y", "z"), path=path, arm_points=_ARM_ACROSS[axis])
    drawn = view.task(path)
    assert np.linalg.norm(drawn[-1] - drawn[0]) >= 0.99 * 0.39
    # Orthonormal rows: an orthographic view, which keeps lengths in its plane.
    np.testing.assert_allclose(view.matrix @ view.matrix.T, np.eye(2), atol=1e-12)


def _look_at_every_frame(animation, look):
    """Draws each frame of ``animation`` as saving it would, and calls ``look(figure)`` on it."""
    from matplotlib.animation import AbstractMovieWriter

    class Probe(AbstractMovieWriter):
        def setup(self, fig, outfile, dpi=None):  # abstract in the base class
            super().setup(fig, outfile, dpi)

        def grab_frame(self, **savefig_kwargs):
            look(self.fig)

        def finish(self):
            pass

    animation.save("unused.gif", writer=Probe())


@pytest.mark.parametrize(
    "direction",
    [np.array([-1.0, 0.0, 0.0]), -TaskView.OBLIQUE],
    ids=["along -x", "along the default camera's line of sight"],
)
def test_a_spatial_animation_shows_the_path_and_all_of_the_arm(tmp_path, direction):
    # spatial_3r on a base plate 0.45 m in radius, far wider than its joints
    # reach behind it, making a straight move of 0.39 m from its home tip.
    # The default camera, which the animation once used, draws the second
    # move as a point.
    from importlib.resources import files

    from rr_arm import load_scenario, make_design, simulate_design
    from rr_arm.animation import record_animation
    from rr_arm.arm_models import make_arm_model

    urdf = (files("rr_arm") / "models" / "spatial_3r.urdf").read_text()
    plate = '<cylinder radius="0.04" length="0.02"/>'
    assert urdf.count(plate) == 1
    model = tmp_path / "spatial_3r_on_a_plate.urdf"
    model.write_text(urdf.replace(plate, '<cylinder radius="0.45" length="0.02"/>'))
    arm = f"arm: {{model: '{model}'}}"
    kinematics = make_arm_model(load_scenario(name="spatial_3r", text=arm).arm).kinematics()
    goal = kinematics.forward(kinematics.home_joint_positions) + 0.39 * direction
    scenario = load_scenario(
        name="spatial_3r",
        text=f"{arm}\ntrajectory: {{goal: {goal.tolist()}}}\nsimulation: {{duration: 5.0}}",
    )
    design = make_design(scenario)
    result = simulate_design(design)
    animation = record_animation(
        result, arm_config=design.simulated_arm.config, kinematics=design.simulated_kinematics
    )
    frames = []

    def look(fig):
        (ax,) = fig.get_axes()
        (path,) = [line for line in ax.get_lines() if line.get_label() == "path"]
        frames.append(
            {
                "path": path.get_xydata(),
                "limits": (ax.get_xlim(), ax.get_ylim()),
                "patches": [patch.get_path().vertices.copy() for patch in ax.patches],
            }
        )

    _look_at_every_frame(animation, look)
    assert len(frames) >= 5.0 * 25
    length = np.linalg.norm(result.path[-1, :3] - result.path[0, :3])
    assert length == pytest.approx(0.39, rel=1e-6)
    drawn = frames[0]["path"]
    assert np.linalg.norm(drawn[-1] - drawn[0]) >= 0.99 * length
    for frame in frames:
        (x0, x1), (y0, y1) = frame["limits"]
        # Every drawn patch of the arm, its plate's and links' shapes and all,
        # inside the axes, clear of their edges.
        border = 0.02 * (x1 - x0)
        assert len(frame["patches"]) >= 4
        for vertices in frame["patches"]:
            assert (vertices[:, 0] >= x0 + border).all() and (vertices[:, 0] <= x1 - border).all()
            assert (vertices[:, 1] >= y0 + border).all() and (vertices[:, 1] <= y1 - border).all()
