"""``rr-arm compare``: every valid controller combination, and Drake's differential IK."""

import itertools
import math
import time

import numpy as np
from pydrake.common.value import Value
from pydrake.common.yaml import yaml_dump
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
)
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource

from rr_arm.design import make_design
from rr_arm.files import write_csv
from rr_arm.gains import DESIGN_MODELS
from rr_arm.kinematics import EndEffectorPosition
from rr_arm.laws import LAWS
from rr_arm.metric_format import text_table
from rr_arm.reproduce import describe_matrix
from rr_arm.results import SimulationResult
from rr_arm.scenario import load_scenario
from rr_arm.simulation import sample_times, simulate_design

# (reference, feedforward, synthesis): the valid combinations, as the laws
# define them.
COMBINATIONS = tuple(LAWS)
R_SCALES = (1.0, 0.1)
# The path error is judged after this settling time (s).
SETTLING_TIME = 0.5
# The metrics of each row, after its labels and its outcome (COLUMNS).
METRIC_COLUMNS = (
    "rms_error_to_path",
    "max_error_to_path_after_0.5s",
    "final_error",
    "control_effort",
    "peak_joint_speed",
    "synthesis_wall_time",
    "simulation_wall_time",
)
COLUMNS = (
    "plant",
    "arm",
    "R",
    "design_model",
    "reference",
    "feedforward",
    "synthesis",
    "outcome",
    *METRIC_COLUMNS,
)
# The columns a pose task's comparison adds (degrees).
ORIENTATION_COLUMNS = ("max_orientation_error_to_path", "final_orientation_error")


def arms(base):
    """The arms each combination runs on: (label, scenario overrides), for a base Design.

    The nominal arm; and a mismatched one, as its arm model says
    (ArmModel.mismatched): the report's 0.55/0.45 m links for the shipped
    2R, the base scenario's own ``plant_model`` for any other arm (none
    without one).
    """
    nominal = ("nominal", {"plant_model": None, "plant_link_lengths": None})
    mismatched = base.arm.mismatched(base.scenario)
    if mismatched is None:
        return (nominal,)
    return (
        nominal,
        ("mismatched", {"plant_model": None, "plant_link_lengths": None, **mismatched}),
    )


class _SignalToPose(LeafSystem):
    """A task's reference signal → the RigidTransform X_WE that differential IK tracks.

    The translation's untracked coordinates are zero and a position task's
    rotation the identity; differential IK does not track them.
    """

    def __init__(self, task):
        super().__init__()
        self._task = task
        self._signal_input = self.DeclareVectorInputPort("signal", task.signal_size)
        self.DeclareAbstractOutputPort("X_WE", lambda: Value(RigidTransform()), self._CalcPose)

    def _CalcPose(self, context, output):
        output.set_value(self._task.pose(self._signal_input.Eval(context)))


def simulate_differential_ik(design):
    """Follows a Design's path with Drake's DifferentialInverseKinematicsIntegrator.

    The integrator works on the *nominal* plant, tracking only the task
    coordinates of the tool (its velocity flags), with a time step of ``simulation.log_period``;
    its joint positions drive the simulated arm (``plant_model`` or
    ``plant_link_lengths``). It is open loop: it never sees the real tip, so
    a model mismatch stays as an error.

    Returns:
        A SimulationResult; its commands are the joint-angle differences over
        each step, its reference is p(t).
    """
    scenario = design.scenario
    nominal, plant, path = design.kinematics, design.simulated_kinematics, design.path
    step = scenario.simulation.log_period
    n = nominal.num_joints
    task = design.task
    parameters = DifferentialInverseKinematicsParameters(num_positions=n, num_velocities=n)
    parameters.set_end_effector_velocity_flag(task.velocity_flags)
    parameters.set_nominal_joint_position(nominal.home_joint_positions)

    builder = DiagramBuilder()
    source = builder.AddNamedSystem("path_source", TrajectorySource(path))
    to_pose = builder.AddNamedSystem("path_to_pose", _SignalToPose(task))
    start = time.perf_counter()
    diff_ik = builder.AddNamedSystem(
        "differential_ik",
        DifferentialInverseKinematicsIntegrator(
            nominal.plant, nominal.end_effector_frame, step, parameters
        ),
    )
    synthesis_wall_time = time.perf_counter() - start
    tip = builder.AddNamedSystem("arm_kinematics", EndEffectorPosition(kinematics=plant))
    builder.Connect(source.get_output_port(), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(), diff_ik.GetInputPort("X_AE_desired"))
    builder.Connect(diff_ik.GetOutputPort("joint_positions"), tip.get_joint_positions_input_port())
    joints_logger = LogVectorOutput(diff_ik.GetOutputPort("joint_positions"), builder, step)
    tip_logger = LogVectorOutput(tip.get_ee_position_output_port(), builder, step)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulation.simulator, simulator)
    context = simulator.get_mutable_context()
    diff_ik.SetPositions(
        diff_ik.GetMyMutableContextFromRoot(context),
        nominal.home_joint_positions
        + (
            0.0
            if scenario.initial_joint_offset is None
            else np.asarray(scenario.initial_joint_offset)
        ),
    )
    times = sample_times(duration=scenario.simulation.duration, log_period=step)
    start = time.perf_counter()
    simulator.AdvanceTo(times[-1])
    simulation_wall_time = time.perf_counter() - start

    log_times = joints_logger.FindLog(context).sample_times()
    joints = joints_logger.FindLog(context).data().T
    commands = np.vstack([np.diff(joints, axis=0) / np.diff(log_times)[:, None], np.zeros((1, n))])
    return SimulationResult.from_design(
        design,
        time=log_times.copy(),
        ee_position=tip_logger.FindLog(context).data().T.copy(),
        reference=path.vector_values(log_times).T,
        joint_positions=joints.copy(),
        joint_velocity_commands=commands,
        num_steps=simulator.get_num_steps_taken(),
        synthesis_wall_time=synthesis_wall_time,
        simulation_wall_time=simulation_wall_time,
        by_law=False,
    )


