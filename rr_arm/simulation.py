"""Running the closed loop with Drake's Simulator, and the logged result."""

import dataclasses
import io
import time

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from rr_arm.diagram import build_closed_loop
from rr_arm.files import write_text_atomically

CSV_COLUMNS = (
    "time",
    "x",
    "y",
    "x_ref",
    "y_ref",
    "x_path",
    "y_path",
    "theta1",
    "theta2",
    "u1",
    "u2",
)


@dataclasses.dataclass
class SimulationResult:
    """The logged signals of one run, one row per sample.

    Attributes:
        time: sample times (s), every ``log_period`` from 0 to the duration.
        ee_position: the simulated arm's tip x (m), N×2.
        reference: the fixed point x̄ held by the controller (m), N×2. At a
            knot time t_k it is the newly held x̄_{k+1}: held over [t_k, t_{k+1}).
        path: p(t), held at the goal after the trajectory ends (m), N×2.
        joint_positions: θ (rad), N×2.
        joint_velocity_commands: u = θ_dot (rad/s), N×2.
        goal: the path's last point (m).
        path_duration: the time the path takes to reach the goal (s).
        num_steps: integrator steps taken.
        num_derivative_evaluations: derivative evaluations of the integrator.
        synthesis_wall_time: seconds spent making the controller's gains.
        simulation_wall_time: seconds spent in the Simulator.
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

    def metrics(self):
        """Tracking and effort metrics of the run, a dict of floats.

        - ``rms_error_to_reference``: RMS of |x − x̄| over the samples (m).
        - ``rms_error_to_path``: RMS of |x − p(t)| (m).
        - ``max_error_to_path``: the largest |x − p(t)| (m).
        - ``final_error``: |x − goal| at the last sample (m).
        - ``peak_command_norm``: the largest |u| (rad/s).
        - ``peak_joint_speed``: the largest |u_i|, over both joints (rad/s).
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

    def to_csv(self, path):
        """Writes the samples as CSV (header ``CSV_COLUMNS``), atomically."""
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
        np.savetxt(
            buffer, table, delimiter=",", fmt="%.12g", header=",".join(CSV_COLUMNS), comments=""
        )
        write_text_atomically(path, buffer.getvalue())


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
    closed_loop = build_closed_loop(scenario)
    config = scenario.simulation
    times = sample_times(duration=config.duration, log_period=config.log_period)
    knot_times = closed_loop.controller.knot_times
    nearest = knot_times[np.clip(np.searchsorted(knot_times, times), 0, len(knot_times) - 1)]
    at_knot = np.abs(nearest - times) < 1e-9
    times = np.where(at_knot, nearest, times)

    simulator = Simulator(closed_loop.diagram)
    ApplySimulatorConfig(config.simulator, simulator)
    context = simulator.get_mutable_context()
    diagram = closed_loop.diagram
    start = time.perf_counter()
    simulator.Initialize()
    for t, switches in zip(times, at_knot, strict=True):
        simulator.AdvanceTo(t)
        if switches:
            # Only a knot has an event pending at a sample time; applying it
            # costs an integrator step, so it is done only there.
            simulator.AdvancePendingEvents()
        diagram.ForcedPublish(context)
    simulation_wall_time = time.perf_counter() - start

    def logged(name):
        return closed_loop.loggers[name].FindLog(context).data().T.copy()

    integrator = simulator.get_integrator()
    return SimulationResult(
        time=closed_loop.loggers["ee_position"].FindLog(context).sample_times().copy(),
        ee_position=logged("ee_position"),
        reference=logged("fixed_point"),
        path=logged("path"),
        joint_positions=logged("joint_positions"),
        joint_velocity_commands=logged("joint_velocity_command"),
        goal=np.asarray(closed_loop.path.value(closed_loop.path.end_time())).ravel(),
        path_duration=closed_loop.path.end_time(),
        num_steps=simulator.get_num_steps_taken(),
        num_derivative_evaluations=integrator.get_num_derivative_evaluations(),
        synthesis_wall_time=closed_loop.synthesis_wall_time,
        simulation_wall_time=simulation_wall_time,
    )
