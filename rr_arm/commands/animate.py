"""Write a GIF (and an MP4 where ffmpeg is installed) of the arm following the path.

Simulate one scenario and animate it with Drake's PlanarSceneGraphVisualizer
in the task plane (for a spatial task, the plane its path and arm move in,
framed on the arm's drawn geometry): the path, the tip's trail, the
reference and the time. Writes an MP4 beside the GIF where ffmpeg
is installed. An --output ending in .html is a Meshcat recording that plays
offline in a browser.
"""

import contextlib
from pathlib import Path

from rr_arm.commands.common import Command, FlagError, Output, load, progress


def add_options(parser):
    parser.add_argument(
        "--output",
        metavar="arm.gif",
        default="arm.gif",
        help="a .gif (and an .mp4 beside it), or an .html Meshcat recording (default: arm.gif)",
    )
    parser.add_argument(
        "--fps",
        type=int,
        default=25,
        help="frames per second, recorded and played (default 25: 40 ms frames, real time)",
    )


def run(args, outputs):
    from rr_arm.animation import ffmpeg_available, write_animation

    if not 1 <= args.fps <= 120:
        raise FlagError("--fps", f"must lie in [1, 120] frames per second, got {args.fps}")
    output = Path(args.output)
    paths = [output]
    if output.suffix.lower() == ".gif" and ffmpeg_available():
        paths.append(outputs.add(output.with_suffix(".mp4"), "--output (its .mp4)"))
    scenario = load(args, outputs)
    for path in write_animation(scenario, paths, fps=args.fps, progress=_encoding_bar):
        print(f"wrote {path}")
    if len(paths) == 1 and output.suffix.lower() == ".gif":
        print("(no MP4: ffmpeg is not installed)")


def _encoding_bar(path):
    """The progress of encoding ``path``: a context manager yielding a (frame, total) callback."""

    @contextlib.contextmanager
    def bar():
        with progress(f"encoding {path.name}", "frame") as update:
            yield lambda frame, total: update.set(frame + 1, total)

    return bar()


# The files and folders it writes, each named by one of its options.
OUTPUTS = (Output("--output", "file", names=("arm.gif", "arm.html"), suffixes=(".gif", ".html")),)

COMMAND = Command("animate", __doc__, add_options, run, OUTPUTS)
