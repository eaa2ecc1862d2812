"""Running the closed loop with Drake's Simulator, and the logged result.

This module must not use ``from __future__ import annotations``: the scenario
loader reads SimulationConfig's field types at run time.
"""

import copy
import dataclasses
import io
import math
import time

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    GetIntegrationSchemes,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import EventStatus

from rr_arm.closed_loop import MakeClosedLoop
from rr_arm.errors import RrArmError, SimulationError
from rr_arm.files import write_text_atomically
from rr_arm.kinematics import symbolic_kinematics
from rr_arm.limits import (
    MAX_PACED_SECONDS,
    MAX_SAMPLES,
    MAX_STEPS,
    MIN_ACCURACY,
    MIN_LOG_PERIOD,
    shown,
)
from rr_arm.margins import sampling_margins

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

# A logged row belongs to a sample time within this fraction of log_period.
SAMPLE_TOLERANCE = 1e-6


def _default_simulator_config():
    # Every knot switch is an event that a step ends at; max_step_size only
    # stops error control from stepping past a change it cannot see, and the
    # knot period is short enough for that.
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        use_error_control=True,
        accuracy=1e-6,
        max_step_size=0.1,
    )


@dataclasses.dataclass
class SimulationConfig:
    # The simulated time (s): by default the trajectory plus 1 s at the goal.
    duration: float = 6.0
    # The time between logged samples (s).
    log_period: float = 0.01
    # Drake's integrator settings; start_time must stay 0.
    simulator: SimulatorConfig = dataclasses.field(default_factory=_default_simulator_config)


