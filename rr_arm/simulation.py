"""Running a closed loop with Drake's Simulator, and recording it.

The diagram holds no loggers: a logger at the log period ends an integrator
step at every sample, which costs more than the whole loop (docs/design.md
gives the measurement). Instead the Simulator runs once to the end and the
run is recorded from what it leaves:

- the continuous state at the sample times, from the integrator's dense
  output (a cubic Hermite on each step); the tip is the simulated arm's
  forward kinematics of its joint positions;
- the reference and the command, from the design's law (its data,
  evaluated for all the samples at once) and the tip: for a law applied
  continuously, u(t_i) = law(t_i, x(t_i)), at a knot time with the new
  knot (x⁺(t): [t_k, t_{k+1}) holds knot k + 1); for a sampled one,
  u_n = law(t_n, y_n) held until t_{n+1}, with the measurements y_n that a
  monitor reads from the controller's ``measurement`` port after each
  control sample;
- the dynamic arm's torques, from Drake's InverseDynamicsController given
  the recorded state and command: those it commands, and those the plant
  receives, within the torque limits and the model's effort limits
  (DynamicArm.torque_bounds).
"""

import copy
import dataclasses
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

from rr_arm.closed_loop import ClosedLoop, MakeClosedLoop, state_indices
from rr_arm.controller import joint_speed_limits
from rr_arm.dynamic_arm import inverse_dynamics_torques
from rr_arm.errors import RrArmError, SimulationError
from rr_arm.limits import (
    MAX_PACED_SECONDS,
    MAX_SAMPLES,
    MAX_STEPS,
    MIN_ACCURACY,
    MIN_LOG_PERIOD,
    check_range,
    shown,
)
from rr_arm.results import SimulationResult

