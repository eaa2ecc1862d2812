"""Replaying a run's logged joint positions through SceneGraph, for any Drake visualizer."""

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.primitives import TrajectorySource
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.arm_models import make_arm_model
from rr_arm.model_drawing import drawing_source


def AddJointReplay(*, builder, result, arm_config):
    """Adds TrajectorySource(θ(t)) → MultibodyPositionToGeometryPose → SceneGraph.

    θ(t) is the first-order hold of ``result.joint_positions``; the arm's
    model geometry (``arm_config``'s model, e.g. the 2R with its link
    lengths) is posed by it. Connect a visualizer to the returned
    SceneGraph's query output port.

    Returns:
        The SceneGraph.
    """
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    plant = MultibodyPlant(time_step=0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    arm = make_arm_model(arm_config)
    arm.add_to(plant, source=drawing_source(arm.source))
    plant.Finalize()
    joints = PiecewisePolynomial.FirstOrderHold(result.time, result.joint_positions.T)
    source = builder.AddNamedSystem("joint_positions_replay", TrajectorySource(joints))
    to_pose = builder.AddNamedSystem("to_pose", MultibodyPositionToGeometryPose(plant))
    builder.Connect(source.get_output_port(), to_pose.get_input_port())
    builder.Connect(
        to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id())
    )
    return scene_graph


def path_in_world(result):
    """The logged path p(t) as world points, 3×N, untracked coordinates at 0 (m)."""
    return result.task.to_world(result.path).T


# How far (rad) the top-down camera leans from the vertical, towards −y. Looking
# exactly along −z makes the view direction parallel to Meshcat's camera up
# (+z), which three.js's OrbitControls and lookAt only resolve by clamping the
# polar angle to 1e-6 and nudging the degenerate axes; this lean makes +y the
# image's up by construction and moves no point by as much as a pixel.
_TOP_DOWN_LEAN = 1e-4
# The top-down camera's vertical field of view (degrees): narrow, so that the
# links' thickness barely changes their scale, as from far above.
TOP_DOWN_FOV = 20.0


def run_extent(result, *, arm_config):
    """The world box (m) that holds the arm throughout a run and its path.

    The joints and the tracked point at every logged sample
    (``ArmKinematics.link_points``) and the path of ``path_in_world``.

    Returns:
        (lower, upper): the box's corners, each a length-3 array.
    """
    kinematics = make_arm_model(arm_config).kinematics()
    points = np.vstack(
        [kinematics.link_points(q) for q in result.joint_positions] + [path_in_world(result).T]
    )
    return points.min(axis=0), points.max(axis=0)


def _margin(lower, upper):
    # Room for the links' thickness (the shipped models' parts are at most
    # 0.04 m in radius) and a border around the motion.
    return 0.05 + 0.05 * float(np.max(upper - lower))


def top_down_camera(result, *, arm_config):
    """The camera that ``record_meshcat`` looks straight down on an x–y task with.

    A perspective camera with a narrow vertical field of view
    (``TOP_DOWN_FOV``) looks down, to within ``_TOP_DOWN_LEAN`` (1e-4 rad),
    at the middle of ``run_extent`` on its lowest plane: world +x is the
    image's right and +y its up, at the same scale along both. It stands
    high enough that a square about the target, as wide as the box's larger
    side plus a margin each side (the links' thickness and a border), fills
    the view's height. A perspective view stays centred on its target in a
    pane of any shape, so the run is in the middle of the page, and in view
    in any pane at least as wide as it is tall. Meshcat's orbit controls
    still turn, pan and zoom the view in the browser.

    Returns:
        (camera, camera_in_world, target_in_world): a
        ``pydrake.geometry.Meshcat.PerspectiveCamera`` and the two points (m)
        for ``Meshcat.SetCameraPose``.
    """
    from pydrake.geometry import Meshcat

    lower, upper = run_extent(result, arm_config=arm_config)
    half = 0.5 * float(np.max(upper[:2] - lower[:2])) + _margin(lower, upper)
    centre = 0.5 * (lower + upper)
    camera = Meshcat.PerspectiveCamera(fov=TOP_DOWN_FOV)
    height = half / np.tan(np.radians(TOP_DOWN_FOV) / 2)
    target_in_world = np.array([centre[0], centre[1], lower[2]])
    camera_in_world = target_in_world + height * np.array(
        [0.0, -np.sin(_TOP_DOWN_LEAN), np.cos(_TOP_DOWN_LEAN)]
    )
    return camera, camera_in_world, target_in_world