def check_simulation_config(config, *, knot_period=None, control_period=None):
    """Raises RrArmError naming the simulation field that is out of range.

    The bounds of rr_arm.limits keep the run finite: at most MAX_SAMPLES
    samples, MAX_STEPS integrator steps at the least (the simulated time over
    the smallest of max_step_size, the knot period and the control period,
    whose switches and samples are events), and MAX_PACED_SECONDS of
    wall-clock time at a real-time rate.
    """
    for field_name, value in (
        ("simulation.duration", config.duration),
        ("simulation.log_period", config.log_period),
    ):
        if not value > 0.0:
            raise RrArmError(f"{field_name}: must be positive (> 0), got {value}")
    if config.log_period < MIN_LOG_PERIOD:
        raise RrArmError(
            f"simulation.log_period: must be at least {MIN_LOG_PERIOD:g} s, "
            f"got {float(config.log_period)!r}"
        )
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
            f"got {shown(simulator.integration_scheme)}"
        )
    if not simulator.max_step_size > 0.0:
        raise RrArmError(
            f"simulation.simulator.max_step_size: must be positive (> 0), "
            f"got {simulator.max_step_size}"
        )
    if not MIN_ACCURACY <= simulator.accuracy <= 1.0:
        raise RrArmError(
            f"simulation.simulator.accuracy: must lie in [{MIN_ACCURACY:g}, 1], "
            f"got {simulator.accuracy!r}"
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
    bounds = (
        ("simulation.simulator.max_step_size", simulator.max_step_size),
        ("trajectory.knot_period", knot_period or math.inf),
        ("controller.control_period", control_period or math.inf),
    )
    what, step = min(bounds, key=lambda bound: bound[1])
    steps = config.duration / step
    if steps > MAX_STEPS:
        raise RrArmError(
            f"simulation.duration: {config.duration:g} s in steps of at most {step:g} s "
            f"({what}) is {steps:.3g} integrator steps at the least; at most {MAX_STEPS:g} "
            f"are allowed"
        )
    rate = simulator.target_realtime_rate
    if rate > 0.0 and config.duration / rate > MAX_PACED_SECONDS:
        raise RrArmError(
            f"simulation.simulator.target_realtime_rate: {rate:g} paces "
            f"simulation.duration {config.duration:g} s to {config.duration / rate:.3g} s of "
            f"wall-clock time; at most {MAX_PACED_SECONDS:g} s are allowed (0 means as fast "
            f"as it goes)"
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
        measurement_times: a sampled controller's sample times t_n (s), or None.
        measurements: the measurements y_n it read then (m), one row per
            t_n, or None.
        joint_torques: the dynamic arm's joint torques at the sample times
            (N·m), after any torque limit, N×n; None on the kinematic plant.
        margins: rr_arm.margins.SamplingMargins of a sampled controller: the
            stability its control period and delay are predicted to have.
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
    measurement_times: np.ndarray | None = None
    measurements: np.ndarray | None = None
    joint_torques: np.ndarray | None = None
    margins: object = None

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
        if self.margins is not None and self.margins.goal_stable is False:
            return f"{why}: {self.margins.note()}"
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
        expected = left * np.exp(-rate * hold)
        if final > 2.0 * expected + 1e-3:
            return (
                f"{why}: {left * 1e3:.1f} mm were left when the path ended, and at the goal's "
                f"designed rate {rate:.3g} /s the {hold:g} s hold would leave "
                f"{expected * 1e3:.2g} mm: the loop is slower than its design (a measurement "
                f"delay or noise, torque limits, the dynamic arm's joint loop or a mismatched "
                f"arm; see rr-arm margins for a sampled controller)"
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
    """Builds the scenario's closed loop, simulates it and returns the samples.

    The Simulator uses ``scenario.simulation.simulator`` (RK3 with error
    control by default) and runs to the end in one go: no sample stops it.
    The continuous state at the sample times comes from the integrator's
    dense output (a cubic Hermite on each step), and the controller's
    discrete state (the held knot) is read by a monitor after the first step
    that follows each of its switches. Each sample is then the diagram's
    outputs evaluated at that time and state: x⁺(t), the state after the
    events at t, so a sample at a knot time holds the new knot, as
    [t_k, t_{k+1}) says.
    """
    from rr_arm.scenario import Scenario

    if not isinstance(scenario, Scenario):
        raise TypeError(
            f"simulate: scenario must be a Scenario (from load_scenario), "
            f"got {type(scenario).__name__}"
        )
    closed_loop = MakeClosedLoop(scenario)
    config = scenario.simulation
    times = sample_times(duration=config.duration, log_period=config.log_period)
    diagram = closed_loop.diagram
    controller = closed_loop.controller
    updates = controller.update_times(times[-1])
    # A sample within a hair of a knot (or of a control sample) is taken at
    # it: the knot time k·h and the sample time i·log_period may differ in
    # their last bit.
    events = controller.sample_times(times[-1])
    nearest = events[_nearest(events, times)]
    times = np.where(np.abs(nearest - times) < SAMPLE_TOLERANCE * config.log_period, nearest, times)

    simulator = Simulator(diagram)
    simulator_config = copy.copy(config.simulator)
    # Drake's dense output refuses a step shorter than machine epsilon. A
    # step cut to max_step_size from one knot would otherwise end an ulp
    # short of the next (k·h + h ≠ (k + 1)·h in floating point), leaving such
    # a step before the knot's event; one part in a million more avoids it.
    simulator_config.max_step_size *= 1.0 + 1e-6
    ApplySimulatorConfig(simulator_config, simulator)
    integrator = simulator.get_mutable_integrator()
    integrator.set_requested_minimum_step_size(MINIMUM_STEP_SIZE)
    integrator.set_throw_on_minimum_step_size_violation(True)
    context = simulator.get_mutable_context()
    if closed_loop.sensor is not None:
        if scenario.sensor.noise_std > 0.0:
            diagram.SetRandomContext(context, RandomGenerator(scenario.sensor.seed))
        closed_loop.sensor.SetInitialMeasurement(context, closed_loop.initial_ee_position)
    # The controller's discrete state after each event, labelled with the
    # event's time (-inf: after initialization). A step runs with the
    # discrete state that the events at its start left, so the monitor reads
    # it after the first step that ends later than the event.
    switched, held = [-np.inf], []
    pending = iter(updates[updates >= 0.0])
    next_switch = [next(pending, np.inf)]

    def record(context):
        held.append(controller.GetMyContextFromRoot(context).get_discrete_state().Clone())

    def monitor(context):
        if not held:
            record(context)
            return EventStatus.Succeeded()
        # Every event ends a step, so this passes at most one.
        while context.get_time() > next_switch[0]:
            switched.append(next_switch[0])
            record(context)
            next_switch[0] = next(pending, np.inf)
        return EventStatus.Succeeded()

    # A controller without discrete state (the compiled and finite-horizon
    # laws applied continuously) needs no monitor, and saves a Python call at
    # every step.
    if controller.CreateDefaultContext().num_discrete_state_groups():
        simulator.set_monitor(monitor)
    else:
        held.append(controller.CreateDefaultContext().get_discrete_state().Clone())
    start = time.perf_counter()
    try:
        simulator.Initialize()
        integrator.StartDenseIntegration()
        simulator.AdvanceTo(times[-1])
        dense = integrator.StopDenseIntegration()
        # The events due at the last sample, for its x⁺.
        simulator.AdvancePendingEvents()
    except RuntimeError as e:
        raise SimulationError(
            f"simulation failed at t = {context.get_time():.6g} s: {_cause(str(e))}"
        ) from None
    simulator.set_monitor(None)
    while next_switch[0] <= times[-1]:
        switched.append(next_switch[0])
        record(context)
        next_switch[0] = next(pending, np.inf)
    continuous = dense.vector_values(times)
    finite = np.isfinite(continuous).all(axis=0)
    if not finite.all():
        raise SimulationError(
            f"simulation failed at t = {times[np.argmin(finite)]:.6g} s: the state is not finite"
        )
    joint_positions = continuous[closed_loop.joint_position_indices].T
    ee_position = symbolic_kinematics(closed_loop.plant_kinematics).forward(joint_positions)
    switched = np.array(switched)
    evaluation_times = _just_after_switches(updates, times, config.log_period)
    reference, commands = controller.sample(
        times=evaluation_times, ee_position=ee_position, switched=switched, held=held
    )
    measurement_times = measurements = margins = None
    if controller.control_period is not None:
        measurement_times = switched[1:]
        measurements = controller.measurements(held[1:])
        margins = sampling_margins(
            controller.schedule,
            control_period=controller.control_period,
            delay=scenario.sensor.delay,
        )
    joint_torques = None
    if "joint_torques" in closed_loop.signals:
        joint_torques = _evaluate_at_samples(
            closed_loop,
            closed_loop.signals["joint_torques"],
            times=evaluation_times,
            continuous=continuous,
            switched=switched,
            held=held,
        )
    simulation_wall_time = time.perf_counter() - start
    return SimulationResult(
        time=times,
        ee_position=ee_position,
        reference=reference,
        path=closed_loop.path.vector_values(times).T,
        joint_positions=joint_positions,
        joint_velocity_commands=commands,
        goal=np.asarray(closed_loop.path.value(closed_loop.path.end_time())).ravel(),
        path_duration=closed_loop.path.end_time(),
        num_steps=simulator.get_num_steps_taken(),
        num_derivative_evaluations=integrator.get_num_derivative_evaluations(),
        synthesis_wall_time=closed_loop.synthesis_wall_time,
        simulation_wall_time=simulation_wall_time,
        goal_convergence_rate=closed_loop.controller.schedule.goal_rate(),
        task_coordinates=closed_loop.nominal_kinematics.task_coordinates,
        measurement_times=measurement_times,
        measurements=measurements,
        joint_torques=joint_torques,
        margins=margins,
    )


def _evaluate_at_samples(closed_loop, port, *, times, continuous, switched, held):
    """``port`` of the closed loop at each sample time, from the dense state and the held state."""
    diagram = closed_loop.diagram
    context = diagram.CreateDefaultContext()
    controller_context = closed_loop.controller.GetMyMutableContextFromRoot(context)
    port_context = port.get_system().GetMyContextFromRoot(context)
    rows = np.searchsorted(switched, times, side="right") - 1
    values = np.empty((len(times), port.size()))
    current = None
    for i, t in enumerate(times):
        context.SetTime(t)
        context.SetContinuousState(continuous[:, i])
        if rows[i] != current:
            current = rows[i]
            controller_context.get_mutable_discrete_state().SetFrom(held[current])
        values[i] = port.Eval(port_context)
    return values


def _just_after_switches(updates, times, log_period):
    """Where to evaluate each sample: at its time, or just after a switch the law makes then.

    The LeafSystem laws switch at t_k, the compiled ones a hair later (see
    rr_arm.controller.SWITCH_DELAY); a sample at a knot time shows the values
    after the switch either way.
    """
    evaluation_times = times.copy()
    if len(updates):
        nearest = _nearest(updates, times)
        on_update = np.abs(updates[nearest] - times) < SAMPLE_TOLERANCE * log_period
        evaluation_times[on_update] = np.maximum(times, updates[nearest])[on_update]
    return evaluation_times


def _nearest(values, times):
    """The index of the element of the sorted ``values`` nearest each of ``times``."""
    if not len(values):
        return np.zeros(len(times), dtype=int)
    after = np.clip(np.searchsorted(values, times), 0, len(values) - 1)
    before = np.clip(after - 1, 0, len(values) - 1)
    closer = np.abs(values[before] - times) < np.abs(values[after] - times)
    return np.where(closer, before, after)
