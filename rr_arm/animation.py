"""An animation of a run, drawn by Drake's PlanarSceneGraphVisualizer from the URDF geometry."""

import shutil

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.planar_scenegraph_visualizer import PlanarSceneGraphVisualizer

from rr_arm.plotting import PATH_COLOUR, REFERENCE_COLOUR, draw_workspace
from rr_arm.replay import AddJointReplay

# The world's x–y plane seen from +z: view x = world x, view y = world y.
T_VW_XY = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
# 1/32 s has an exact binary representation (Drake's default draw period).
DEFAULT_FRAME_PERIOD = 1.0 / 32


class _RunVisualizer(PlanarSceneGraphVisualizer):
    """Drake's planar visualizer, plus the tip's trail and the held fixed point of a run.

    The base class draws the arm's geometry and writes the time in the title.
    """

    def __init__(self, scene_graph, *, result, **kwargs):
        super().__init__(scene_graph, **kwargs)
        self._result = result
        (self._trail,) = self.ax.plot([], [], ":", color="k", lw=1.2, label="end effector")
        (self._held,) = self.ax.plot(
            [], [], "x", color=REFERENCE_COLOUR, ms=10, mew=2, label="held fixed point x̄"
        )

    def draw(self, context):
        super().draw(context)
        count = int(np.searchsorted(self._result.time, context.get_time(), side="right"))
        self._trail.set_data(
            self._result.ee_position[:count, 0], self._result.ee_position[:count, 1]
        )
        self._held.set_data(
            [self._result.reference[count - 1, 0]], [self._result.reference[count - 1, 1]]
        )


def record_animation(result, *, link_lengths, workspace, frame_period=DEFAULT_FRAME_PERIOD):
    """Replays a run's joint angles through SceneGraph and records each frame.

    The replay diagram is rr_arm.replay.AddJointReplay →
    PlanarSceneGraphVisualizer, with the arm's URDF geometry seen in the x–y
    plane. The path and the workspace are drawn underneath.

    Args:
        result: a SimulationResult.
        link_lengths: the simulated arm's [L1, L2] (m).
        workspace: the Workspace to draw.
        frame_period: time between frames (s).

    Returns:
        A matplotlib FuncAnimation, one frame per ``frame_period``.
    """
    builder = DiagramBuilder()
    scene_graph = AddJointReplay(builder=builder, result=result, link_lengths=link_lengths)
    reach = 1.1 * workspace.outer_radius
    visualizer = builder.AddNamedSystem(
        "visualizer",
        _RunVisualizer(
            scene_graph,
            result=result,
            T_VW=T_VW_XY,
            xlim=[-reach, reach],
            ylim=[-reach, reach],
            draw_period=frame_period,
            show=False,
        ),
    )
    builder.Connect(scene_graph.get_query_output_port(), visualizer.get_geometry_query_input_port())
    ax = visualizer.ax
    ax.axis("on")
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    draw_workspace(ax, workspace)
    ax.plot(
        result.path[:, 0], result.path[:, 1], "-", color=PATH_COLOUR, lw=2, zorder=-1, label="path"
    )
    ax.plot(*result.path[0], "s", color=PATH_COLOUR, mec="k", ms=8, zorder=-1)
    ax.plot(*result.goal, "*", color=PATH_COLOUR, mec="k", ms=14, zorder=-1)
    ax.legend(loc="lower left", fontsize="small")
    visualizer.fig.subplots_adjust(left=0.12, right=0.97, bottom=0.09, top=0.94)

    simulator = Simulator(builder.Build())
    visualizer.start_recording()
    simulator.AdvanceTo(result.time[-1])
    visualizer.stop_recording()
    return visualizer.get_recording_as_animation(repeat=False)


def ffmpeg_available():
    """Whether matplotlib can write MP4 here: it needs the ffmpeg program."""
    return shutil.which("ffmpeg") is not None


def save_animation(animation, path, *, fps, progress=None):
    """Encodes ``animation`` to ``path`` (GIF with Pillow, MP4 with ffmpeg).

    Args:
        progress: a callable (frame index, frame count), e.g. a tqdm update.
    """
    from matplotlib import animation as mpl_animation

    if str(path).endswith(".mp4"):
        writer = mpl_animation.FFMpegWriter(fps=fps)
    else:
        writer = mpl_animation.PillowWriter(fps=fps)
    try:
        animation.save(str(path), writer=writer, dpi=80, progress_callback=progress)
    except Exception as e:
        # Interrupted before a frame is written, matplotlib's PillowWriter
        # fails to finish (IndexError) and hides the KeyboardInterrupt.
        if isinstance(e.__context__, KeyboardInterrupt):
            raise e.__context__ from None
        raise