def oblique_camera(result, *, arm_config):
    """The perspective camera that ``record_meshcat`` shows a spatial task with.

    It looks at the middle of ``run_extent`` from the front (−y), the right
    (+x) and above (+z), far enough back that the box's bounding sphere (plus
    a margin) fits the vertical field of view, so the whole run is in view in
    any pane at least as wide as it is tall.

    Returns:
        (camera, camera_in_world, target_in_world): a
        ``pydrake.geometry.Meshcat.PerspectiveCamera`` and the two points (m)
        for ``Meshcat.SetCameraPose``.
    """
    from pydrake.geometry import Meshcat

    lower, upper = run_extent(result, arm_config=arm_config)
    radius = 0.5 * float(np.linalg.norm(upper - lower)) + _margin(lower, upper)
    camera = Meshcat.PerspectiveCamera(fov=60.0)
    distance = radius / np.sin(np.radians(camera.fov) / 2)
    direction = np.array([0.6, -1.5, 0.6]) / np.linalg.norm([0.6, -1.5, 0.6])
    target_in_world = 0.5 * (lower + upper)
    return camera, target_in_world + distance * direction, target_in_world


# The path's tube: its radius as a fraction of the run's largest extent, and
# the sides of its cross-section. (WebGL draws lines 1 px wide, whatever the
# width asked for.)
PATH_WIDTH = 0.004
TUBE_SIDES = 12


def path_tube(points, *, radius, sides=TUBE_SIDES):
    """A triangle mesh of a tube of ``radius`` (m) along the polyline ``points`` (k×3, m).

    Repeated points are dropped; each cross-section is square to the local
    direction, its frame carried along the polyline without twisting
    (parallel transport).

    Returns:
        (vertices, faces): the mesh's points (m×3) and its triangles (j×3,
        indices into vertices, wound outwards).
    """
    points = np.asarray(points, dtype=float)
    keep = np.r_[True, np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9 * (1.0 + radius)]
    points = points[keep]
    if len(points) < 2:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int32)
    tangents = np.gradient(points, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    normal = np.cross(tangents[0], np.eye(3)[np.argmin(np.abs(tangents[0]))])
    angles = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    rings = []
    for point, tangent in zip(points, tangents, strict=True):
        normal = normal - normal.dot(tangent) * tangent
        normal /= np.linalg.norm(normal)
        binormal = np.cross(tangent, normal)
        rings.append(
            point + radius * (np.outer(np.cos(angles), normal) + np.outer(np.sin(angles), binormal))
        )
    vertices = np.vstack(rings)
    ring, side = np.meshgrid(np.arange(len(points) - 1), np.arange(sides), indexing="ij")
    a = (ring * sides + side).ravel()
    b = (ring * sides + (side + 1) % sides).ravel()
    c, d = a + sides, b + sides
    faces = np.vstack([np.c_[a, b, d], np.c_[a, d, c]]).astype(np.int32)
    return vertices, faces


def record_meshcat(result, *, meshcat, arm_config, path_color=(0.17, 0.63, 0.17, 1.0)):
    """Replays a run in Drake's Meshcat, records it, and publishes the recording.

    The path is drawn as a tube (``path_tube``, ``PATH_WIDTH`` of the run's
    extent in radius). A planar x–y task is seen straight from above
    (``top_down_camera``: +x right, +y up, with Meshcat's grid and axes); any
    other task from the front, right and above (``oblique_camera``). Either
    frames the arm throughout the run and the path, centred in the page. (Meshcat's own 2D mode,
    ``Set2dRenderMode``, looks along +y at the x–z plane by default, and hides
    the grid and the axes.)
    Nothing waits for a browser: Meshcat serves whoever connects, and
    ``meshcat.StaticHtml()`` afterwards gives a page that plays the recording
    offline.

    Args:
        result: a SimulationResult.
        meshcat: a pydrake.geometry.Meshcat (e.g. from StartMeshcat()).
        arm_config: the simulated arm's ArmConfig.
        path_color: RGBA of the path line.
    """
    from pydrake.geometry import MeshcatVisualizer, Rgba
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    scene_graph = AddJointReplay(builder=builder, result=result, arm_config=arm_config)
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    lower, upper = run_extent(result, arm_config=arm_config)
    vertices, faces = path_tube(path_in_world(result).T, radius=PATH_WIDTH * np.max(upper - lower))
    meshcat.SetTriangleMesh("/path", vertices.T, faces.T, rgba=Rgba(*path_color))
    if tuple(result.task_coordinates) == ("x", "y"):
        view = top_down_camera(result, arm_config=arm_config)
    else:
        view = oblique_camera(result, arm_config=arm_config)
    camera, camera_in_world, target_in_world = view
    # SetCamera before SetCameraPose: a new camera gets new orbit controls,
    # whose target SetCameraPose then sets (it orients orthographic cameras too).
    meshcat.SetCamera(camera)
    meshcat.SetCameraPose(camera_in_world=camera_in_world, target_in_world=target_in_world)
    simulator = Simulator(diagram)
    visualizer.StartRecording()
    simulator.AdvanceTo(result.time[-1])
    visualizer.StopRecording()
    visualizer.PublishRecording()
