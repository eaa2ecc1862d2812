"""TVLQR tracking control of a URDF/SDF arm (the report's 2R by default) on Drake's systems."""

from rr_arm.arm import RR_ARM_MODEL, ArmConfig, ArmModel
from rr_arm.arm_models import make_arm_model
from rr_arm.arm_plant import AddArm
from rr_arm.closed_loop import LOGGED_SIGNALS, AddClosedLoop, ClosedLoop
from rr_arm.controller import AddTvlqrController, ControllerConfig, TvlqrController
from rr_arm.deprecated import MakeClosedLoop, MakeTvlqrLaw
from rr_arm.deprecated import removed_name as __getattr__  # noqa: F401 (removed names)
from rr_arm.design import Design, make_arm_kinematics, make_design, make_joint_path
from rr_arm.driver import AddArmDriver, FaultConfig
from rr_arm.dynamic_arm import DynamicsConfig
from rr_arm.errors import RrArmError
from rr_arm.gains import DESIGN_MODELS, KnotSchedule, knot_gain, make_knot_schedule
from rr_arm.joint_path import solve_joint_path
from rr_arm.kinematics import ArmKinematics, EndEffectorPosition
from rr_arm.law_systems import TvlqrLaw
from rr_arm.laws import LAWS, REFERENCES, SYNTHESES, TrackingLaw, synthesize
from rr_arm.lcm_controller import AddLcmController
from rr_arm.lcm_link import LcmConfig
from rr_arm.lcm_runs import ControlRun, run_control, run_driver, run_in_process
from rr_arm.margins import SamplingMargins, sampling_margins
from rr_arm.planar_2r import Planar2R, Workspace, arm_urdf
from rr_arm.results import CSV_COLUMNS, SimulationResult, csv_columns
from rr_arm.run import simulate
from rr_arm.scenario import Scenario, load_scenario, scenario_names
from rr_arm.sensor import Sensor, SensorConfig
from rr_arm.simulation import SimulationConfig, simulate_design
from rr_arm.sweep import Uniform, UniformRelative, Variations, sweep
from rr_arm.task import TaskSpace
from rr_arm.trajectory import (
    TrajectoryConfig,
    knot_times,
    make_cartesian_path,
    make_path,
    quintic_time_scaling,
)

__all__ = [
    "AddArm",
    "AddArmDriver",
    "AddClosedLoop",
    "AddLcmController",
    "AddTvlqrController",
    "ArmConfig",
    "ArmKinematics",
    "ArmModel",
    "CSV_COLUMNS",
    "ClosedLoop",
    "ControlRun",
    "ControllerConfig",
    "DESIGN_MODELS",
    "Design",
    "DynamicsConfig",
    "EndEffectorPosition",
    "FaultConfig",
    "KnotSchedule",
    "LAWS",
    "LcmConfig",
    "LOGGED_SIGNALS",
    "MakeClosedLoop",
    "MakeTvlqrLaw",
    "Planar2R",
    "REFERENCES",
    "RR_ARM_MODEL",
    "RrArmError",
    "SYNTHESES",
    "SamplingMargins",
    "Scenario",
    "Sensor",
    "SensorConfig",
    "SimulationConfig",
    "SimulationResult",
    "TaskSpace",
    "TrackingLaw",
    "TrajectoryConfig",
    "TvlqrController",
    "TvlqrLaw",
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
    "make_arm_model",
    "make_cartesian_path",
    "make_design",
    "run_control",
    "run_driver",
    "run_in_process",
    "make_joint_path",
    "make_knot_schedule",
    "make_path",
    "quintic_time_scaling",
    "sampling_margins",
    "scenario_names",
    "simulate",
    "simulate_design",
    "solve_joint_path",
    "sweep",
    "synthesize",
]
