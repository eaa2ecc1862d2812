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
