"""Running the closed loop with Drake's Simulator, and the logged result.

This module must not use ``from __future__ import annotations``: the scenario
loader reads SimulationConfig's field types at run time.
"""

import dataclasses
import io
import time

import numpy as np
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    GetIntegrationSchemes,
    Simulator,
    SimulatorConfig,
)

from rr_arm.closed_loop import MakeClosedLoop
from rr_arm.errors import RrArmError, SimulationError
from rr_arm.files import write_text_atomically

# The smallest step the integrator may take (s). Normal runs step at 1–10 ms; a
# loop that needs less is too stiff for the scenario, and stops with an error
# rather than crawling on.
MINIMUM_STEP_SIZE = 1e-6

# The keys of SimulationResult.metrics(), in the order tables show them.
METRIC_NAMES = (
    "rms_error_to_reference",
    "rms_error_to_path",
    "max_error_to_path",
    "final_error",
    "peak_command_norm",
    "peak_joint_speed",
    "control_effort",
)

# Bounds that keep a run's memory and time finite: each sample stops the
# integrator and is kept in memory.
MAX_SAMPLES = 1_000_000


def _default_simulator_config():
    # Steps are cut at every knot and log sample anyway; max_step_size only
    # stops error control from stepping past a change it cannot see.
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        use_error_control=True,
        accuracy=1e-6,
        max_step_size=0.01,
    )


@dataclasses.dataclass
class SimulationConfig:
    # The simulated time (s): by default the trajectory plus 1 s at the goal.
    duration: float = 6.0
    # The time between logged samples (s).
    log_period: float = 0.01
    # Drake's integrator settings; start_time must stay 0.
    simulator: SimulatorConfig = dataclasses.field(default_factory=_default_simulator_config)


def check_simulation_config(config):
    """Raises RrArmError naming the simulation field that is out of range."""
    for field_name, value in (
        ("simulation.duration", config.duration),
        ("simulation.log_period", config.log_period),
    ):
        if not value > 0.0:
            raise RrArmError(f"{field_name}: must be positive (> 0), got {value}")
    if config.log_period > config.duration:
        raise RrArmError(
            f"simulation.log_period: must be at most simulation.duration "
            f"({config.duration} s), got {config.log_period}"
        )
    samples = config.duration / config.log_period
    if samples > MAX_SAMPLES:
        raise RrArmError(
            f"simulation.log_period: {config.log_period} s gives {samples:.3g} samples over "
            f"simulation.duration {config.duration} s; at most {MAX_SAMPLES:g} are allowed, "
            f"so log_period ≥ {config.duration / MAX_SAMPLES:.3g} s"
        )
    simulator = config.simulator
    schemes = GetIntegrationSchemes()
    if simulator.integration_scheme not in schemes:
        raise RrArmError(
            f"simulation.simulator.integration_scheme: must be one of {', '.join(schemes)}, "
            f"got {simulator.integration_scheme!r}"
        )
    if not simulator.max_step_size > 0.0:
        raise RrArmError(
            f"simulation.simulator.max_step_size: must be positive (> 0), "
            f"got {simulator.max_step_size}"
        )
    if not 0.0 < simulator.accuracy <= 1.0:
        raise RrArmError(
            f"simulation.simulator.accuracy: must lie in (0, 1], got {simulator.accuracy}"
        )
    if simulator.start_time != 0.0:
        raise RrArmError(
            f"simulation.simulator.start_time: must be 0 (the path starts at t = 0), "
            f"got {simulator.start_time}"
        )
    if simulator.target_realtime_rate < 0.0:
        raise RrArmError(
            f"simulation.simulator.target_realtime_rate: must be ≥ 0, "
            f"got {simulator.target_realtime_rate}"
        )


def csv_columns(task_coordinates=("x", "y"), num_joints=2):
    """The CSV header: time, the task coordinates, each with _ref and _path, θ_i, u_i."""
    coordinates = list(task_coordinates)
    return (
        "time",
        *coordinates,
        *(f"{axis}_ref" for axis in coordinates),
        *(f"{axis}_path" for axis in coordinates),
        *(f"theta{i + 1}" for i in range(num_joints)),
        *(f"u{i + 1}" for i in range(num_joints)),
    )


# The header of the shipped 2R's CSV.
CSV_COLUMNS = csv_columns()


