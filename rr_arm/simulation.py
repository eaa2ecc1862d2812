"""Running the closed loop with Drake's Simulator, and the logged result."""

import dataclasses
import io
import time

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from rr_arm.diagram import build_closed_loop
from rr_arm.errors import SimulationError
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
        goal_convergence_rate: the slowest rate (1/s) at which the nominal
            closed loop closes on the goal with the last gain, or None.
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
    closed_loop = build_closed_loop(scenario)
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
        goal_convergence_rate=float(closed_loop.controller.closed_loop_rates()[-1, 0]),
    )
