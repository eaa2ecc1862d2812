"""TVLQR tracking control of a 2R planar arm on Drake's systems framework."""

from rr_arm.arm import AddArm, arm_urdf
from rr_arm.controller import (
    DESIGN_MODELS,
    REFERENCES,
    SYNTHESES,
    AddTvlqrController,
    TvlqrController,
    knot_gain,
)
from rr_arm.diagram import LOGGED_SIGNALS, ClosedLoop, build_closed_loop
from rr_arm.errors import RrArmError
from rr_arm.kinematics import ArmKinematics, EndEffectorPosition, Workspace
from rr_arm.scenario import (
    ArmConfig,
    ControllerConfig,
    DynamicsConfig,
    Scenario,
    SimulationConfig,
    TrajectoryConfig,
    load_scenario,
    scenario_names,
)
from rr_arm.simulation import CSV_COLUMNS, SimulationResult, simulate
from rr_arm.sweep import Uniform, UniformRelative, Variations, sweep
from rr_arm.trajectory import knot_times, make_cartesian_path, quintic_time_scaling

__all__ = [
    "AddArm",
    "AddTvlqrController",
    "DynamicsConfig",
    "REFERENCES",
    "SYNTHESES",
    "ArmConfig",
    "ArmKinematics",
    "CSV_COLUMNS",
    "ClosedLoop",
    "ControllerConfig",
    "DESIGN_MODELS",
    "EndEffectorPosition",
    "LOGGED_SIGNALS",
    "RrArmError",
    "Scenario",
    "SimulationConfig",
    "SimulationResult",
    "TrajectoryConfig",
    "TvlqrController",
    "Uniform",
    "UniformRelative",
    "Variations",
    "Workspace",
    "arm_urdf",
    "build_closed_loop",
    "knot_gain",
    "knot_times",
    "load_scenario",
    "make_cartesian_path",
    "quintic_time_scaling",
    "scenario_names",
    "simulate",
    "sweep",
]