@dataclasses.dataclass
class SimulationResult:
    """The logged signals of one run, one row per sample.

    Attributes:
        time: sample times (s), every ``log_period`` from 0 to the duration.
        ee_position: the simulated arm's tracked point x (m), N×m.
        reference: what the controller drives x towards (m), N×m: the held
            knot's point x̄_{k+1}, or p(t). At a knot time t_k it is the newly
            held x̄_{k+1}: held over [t_k, t_{k+1}).
        path: p(t), held at the goal after the trajectory ends (m), N×m.
        joint_positions: θ (rad or m), N×n.
        joint_velocity_commands: u = θ_dot (rad/s or m/s), N×n.
        goal: the path's last point (m).
        path_duration: the time the path takes to reach the goal (s).
        num_steps: integrator steps taken.
        num_derivative_evaluations: derivative evaluations of the integrator.
        synthesis_wall_time: seconds spent making the controller's gains.
        simulation_wall_time: seconds spent in the Simulator.
        goal_convergence_rate: the slowest rate (1/s) at which the nominal
            closed loop closes on the goal with the last gain, or None.
        task_coordinates: the names of x's coordinates, e.g. ("x", "y").
    """

    time: np.ndarray
    ee_position: np.ndarray
    reference: np.ndarray
    path: np.ndarray
    joint_positions: np.ndarray
    joint_velocity_commands: np.ndarray
    goal: np.ndarray
    path_duration: float
    num_steps: int
    num_derivative_evaluations: int
    synthesis_wall_time: float
    simulation_wall_time: float
    goal_convergence_rate: float | None = None
    task_coordinates: tuple = ("x", "y")

    def metrics(self):
        """Tracking and effort metrics of the run, a dict of floats.

        - ``rms_error_to_reference``: RMS of |x − x̄| over the samples (m).
        - ``rms_error_to_path``: RMS of |x − p(t)| (m).
        - ``max_error_to_path``: the largest |x − p(t)| (m).
        - ``final_error``: |x − goal| at the last sample (m).
        - ``peak_command_norm``: the largest |u| (rad/s).
        - ``peak_joint_speed``: the largest |u_i|, over all joints (rad/s).
        - ``control_effort``: ∫ |u|² dt, trapezoidal over the samples (rad²/s).
        """
        to_reference = np.linalg.norm(self.ee_position - self.reference, axis=1)
        to_path = np.linalg.norm(self.ee_position - self.path, axis=1)
        u_squared = np.sum(self.joint_velocity_commands**2, axis=1)
        return {
            "rms_error_to_reference": float(np.sqrt(np.mean(to_reference**2))),
            "rms_error_to_path": float(np.sqrt(np.mean(to_path**2))),
            "max_error_to_path": float(to_path.max()),
            "final_error": float(np.linalg.norm(self.ee_position[-1] - self.goal)),
            "peak_command_norm": float(np.sqrt(u_squared.max())),
            "peak_joint_speed": float(np.abs(self.joint_velocity_commands).max()),
            "control_effort": float(np.trapezoid(u_squared, self.time)),
        }

    def convergence_note(self, *, tolerance=0.01):
        """None when the run ends within ``tolerance`` (m) of the goal, else one line on why not.

        After the path ends the controller holds the goal with its last gain,
        so the error left then shrinks by about exp(−λ T) over the T seconds
        that remain, λ being ``goal_convergence_rate``.
        """
        final = float(np.linalg.norm(self.ee_position[-1] - self.goal))
        if final <= tolerance:
            return None
        ended = self.time >= self.path_duration
        hold = float(self.time[-1] - self.path_duration) if ended.any() else 0.0
        left = (
            float(np.linalg.norm(self.ee_position[ended][0] - self.goal)) if ended.any() else final
        )
        why = f"final error {final * 1e3:.1f} mm > {tolerance * 1e3:g} mm"
        if self.goal_convergence_rate is None or hold <= 0.0:
            return f"{why}: the simulation ends before the path does; lengthen simulation.duration"
        rate = self.goal_convergence_rate
        if final > left:
            return (
                f"{why}: the error grew from {left * 1e3:.1f} mm to {final * 1e3:.1f} mm while "
                f"the goal was held: the tip is too far from the goal for the last gain, designed "
                f"at the goal's linearization, to bring it back; lower controller.R, use the "
                f"report design model, or use feedforward so the tip keeps up with the path"
            )
        return (
            f"{why}: {left * 1e3:.1f} mm were left when the path ended and the loop closes on "
            f"the goal at {rate:.3g} /s, so the {hold:g} s hold removes only a factor "
            f"exp(−{rate:.3g} · {hold:g}) = {np.exp(-rate * hold):.2g}; lengthen "
            f"simulation.duration, lower controller.R, or use feedforward"
        )

    def to_csv(self, path):
        """Writes the samples as CSV (header ``csv_columns``), atomically."""
        table = np.column_stack(
            [
                self.time,
                self.ee_position,
                self.reference,
                self.path,
                self.joint_positions,
                self.joint_velocity_commands,
            ]
        )
        buffer = io.StringIO()
        header = csv_columns(self.task_coordinates, self.joint_positions.shape[1])
        np.savetxt(buffer, table, delimiter=",", fmt="%.12g", header=",".join(header), comments="")
        write_text_atomically(path, buffer.getvalue())


