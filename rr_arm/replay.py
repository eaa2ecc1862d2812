"""Replaying a run's logged joint positions through SceneGraph, for any Drake visualizer."""

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.primitives import TrajectorySource
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.arm import AddArm, model_source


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
    AddArm(plant=plant, source=model_source(arm_config), base_frame=arm_config.base_frame)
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
    from rr_arm.arm import TASK_AXES

    points = np.zeros((3, len(result.time)))
    for row, axis in enumerate(result.task_coordinates):
        points[TASK_AXES.index(axis)] = result.path[:, row]
    return points


def record_meshcat(result, *, meshcat, arm_config, path_colour=(0.17, 0.63, 0.17, 1.0)):
    """Replays a run in Drake's Meshcat, records it, and publishes the recording.

    The path is drawn as a line; a planar x–y task is seen from above.
    Nothing waits for a browser: Meshcat serves whoever connects, and
    ``meshcat.StaticHtml()`` afterwards gives a page that plays the recording
    offline.

    Args:
        result: a SimulationResult.
        meshcat: a pydrake.geometry.Meshcat (e.g. from StartMeshcat()).
        arm_config: the simulated arm's ArmConfig.
        path_colour: RGBA of the path line.
    """
    from pydrake.geometry import MeshcatVisualizer, Rgba
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    scene_graph = AddJointReplay(builder=builder, result=result, arm_config=arm_config)
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    meshcat.SetLine("/path", path_in_world(result), line_width=3.0, rgba=Rgba(*path_colour))
    if tuple(result.task_coordinates) == ("x", "y"):
        # Meshcat's 2D mode looks along +y at the x–z plane; this arm lies in
        # x–y, so look down on it from above and a little in front instead.
        meshcat.SetCameraPose(camera_in_world=[0.0, -0.4, 1.1], target_in_world=[0.0, 0.15, 0.0])
    else:
        meshcat.SetCameraPose(camera_in_world=[0.9, -1.3, 0.9], target_in_world=[0.3, 0.2, 0.3])
    simulator = Simulator(diagram)
    visualizer.StartRecording()
    simulator.AdvanceTo(result.time[-1])
    visualizer.StopRecording()
    visualizer.PublishRecording()