# The smallest step the integrator may take (s). Normal runs step at 1–10 ms; a
# loop that needs less is too stiff for the scenario, and stops with an error
# rather than crawling on.
MINIMUM_STEP_SIZE = 1e-6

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
    shortest = config.duration / MAX_SAMPLES
    if config.log_period < shortest:
        raise RrArmError(
            f"simulation.log_period: {config.log_period} s gives "
            f"{config.duration / config.log_period:.3g} samples over simulation.duration "
            f"{config.duration} s; at most {MAX_SAMPLES:g} are allowed, so log_period ≥ "
            f"{shortest:.3g} s"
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
    check_range("simulation.simulator.accuracy", simulator.accuracy, MIN_ACCURACY, 1.0)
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


def _cause(message):
    """One line for a Drake error raised from inside AdvanceTo."""
    first = message.strip().splitlines()[0] if message.strip() else "unknown error"
    if "smaller than minimum allowed" in first:
        return (
            f"the integrator needs steps below {MINIMUM_STEP_SIZE:g} s: the loop is too stiff "
            f"or unstable (are the gains too high? raise controller.R)"
        )
    return first.split(". ")[0]


# Above this rate (1/s) a joint's damping is too fast a mode for the explicit
# integration schemes at the minimum step: their steps must stay below about
# 2.5 divided by it.
STIFF_DAMPING_RATE = 1e4
# The integration schemes that step over a stiff mode (Drake's implicit ones).
IMPLICIT_SCHEMES = ("implicit_euler", "radau1", "radau3", "velocity_implicit_euler")


def _stiff_damping(dynamic, simulator):
    """The cause of a failed dynamic run when it is the model's joint damping; else None."""
    stiffest = dynamic.stiffest_damping()
    if stiffest is None or simulator.integration_scheme in IMPLICIT_SCHEMES:
        return None
    rate, joint, damping, inertia = stiffest
    if rate < STIFF_DAMPING_RATE:
        return None
    return (
        f"the arm's joint damping makes it too stiff for {simulator.integration_scheme}: "
        f"{joint} damps {damping:g} N·m·s/rad on {inertia:.3g} kg·m², a mode at "
        f"{rate:.3g}/s; simulation.simulator.integration_scheme: radau3 (implicit) "
        f"steps over it"
    )


def sample_times(*, duration, log_period):
    """Every ``log_period`` from 0 to ``duration``, ending exactly at ``duration`` (s)."""
    count = int(np.floor(duration / log_period + 1e-9))
    times = np.arange(count + 1) * log_period
    if duration - times[-1] > 1e-9 * duration:
        times = np.append(times, duration)
    times[-1] = min(times[-1], duration)
    return times


def make_simulator(diagram, config):
    """A Simulator of ``diagram`` with a SimulatorConfig applied, as every run uses it.

    Steps shorter than MINIMUM_STEP_SIZE stop the run with an error.
    """
    simulator = Simulator(diagram)
    config = copy.copy(config)
    # Drake's dense output refuses a step shorter than machine epsilon. A
    # step cut to max_step_size from one knot would otherwise end an ulp
    # short of the next (k·h + h ≠ (k + 1)·h in floating point), leaving such
    # a step before the knot's event; one part in a million more avoids it.
    config.max_step_size *= 1.0 + 1e-6
    ApplySimulatorConfig(config, simulator)
    integrator = simulator.get_mutable_integrator()
    integrator.set_requested_minimum_step_size(MINIMUM_STEP_SIZE)
    integrator.set_throw_on_minimum_step_size_violation(True)
    return simulator


def simulate_design(design):
    """Builds a Design's closed loop (MakeClosedLoop), simulates it and returns its samples.

    Raises:
        TypeError: ``design`` is not a Design (rr_arm.make_design makes one).
    """
    # By what it has: rr_arm.design, a layer above, makes it.
    if not all(hasattr(design, name) for name in ("scenario", "law", "kinematics", "path")):
        raise TypeError(
            f"simulate_design: design must be a Design (from make_design), "
            f"got {type(design).__name__}"
        )
    return simulate_closed_loop(MakeClosedLoop(design))


def simulate_closed_loop(closed_loop):
    """Simulates a closed loop (rr_arm.closed_loop.MakeClosedLoop) and returns its samples.

    The Simulator uses the scenario's ``simulation.simulator`` (RK3 with
    error control by default) and runs to the end in one go: no sample stops
    it. See the module's docstring for how the samples are recorded.

    Raises:
        TypeError: ``closed_loop`` is not a ClosedLoop.
    """
    if not isinstance(closed_loop, ClosedLoop):
        raise TypeError(
            f"simulate_closed_loop: closed_loop must be a ClosedLoop (from MakeClosedLoop), "
            f"got {type(closed_loop).__name__}"
        )
    design = closed_loop.design
    config = design.scenario.simulation
    law, period = design.law, design.controller.control_period
    check_simulation_config(
        config, knot_period=design.scenario.trajectory.knot_period, control_period=period
    )
    times = sample_times(duration=config.duration, log_period=config.log_period)
    # A sample within a hair of a knot (or of a control sample) is taken at
    # it: the knot time k·h and the sample time i·log_period may differ in
    # their last bit.
    events = law.schedule.times if period is None else _control_samples(period, times[-1])
    nearest = events[_nearest(events, times)]
    times = np.where(np.abs(nearest - times) < SAMPLE_TOLERANCE * config.log_period, nearest, times)

    diagram = closed_loop.diagram
    simulator = make_simulator(diagram, config.simulator)
    integrator = simulator.get_mutable_integrator()
    context = simulator.get_mutable_context()
    if closed_loop.sensor is not None:
        sensor = design.scenario.sensor
        if sensor.noise_std > 0.0:
            diagram.SetRandomContext(context, RandomGenerator(sensor.seed))
        # What the sensor measures before its first sample: the tip, or the
        # joint state at rest for a law on the arm's dynamics.
        initial = design.initial_ee_position
        if closed_loop.integrator is None:
            joints = design.initial_joint_positions
            initial = np.concatenate([joints, np.zeros_like(joints)])
        closed_loop.sensor.SetInitialMeasurement(context, initial)
    measurements = _MeasurementMonitor(closed_loop, times[-1]) if period is not None else None
    if measurements is not None:
        simulator.set_monitor(measurements)
    start = time.perf_counter()
    try:
        simulator.Initialize()
        integrator.StartDenseIntegration()
        simulator.AdvanceTo(times[-1])
        dense = integrator.StopDenseIntegration()
        # The events due at the last sample, for its x⁺.
        simulator.AdvancePendingEvents()
    except RuntimeError as e:
        cause = _cause(str(e))
        if closed_loop.dynamic is not None and "smaller than minimum allowed" in str(e):
            cause = _stiff_damping(closed_loop.dynamic, config.simulator) or cause
        raise SimulationError(
            f"simulation failed at t = {context.get_time():.6g} s: {cause}"
        ) from None
    if measurements is not None:
        simulator.clear_monitor()
        measurements.finish(context)
    continuous = dense.vector_values(times)
    finite = np.isfinite(continuous).all(axis=0)
    if not finite.all():
        raise SimulationError(
            f"simulation failed at t = {times[np.argmin(finite)]:.6g} s: the state is not finite"
        )
    joint_positions = continuous[closed_loop.joint_position_indices].T
    ee_position = design.simulated_kinematics.forwards(joint_positions)
    if closed_loop.integrator is None:
        return _torque_law_result(
            design, closed_loop, continuous, times, ee_position, simulator, start, measurements
        )
    if measurements is None:
        reference = law.reference(times)
        commands = law.command(times, ee_position)
    else:
        held = law.sampled()
        sample_index = np.searchsorted(measurements.times, times, side="right") - 1
        reference = held.reference(measurements.times)[sample_index]
        commands = held.command(measurements.times, measurements.values)[sample_index]
    ee_position = design.task.aligned(ee_position, reference)
    if design.controller.max_joint_speed is not None:
        limit = joint_speed_limits(design.controller.max_joint_speed, commands.shape[1])
        commands = np.clip(commands, -limit, limit)
    commanded_torques = joint_torques = torque_limits = None
    if closed_loop.dynamic is not None:
        # The plant's state [θ, θ̇] and the desired state [θ_d, u] it was given;
        # the plant receives the controller's torques within their bounds.
        commanded_torques = inverse_dynamics_torques(
            closed_loop.dynamic.inverse_dynamics,
            estimated=continuous[closed_loop.plant_state_indices].T,
            desired=np.hstack([continuous[closed_loop.integrator_state_indices].T, commands]),
        )
        torque_limits = closed_loop.dynamic.torque_bounds()
        joint_torques = np.clip(commanded_torques, -torque_limits, torque_limits)
    simulation_wall_time = time.perf_counter() - start
    return SimulationResult.from_design(
        design,
        time=times,
        ee_position=ee_position,
        reference=reference,
        joint_positions=joint_positions,
        joint_velocity_commands=commands,
        num_steps=simulator.get_num_steps_taken(),
        num_derivative_evaluations=integrator.get_num_derivative_evaluations(),
        simulation_wall_time=simulation_wall_time,
        measurement_times=None if measurements is None else measurements.times,
        measurements=None if measurements is None else measurements.values,
        joint_torques=joint_torques,
        commanded_joint_torques=commanded_torques,
        torque_limits=torque_limits,
    )


def _torque_law_result(
    design, closed_loop, continuous, times, ee_position, simulator, start, sampled
):
    """The record of a run of a law on the arm's dynamics (rr_arm.torque_law).

    Its commands are the torques τ = law(t, x) of the recorded joint state
    x = [θ, θ̇] (and z, with integral action), received within
    DynamicArm.torque_bounds; a sampled law's, u_n = law(t_n, y_n) held until
    t_{n+1}, from the measurements ``sampled`` read (with the integral's sum). The result's
    ``joint_velocity_commands`` are the joint velocities θ̇ themselves (the
    law commands none) and its reference the path p(t), which the nominal
    joint state x̄(t) follows.
    """
    law = design.law
    state = continuous[closed_loop.plant_state_indices].T
    n = state.shape[1] // 2
    integral = closed_loop.controller.error_integral
    # A continuous integral's state; a sampled one's is discrete.
    indices = (
        state_indices(closed_loop.diagram, integral)
        if integral is not None and integral.num_continuous_states()
        else None
    )

    if sampled is None:
        # The law's signal [θ, θ̇, z], with the integral of the joint error.
        measured = state if indices is None else np.hstack([state, continuous[indices].T])
        commanded_torques = law.command(times, measured)
    else:
        # y_n is what the law read, its integral's sum z_n included.
        sample_index = np.searchsorted(sampled.times, times, side="right") - 1
        commanded_torques = law.sampled().command(sampled.times, sampled.values)[sample_index]
    torque_limits = closed_loop.dynamic.torque_bounds()
    reference = design.path.vector_values(times).T
    integrator = simulator.get_integrator()
    return SimulationResult.from_design(
        design,
        time=times,
        ee_position=design.task.aligned(ee_position, reference),
        reference=reference,
        joint_positions=state[:, :n],
        joint_velocity_commands=state[:, n:],
        num_steps=simulator.get_num_steps_taken(),
        num_derivative_evaluations=integrator.get_num_derivative_evaluations(),
        simulation_wall_time=time.perf_counter() - start,
        measurement_times=None if sampled is None else sampled.times,
        measurements=None if sampled is None else sampled.values,
        joint_torques=np.clip(commanded_torques, -torque_limits, torque_limits),
        commanded_joint_torques=commanded_torques,
        torque_limits=torque_limits,
    )


def _control_samples(period, end_time):
    """The control samples t_n = n·T up to ``end_time``, computed as Drake's periodic events are."""
    count = math.floor(end_time / period + 1e-9)
    return np.arange(count + 1) * period


class _MeasurementMonitor:
    """A Simulator monitor that reads a sampled controller's measurement y_n after each t_n.

    A step runs with the discrete state that the events at its start left,
    so the measurement sampled at t_n is read after the first step that ends
    later than t_n; every event ends a step, so a step passes at most one.

    Attributes:
        times: the control samples t_n read (s).
        values: the measurements y_n (m), one row per t_n.
    """

    def __init__(self, closed_loop, end_time):
        self._port = closed_loop.controller.measurement
        period = closed_loop.design.controller.control_period
        self._pending = iter(_control_samples(period, end_time))
        self._next = next(self._pending)
        self._times, self._values = [], []

    def __call__(self, context):
        while context.get_time() > self._next:
            self._read(context)
        return EventStatus.Succeeded()

    def _read(self, context):
        hold_context = self._port.get_system().GetMyContextFromRoot(context)
        self._times.append(self._next)
        self._values.append(self._port.Eval(hold_context).copy())
        self._next = next(self._pending, math.inf)

    def finish(self, context):
        """Reads the samples at the end time, after its pending events."""
        while self._next <= context.get_time():
            self._read(context)
        self.times = np.array(self._times)
        self.values = np.array(self._values)


def _nearest(values, times):
    """The index of the element of the sorted ``values`` nearest each of ``times``."""
    if not len(values):
        return np.zeros(len(times), dtype=int)
    after = np.clip(np.searchsorted(values, times), 0, len(values) - 1)
    before = np.clip(after - 1, 0, len(values) - 1)
    closer = np.abs(values[before] - times) < np.abs(values[after] - times)
    return np.where(closer, before, after)
