import numpy as np
import pytest
from PIL import Image

from rr_arm.animation import ffmpeg_available
from rr_arm.cli import main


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