def _row(result, **labels):
    metrics = result.metrics()
    errors = result.task.distance(result.ee_position, result.path)
    settled = errors[result.time >= SETTLING_TIME]
    orientation = {name: metrics[name] for name in ORIENTATION_COLUMNS if name in metrics}
    return orientation | {
        **labels,
        "outcome": result.outcome(),
        "rms_error_to_path": metrics["rms_error_to_path"],
        "max_error_to_path_after_0.5s": float(settled.max()) if settled.size else math.nan,
        "final_error": metrics["final_error"],
        "control_effort": metrics["control_effort"],
        "peak_joint_speed": metrics["peak_joint_speed"],
        "synthesis_wall_time": result.synthesis_wall_time,
        "simulation_wall_time": result.simulation_wall_time,
    }


def comparison_size(base):
    """How many rows compare(base) gives: every combination on each arm, and differential IK."""
    per_arm = len(R_SCALES) * len(DESIGN_MODELS) * len(COMBINATIONS) + 1
    return per_arm * len(arms(base))


def compare(base=None, *, progress=None):
    """Runs every valid combination for R = I and 0.1 I on the nominal and mismatched arm.

    Each row overrides the base design's scenario: R (scaled identity), the
    simulated arm (see arms), design_model, reference, feedforward and
    synthesis. A row per arm follows Drake's
    DifferentialInverseKinematicsIntegrator along the same path.

    Args:
        base: the base Design (rr_arm.design.make_design); None for the
            report's.
        progress: called with each finished row, e.g. to print it.

    Returns:
        A list of dicts with COLUMNS' keys.
    """
    base = base or make_design(load_scenario(name="report"))
    num_joints = base.kinematics.num_joints
    rows = []
    for (arm, overrides), r, design_model, (reference, feedforward, synthesis) in itertools.product(
        arms(base), R_SCALES, DESIGN_MODELS, COMBINATIONS
    ):
        scenario = _with(
            base,
            {
                **overrides,
                "controller": {
                    "R": (r * np.eye(num_joints)).tolist(),
                    "design_model": design_model,
                    "reference": reference,
                    "feedforward": feedforward,
                    "synthesis": synthesis,
                },
            },
        )
        row = _row(
            simulate_design(make_design(scenario)),
            plant=scenario.plant,
            arm=arm,
            R=describe_matrix(scenario.controller.R),
            design_model=design_model,
            reference=reference,
            feedforward=feedforward,
            synthesis=synthesis,
        )
        rows.append(row)
        if progress:
            progress(row)
    for arm, overrides in arms(base):
        scenario = _with(base, overrides)
        row = _row(
            simulate_differential_ik(make_design(scenario)),
            plant="kinematic",
            arm=arm,
            R="-",
            design_model="-",
            reference="continuous",
            feedforward="-",
            synthesis="drake_differential_ik",
        )
        rows.append(row)
        if progress:
            progress(row)
    return rows


def _with(base, values):
    """The base Design's scenario with ``values`` (nested scenario keys) merged over it."""
    return load_scenario(base=base.scenario, text=yaml_dump(values))


def write_comparison(rows, path):
    """Writes the comparison's rows as CSV (header COLUMNS, and a pose task's), atomically."""
    extra = tuple(name for name in ORIENTATION_COLUMNS if rows and name in rows[0])
    write_csv(path, COLUMNS + extra, rows)


# The comparison's text columns, {key: heading}, before its METRIC_COLUMNS.
TABLE_LABELS = {
    "plant": "plant",
    "arm": "arm",
    "R": "R",
    "design_model": "design",
    "reference": "reference",
    "feedforward": "ff",
    "synthesis": "synthesis",
}


def format_comparison(rows):
    """The comparison as a fixed-width table: errors in mm, times in ms."""
    pose = bool(rows) and ORIENTATION_COLUMNS[0] in rows[0]
    return text_table(rows, TABLE_LABELS, METRIC_COLUMNS + (ORIENTATION_COLUMNS if pose else ()))
