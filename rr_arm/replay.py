"""Replaying a run's logged joint angles through SceneGraph, for any Drake visualizer."""

from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.primitives import TrajectorySource
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.trajectories import PiecewisePolynomial

from rr_arm.arm import AddArm


def AddJointReplay(*, builder, result, link_lengths):
    """Adds TrajectorySource(θ(t)) → MultibodyPositionToGeometryPose → SceneGraph.

    θ(t) is the first-order hold of ``result.joint_positions``; the arm's URDF
    geometry (with ``link_lengths``, m) is posed by it. Connect a visualizer to
    the returned SceneGraph's query output port.

    Returns:
        The SceneGraph.
    """
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    plant = MultibodyPlant(time_step=0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    AddArm(plant=plant, link_lengths=link_lengths)
    plant.Finalize()
    joints = PiecewisePolynomial.FirstOrderHold(result.time, result.joint_positions.T)
    source = builder.AddNamedSystem("joint_positions_replay", TrajectorySource(joints))
    to_pose = builder.AddNamedSystem("to_pose", MultibodyPositionToGeometryPose(plant))
    builder.Connect(source.get_output_port(), to_pose.get_input_port())
    builder.Connect(
        to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id())
    )
    return scene_graph


def record_meshcat(result, *, meshcat, link_lengths, path_colour=(0.17, 0.63, 0.17, 1.0)):
    """Replays a run in Drake's Meshcat, records it, and publishes the recording.

    The path is drawn as a line, seen from above the x–y plane. Nothing waits
    for a browser: Meshcat serves
    whoever connects, and ``meshcat.StaticHtml()`` afterwards gives a page that
    plays the recording offline.

    Args:
        result: a SimulationResult.
        meshcat: a pydrake.geometry.Meshcat (e.g. from StartMeshcat()).
        link_lengths: the simulated arm's [L1, L2] (m).
        path_colour: RGBA of the path line.
    """
    import numpy as np
    from pydrake.geometry import MeshcatVisualizer, Rgba
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    scene_graph = AddJointReplay(builder=builder, result=result, link_lengths=link_lengths)
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    points = np.vstack([result.path.T, np.zeros(len(result.time))])
    meshcat.SetLine("/path", points, line_width=3.0, rgba=Rgba(*path_colour))
    # Meshcat's 2D mode looks along +y at the x–z plane; this arm lies in x–y,
    # so look down on it from above and a little in front instead.
    meshcat.SetCameraPose(camera_in_world=[0.0, -0.4, 1.1], target_in_world=[0.0, 0.15, 0.0])
    simulator = Simulator(diagram)
    visualizer.StartRecording()
    simulator.AdvanceTo(result.time[-1])
    visualizer.StopRecording()
    visualizer.PublishRecording()
