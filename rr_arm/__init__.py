"""TVLQR tracking control of a URDF/SDF arm (the report's 2R by default) on Drake's systems."""

from rr_arm.arm import RR_ARM_MODEL, AddArm, ArmConfig, arm_urdf
from rr_arm.closed_loop import LOGGED_SIGNALS, ClosedLoop, MakeClosedLoop
from rr_arm.controller import (
    LAWS,
    REFERENCES,
    SYNTHESES,
    AddTvlqrController,
    ControllerConfig,
    FiniteHorizonLaw,
    HeldKnotLaw,
    MakeTvlqrLaw,
    PathLaw,
    SampledLaw,
    TvlqrController,
)
from rr_arm.dynamic_arm import DynamicsConfig
from rr_arm.errors import RrArmError
from rr_arm.gains import DESIGN_MODELS, KnotSchedule, knot_gain, make_knot_schedule
from rr_arm.joint_path import make_joint_path, solve_joint_path
from rr_arm.kinematics import ArmKinematics, EndEffectorPosition, Workspace, make_arm_kinematics
from rr_arm.margins import SamplingMargins, sampling_margins
from rr_arm.scenario import Scenario, load_scenario, scenario_names
from rr_arm.sensor import Sensor, SensorConfig
from rr_arm.simulation import (
    CSV_COLUMNS,
    SimulationConfig,
    SimulationResult,
    csv_columns,
    simulate,
)
from rr_arm.sweep import Uniform, UniformRelative, Variations, sweep
from rr_arm.trajectory import (
    TrajectoryConfig,
    knot_times,
    make_cartesian_path,
    make_path,
    quintic_time_scaling,
)

__all__ = [
    "AddArm",
    "AddTvlqrController",
    "ArmConfig",
    "ArmKinematics",
    "CSV_COLUMNS",
    "ClosedLoop",
    "ControllerConfig",
    "DESIGN_MODELS",
    "DynamicsConfig",
    "EndEffectorPosition",
    "FiniteHorizonLaw",
    "HeldKnotLaw",
    "KnotSchedule",
    "LAWS",
    "LOGGED_SIGNALS",
    "MakeClosedLoop",
    "MakeTvlqrLaw",
    "PathLaw",
    "REFERENCES",
    "RR_ARM_MODEL",
    "RrArmError",
    "SampledLaw",
    "SamplingMargins",
    "SYNTHESES",
    "Scenario",
    "Sensor",
    "SensorConfig",
    "SimulationConfig",
    "SimulationResult",
    "TrajectoryConfig",
    "TvlqrController",
    "Uniform",
    "UniformRelative",
    "Variations",
    "Workspace",
    "arm_urdf",
    "csv_columns",
    "knot_gain",
    "knot_times",
    "load_scenario",
    "make_arm_kinematics",
    "make_cartesian_path",
    "make_joint_path",
    "make_knot_schedule",
    "make_path",
    "quintic_time_scaling",
    "scenario_names",
    "simulate",
    "solve_joint_path",
    "sampling_margins",
    "sweep",
]
