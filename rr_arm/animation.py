"""An animation of a run, drawn by Drake's PlanarSceneGraphVisualizer from the URDF geometry."""

import contextlib
import shutil

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.planar_scenegraph_visualizer import PlanarSceneGraphVisualizer

from rr_arm.plot_layout import PATH_COLOR, PLOT_STYLE, REFERENCE_COLOR, TaskView
from rr_arm.plotting import draw_workspace
from rr_arm.replay import AddJointReplay

# 25 frames per second: a frame time of exactly 40 ms, which GIF stores in
# whole milliseconds, so the animation plays in real time.
DEFAULT_FPS = 25
DEFAULT_FRAME_PERIOD = 1.0 / DEFAULT_FPS

# The plots' style, without their grid: the arm's geometry is drawn on plain axes.
ANIMATION_STYLE = {**PLOT_STYLE, "axes.grid": False}
# How far the arm's geometry reaches either side of its links' centre lines (m),
# at least its joints' and base's radii: what the direction arrows keep clear of.
ARM_HALF_WIDTH = 0.05
# The border around a spatial task's drawn geometry and path, as a fraction
# of their larger extent in the view, each side.
SPATIAL_MARGIN = 0.06


class _RunVisualizer(PlanarSceneGraphVisualizer):
    """Drake's planar visualizer, plus the tip's trail and the reference of a run.

    The base class draws the arm's geometry; the title is the time, in s.
    """

    def __init__(self, scene_graph, *, result, view, **kwargs):
        super().__init__(scene_graph, **kwargs)
        self._result = result
        self._ee = view.task(result.ee_position)
        self._reference = view.task(result.reference)
        (self._trail,) = self.ax.plot([], [], ":", color="k", lw=1.2, label="end effector")
        (self._held,) = self.ax.plot(
            [], [], "x", color=REFERENCE_COLOR, ms=10, mew=2, label="reference x̄"
        )

    def draw(self, context):
        super().draw(context)
        time = context.get_time()
        # The base class titles the frame "t = 1.5"; this one gives the unit.
        self.ax.set_title(f"t = {time:.1f} s")
        count = int(np.searchsorted(self._result.time, time, side="right"))
        self._trail.set_data(self._ee[:count, 0], self._ee[:count, 1])
        self._held.set_data([self._reference[count - 1, 0]], [self._reference[count - 1, 1]])


def _frame_times(result, frame_period):
    """The times of an animation's frames (s), one every ``frame_period`` up to the run's end."""
    times = np.arange(0.0, result.time[-1] + 0.5 * frame_period, frame_period)
    return np.minimum(times, result.time[-1])


def _arm_at_frames(result, kinematics, times):
    """The arm's links (world points, one k×3 polyline per frame) at each of ``times``.

    The joint positions are the replay's first-order hold of the logged ones.
    """
    joints = np.column_stack([np.interp(times, result.time, q) for q in result.joint_positions.T])
    return [kinematics.link_points(q) for q in joints]


def _drawn_extent(diagram, visualizer, geometry, times):
    """The view box (lower, upper corners) that ``geometry`` covers as drawn at ``times``.

    Each frame is drawn as the recording will draw it, and the box holds
    every vertex of every patch: the meshes' and shapes' projections, not
    just the joints.
    """
    context = diagram.CreateDefaultContext()
    own = visualizer.GetMyContextFromRoot(context)
    vertices = []
    for time in times:
        context.SetTime(time)
        visualizer.draw(own)
        vertices += [patch.get_path().vertices.copy() for patch in geometry]
    vertices = np.vstack(vertices)
    return vertices.min(axis=0), vertices.max(axis=0)


def record_animation(
    result, *, arm_config, kinematics, workspace=None, frame_period=DEFAULT_FRAME_PERIOD
):
    """Replays a run's joint positions through SceneGraph and records each frame.

    The replay diagram is rr_arm.replay.AddJointReplay →
    PlanarSceneGraphVisualizer, with the arm's model geometry seen in its
    task plane. A spatial task is seen square to its motion
    (``TaskView.facing``: the path at its full extent) and framed on its
    geometry as drawn in every frame, meshes and all, with a margin. The
    path and the workspace are drawn underneath, the legend below the axes;
    a spatial view's x, y, z arrows go in a corner that the arm reaches in
    no frame.

    Args:
        result: a SimulationResult.
        arm_config: the simulated arm's ArmConfig, whose model is drawn.
        kinematics: its ArmKinematics, to choose and frame the view.
        workspace: the shipped 2R's Workspace ring to draw, or None.
        frame_period: time between frames (s).

    Returns:
        A matplotlib FuncAnimation, one frame per ``frame_period``.
    """
    import matplotlib

    with matplotlib.rc_context(ANIMATION_STYLE):
        return _record_animation(result, arm_config, kinematics, workspace, frame_period)