def _cause(message):
    """One line for a Drake error raised from inside AdvanceTo."""
    first = message.strip().splitlines()[0] if message.strip() else "unknown error"
    if "smaller than minimum allowed" in first:
        return (
            f"the integrator needs steps below {MINIMUM_STEP_SIZE:g} s: the loop is too stiff "
            f"or unstable (are the gains too high? raise controller.R)"
        )
    return first.split(". ")[0]


def sample_times(*, duration, log_period):
    """Every ``log_period`` from 0 to ``duration``, ending exactly at ``duration`` (s)."""
    count = int(np.floor(duration / log_period + 1e-9))
    times = np.arange(count + 1) * log_period
    if duration - times[-1] > 1e-9 * duration:
        times = np.append(times, duration)
    times[-1] = min(times[-1], duration)
    return times


def simulate(scenario):
    """Builds the scenario's closed loop, simulates it and returns the logs.

    The Simulator uses ``scenario.simulation.simulator`` (RK3 with error control
    by default). At every sample time it advances to the time, applies the
    knot switch due then, if any, and force-publishes the loggers, so that
    each sample shows x⁺(t), the state after the events: a sample at a knot
    time holds the new knot, as [t_k, t_{k+1}) says.
    Knot times that fall on the sample grid are snapped to the controller's
    own knot times, so a switch and a sample are never 1 ulp apart.
    """
    closed_loop = MakeClosedLoop(scenario)
    config = scenario.simulation
    times = sample_times(duration=config.duration, log_period=config.log_period)
    knot_times = closed_loop.controller.knot_times
    nearest = knot_times[np.clip(np.searchsorted(knot_times, times), 0, len(knot_times) - 1)]
    at_knot = np.abs(nearest - times) < 1e-9
    times = np.where(at_knot, nearest, times)

    simulator = Simulator(closed_loop.diagram)
    ApplySimulatorConfig(config.simulator, simulator)
    integrator = simulator.get_mutable_integrator()
    integrator.set_requested_minimum_step_size(MINIMUM_STEP_SIZE)
    integrator.set_throw_on_minimum_step_size_violation(True)
    context = simulator.get_mutable_context()
    diagram = closed_loop.diagram
    start = time.perf_counter()
    try:
        simulator.Initialize()
        for t, switches in zip(times, at_knot, strict=True):
            simulator.AdvanceTo(t)
            if switches:
                # Only a knot has an event pending at a sample time; applying
                # it costs an integrator step, so it is done only there.
                simulator.AdvancePendingEvents()
            state = context.get_continuous_state_vector().CopyToVector()
            if not np.isfinite(state).all():
                raise SimulationError(
                    f"simulation failed at t = {t:.6g} s: the state is not finite"
                )
            diagram.ForcedPublish(context)
    except RuntimeError as e:
        raise SimulationError(
            f"simulation failed at t = {context.get_time():.6g} s: {_cause(str(e))}"
        ) from None
    simulation_wall_time = time.perf_counter() - start

    def logged(name):
        return closed_loop.loggers[name].FindLog(context).data().T.copy()

    return SimulationResult(
        time=closed_loop.loggers["ee_position"].FindLog(context).sample_times().copy(),
        ee_position=logged("ee_position"),
        reference=logged("reference"),
        path=logged("path"),
        joint_positions=logged("joint_positions"),
        joint_velocity_commands=logged("joint_velocity_command"),
        goal=np.asarray(closed_loop.path.value(closed_loop.path.end_time())).ravel(),
        path_duration=closed_loop.path.end_time(),
        num_steps=simulator.get_num_steps_taken(),
        num_derivative_evaluations=integrator.get_num_derivative_evaluations(),
        synthesis_wall_time=closed_loop.synthesis_wall_time,
        simulation_wall_time=simulation_wall_time,
        goal_convergence_rate=float(closed_loop.controller.schedule.closed_loop_rates()[-1, 0]),
        task_coordinates=closed_loop.nominal_kinematics.task_coordinates,
    )