def _record_animation(result, arm_config, kinematics, workspace, frame_period):
    builder = DiagramBuilder()
    scene_graph = AddJointReplay(builder=builder, result=result, arm_config=arm_config)
    times = _frame_times(result, frame_period)
    arms_in_world = _arm_at_frames(result, kinematics, times)
    view = TaskView.facing(
        result.task_coordinates, path=result.path, arm_points=np.vstack(arms_in_world)
    )
    arms = [view.world(points) for points in arms_in_world]
    path = view.task(result.path)
    if workspace is not None:
        reach = 1.1 * workspace.outer_radius
        xlim, ylim = [-reach, reach], [-reach, reach]
    elif view.planar:
        points = np.vstack([path, *arms])
        low, high = points.min(axis=0), points.max(axis=0)
        half = 0.6 * (high - low).max() + 0.05
        centre = 0.5 * (low + high)
        xlim, ylim = [centre[0] - half, centre[0] + half], [centre[1] - half, centre[1] + half]
    else:
        # Square, as the limits framed on the drawn geometry below will be:
        # the visualizer sizes its figure by their aspect.
        xlim, ylim = [-1.0, 1.0], [-1.0, 1.0]
    visualizer = builder.AddNamedSystem(
        "visualizer",
        _RunVisualizer(
            scene_graph,
            result=result,
            view=view,
            T_VW=view.T_VW,
            xlim=xlim,
            ylim=ylim,
            draw_period=frame_period,
            show=False,
        ),
    )
    builder.Connect(scene_graph.get_query_output_port(), visualizer.get_geometry_query_input_port())
    diagram = builder.Build()
    fig, ax = visualizer.fig, visualizer.ax
    geometry = list(ax.patches)  # Drake's, posed at one time; the arms above stand in for them
    if not view.planar:
        points = np.vstack([*_drawn_extent(diagram, visualizer, geometry, times), path])
        low, high = points.min(axis=0), points.max(axis=0)
        half = 0.5 * (1.0 + 2 * SPATIAL_MARGIN) * (high - low).max()
        centre = 0.5 * (low + high)
        xlim, ylim = [centre[0] - half, centre[0] + half], [centre[1] - half, centre[1] + half]
    ax.axis("on")
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xlabel(view.labels[0])
    ax.set_ylabel(view.labels[1])
    if workspace is not None:
        draw_workspace(ax, workspace)
    ax.plot(path[:, 0], path[:, 1], "-", color=PATH_COLOR, lw=2, zorder=-1, label="path")
    ax.plot(*path[0], "s", color=PATH_COLOR, mec="k", ms=8, zorder=-1)
    ax.plot(*view.task(result.goal)[0], "*", color=PATH_COLOR, mec="k", ms=14, zorder=-1)

    # The legend goes in a band below the axes, which the figure grows to hold:
    # off the arm in every frame.
    width, height = fig.get_size_inches()
    margins = {"left": 0.12, "right": 0.97, "bottom": 0.09, "top": 0.94}
    legend = fig.legend(loc="lower center", ncols=2, frameon=False)
    fig.draw_without_rendering()
    band = legend.get_window_extent().height / fig.dpi + 0.05
    band = np.ceil(band * 10.0) / 10.0  # whole pixels at 80 dpi, and an even count
    fig.set_size_inches(width, height + band)
    fig.subplots_adjust(
        left=margins["left"],
        right=margins["right"],
        bottom=(margins["bottom"] * height + band) / (height + band),
        top=1.0 - (1.0 - margins["top"]) * height / (height + band),
    )
    # x, y, z arrows of a spatial view, in a corner clear of every frame's arm.
    view.draw_axes(
        ax,
        ignore=geometry,
        avoid=[*arms, view.task(result.reference)],
        avoid_width=ARM_HALF_WIDTH,
    )

    simulator = Simulator(diagram)
    visualizer.start_recording()
    simulator.AdvanceTo(result.time[-1])
    visualizer.stop_recording()
    # Drake publishes at initialization and again at t = 0: the same frame
    # twice, which a GIF would show for two frame periods.
    frames = visualizer._recorded_contexts
    times = [context.get_time() for context in frames]
    visualizer._recorded_contexts = [
        frame for i, frame in enumerate(frames) if i == 0 or times[i] > times[i - 1]
    ]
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
        # fails to finish (IndexError) and hides the KeyboardInterrupt, which
        # may sit more than one exception down the chain.
        cause = e.__context__
        while cause is not None and not isinstance(cause, KeyboardInterrupt):
            cause = cause.__context__
        if cause is not None:
            raise cause from None
        raise


def write_animation(scenario, paths, *, fps=DEFAULT_FPS, progress=None):
    """Simulates ``scenario`` and writes each of ``paths``; yields each path once written.

    A path ending in ``.html`` is a Meshcat recording (a self-contained
    page, rr_arm.replay.record_meshcat, and the only path); any other is an
    animation file of Drake's PlanarSceneGraphVisualizer (GIF, or MP4 with
    ffmpeg), written atomically.

    Args:
        scenario: a checked Scenario.
        paths: the files to write.
        fps: frames per second.
        progress: None, or a function of a path returning a context manager
            that yields a (frame, total) callback for its encoding.
    """
    from rr_arm.design import make_design
    from rr_arm.files import atomic_output, write_text_atomically
    from rr_arm.model_drawing import drawing_source
    from rr_arm.simulation import simulate_design

    design = make_design(scenario)
    # What the drawing needs (meshes it can draw) before the simulation.
    drawing_source(design.simulated_arm.source)
    result = simulate_design(design)
    arm = design.simulated_arm.config
    if paths[0].suffix.lower() == ".html":
        from pydrake.geometry import StartMeshcat

        from rr_arm.replay import record_meshcat

        meshcat = StartMeshcat()
        record_meshcat(result, meshcat=meshcat, arm_config=arm)
        write_text_atomically(paths[0], meshcat.StaticHtml())
        yield paths[0]
        return
    kinematics = design.simulated_kinematics
    for path in paths:
        animation = record_animation(
            result,
            arm_config=arm,
            kinematics=kinematics,
            workspace=design.simulated_arm.workspace,
            frame_period=1.0 / fps,
        )
        bar = progress(path) if progress else contextlib.nullcontext(None)
        with atomic_output(path) as temporary, bar as update:
            save_animation(animation, temporary, fps=fps, progress=update)
        yield path
