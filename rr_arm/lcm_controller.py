"""The TVLQR block as a controller process: joint status in, joint position commands out, over LCM.

``rr-arm control`` runs the scenario's law against whatever driver publishes
the status of rr_arm.lcm_link's contract (``rr-arm driver``, or Drake's iiwa
driver for a 7-joint arm), in real time:

    LcmSubscriberSystem(status) → IiwaStatusReceiver → the tool's kinematics
        → the law (sampled every control period) → u → Integrator
        → PeriodEnd → IiwaCommandSender → LcmPublisherSystem(command)

It waits for the first status, and plans from the joints it measures: the
path starts at the tool's pose there, wherever the arm is (a controller
started away from home, or restarted mid-run, goes from where the arm is to
the goal). Each command is a joint position: the integral of the law's
velocity command up to the next sample, ∫₀^{t_{n+1}} u = θ_c(t_n) + u_n·T,
where the block's command takes the arm by then; it is sent just after
each sample t_n. The controller stops commanding and ends the run when the
newest status is older than ``lcm.status_timeout`` (LinkLost).

The run is recorded as ``simulate`` records one (rr_arm.results), one row
per control sample, with the measured tool signal, and beside it when the
status it used was made and received and when the command went out.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from rr_arm.lcm_link import (
    PUBLISH_OFFSET,
    StaleLink,
    WallClock,
    check_lcm_config,
    lcm_url,
    make_lcm,
    make_publisher,
    make_status_subscriber,
    status_message,
    to_utime,
    wait_for_status,
    wall_clock,
)

# The simulator runs in slices of this long (s), between which the process
# can be interrupted.
SLICE = 0.05


class PeriodEnd(LeafSystem):
    """θ_c + u·(t_{n+1} − t): where the held command u takes the joints by the next sample.

    Inputs ``joint_positions`` (the integral of u) and
    ``joint_velocity_command`` (u, held over [t_n, t_{n+1})); output
    ``position`` (n).
    """

    def __init__(self, *, num_joints, period):
        super().__init__()
        self._period = period
        self._q = self.DeclareVectorInputPort("joint_positions", num_joints)
        self._u = self.DeclareVectorInputPort("joint_velocity_command", num_joints)
        self.DeclareVectorOutputPort("position", num_joints, self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        remaining = (math.floor(t / self._period + 1e-9) + 1) * self._period - t
        output.SetFromVector(self._q.Eval(context) + remaining * self._u.Eval(context))


class LinkRecorder(LeafSystem):
    """Records each control sample: what was measured and commanded, and when (wall clock).

    Just after each sample t_n it reads the stamp of the status the sample
    used and the command that status says the arm follows, the measured
    tool signal y_n, the reference, the measured joints, the command u_n and
    the joint position sent, and the wall clock; ``rows`` holds them.
    """

    def __init__(self, *, period, num_joints, signal_size):
        super().__init__()
        self.rows = []
        ports = {
            "status_time": 1,
            "position_commanded": num_joints,
            "measurement": signal_size,
            "reference": signal_size,
            "joint_positions": num_joints,
            "joint_velocity_command": num_joints,
            "position_sent": num_joints,
        }
        self._ports = {
            name: self.DeclareVectorInputPort(name, size) for name, size in ports.items()
        }
        self.DeclarePeriodicPublishEvent(period, PUBLISH_OFFSET, self._record)

    def _record(self, context):
        row = {name: np.array(port.Eval(context)) for name, port in self._ports.items()}
        row["time"] = context.get_time() - PUBLISH_OFFSET
        row["send_time"] = wall_clock()
        self.rows.append(row)


@dataclasses.dataclass
class LcmController:
    """The handles of AddLcmController's systems."""

    law: object
    recorder: LinkRecorder
    stale: StaleLink


def AddLcmController(*, builder, design, lcm, lcm_config, initial_joint_positions, subscriber=None):
    """Adds the controller's side of the contract to ``builder``, on ``lcm`` (module docstring).

    Args:
        builder: a DiagramBuilder, to which the caller adds an
            LcmInterfaceSystem for ``lcm``.
        design: the Design to run, planned from ``initial_joint_positions``;
            its controller must have a control period.
        lcm: a DrakeLcmInterface.
        lcm_config: the LcmConfig.
        initial_joint_positions: the measured joints the run starts from.
        subscriber: the status channel's LcmSubscriberSystem
            (rr_arm.lcm_link.make_status_subscriber), made before the first
            status arrived so that the run starts with it; None makes one.

    Returns:
        An LcmController.
    """
    from drake import lcmt_iiwa_command
    from pydrake.manipulation import IiwaCommandSender, IiwaControlMode, IiwaStatusReceiver
    from pydrake.systems.primitives import Integrator

    from rr_arm.controller import AddTrackingLaw
    from rr_arm.kinematics import AddEndEffectorPosition

    period = design.controller.control_period
    n = design.kinematics.num_joints
    subscriber = builder.AddNamedSystem(
        "status_subscriber", subscriber or make_status_subscriber(lcm, lcm_config)
    )
    receiver = builder.AddNamedSystem("status_receiver", IiwaStatusReceiver(n))
    builder.Connect(subscriber.get_output_port(), receiver.get_input_port())
    measured = receiver.get_position_measured_output_port()
    tool = AddEndEffectorPosition(
        builder=builder, kinematics=design.kinematics, name="arm_kinematics"
    )
    builder.Connect(measured, tool.get_input_port())
    law = AddTrackingLaw(
        builder=builder, law=design.law, config=design.controller, name="tvlqr_controller"
    )
    for port in law.ee_position:
        builder.Connect(tool.get_output_port(), port)
    integrator = builder.AddNamedSystem("command_integrator", Integrator(n))
    integrator.set_default_integral_value(initial_joint_positions)
    builder.Connect(law.joint_velocity_command, integrator.get_input_port())
    ahead = builder.AddNamedSystem("command_position", PeriodEnd(num_joints=n, period=period))
    builder.Connect(integrator.get_output_port(), ahead.GetInputPort("joint_positions"))
    builder.Connect(law.joint_velocity_command, ahead.GetInputPort("joint_velocity_command"))
    clock = builder.AddNamedSystem("command_clock", WallClock())
    sender = builder.AddNamedSystem(
        "command_sender", IiwaCommandSender(n, IiwaControlMode.kPositionOnly)
    )
    builder.Connect(ahead.get_output_port(), sender.get_position_input_port())
    builder.Connect(clock.get_output_port(), sender.get_time_input_port())
    publisher = builder.AddNamedSystem(
        "command_publisher",
        make_publisher(lcm_config.command_channel, lcmt_iiwa_command, lcm, period=period),
    )
    builder.Connect(sender.get_output_port(), publisher.get_input_port())
    stale = builder.AddNamedSystem(
        "status_watchdog", StaleLink(timeout=lcm_config.status_timeout, terminate=True)
    )
    builder.Connect(receiver.get_time_measured_output_port(), stale.get_stamp_input_port())
    recorder = builder.AddNamedSystem(
        "recorder",
        LinkRecorder(period=period, num_joints=n, signal_size=design.task.signal_size),
    )
    for name, port in (
        ("status_time", receiver.get_time_measured_output_port()),
        ("position_commanded", receiver.get_position_commanded_output_port()),
        ("measurement", law.measurement),
        ("reference", law.reference),
        ("joint_positions", measured),
        ("joint_velocity_command", law.joint_velocity_command),
        ("position_sent", ahead.get_output_port()),
    ):
        builder.Connect(port, recorder.GetInputPort(name))
    return LcmController(law, recorder, stale)


@dataclasses.dataclass
class ControlRun:
    """A run of the controller over LCM, as recorded.

    Attributes:
        result: the run as a SimulationResult, one row per control sample:
            the measured tool signal as ``ee_position``, the measured joints,
            the commands u.
        status_time: when each row's status was made (the driver's utime, s
            since the Unix epoch).
        receive_time: when the controller received that status (wall, s).
        send_time: when the row's command went out (wall, s).
        round_trip: per row, from its command going out to the arrival of
            the first status that shows the arm following it (s; nan for a
            command no status showed, e.g. one dropped).
        status_arrivals: each distinct status received, in order: [when it
            was made (s since the Unix epoch), when it arrived (wall, s)].
        statuses_expected: how many the driver should have sent over that
            time, at its status period.
        status_period: the driver's status period (s), as the scenario has it.
        ended_by: None, or the LinkLost message that ended the run.
        start_joint_positions: the measured joints it planned from.
    """

    result: object
    status_time: np.ndarray
    receive_time: np.ndarray
    send_time: np.ndarray
    round_trip: np.ndarray
    status_arrivals: np.ndarray
    statuses_expected: int
    status_period: float
    ended_by: str | None
    start_joint_positions: np.ndarray

    @property
    def latency(self):
        """Status receive → command send, per row (s)."""
        return self.send_time - self.receive_time

    @property
    def measurement_age(self):
        """Status made → command sent, per row (s): how old each sample's measurement was."""
        return self.send_time - self.status_time

    @property
    def statuses_lost(self):
        """Statuses the driver should have sent that never arrived."""
        return max(self.statuses_expected - len(self.status_arrivals), 0)

    @property
    def wall_start(self):
        """The wall clock at the run's t = 0 (s since the Unix epoch)."""
        return float(self.send_time[0] - self.result.time[0] - PUBLISH_OFFSET)

    def to_csv(self, path):
        """Writes ``simulate``'s CSV columns, then status_time, receive_time and send_time.

        The three are wall-clock times less ``wall_start``: seconds on the
        run's own time axis, to a microsecond.
        """
        start = self.wall_start
        self.result.to_csv(
            path,
            extra={
                "status_time": self.status_time - start,
                "receive_time": self.receive_time - start,
                "send_time": self.send_time - start,
            },
        )


def check_control_scenario(scenario):
    """Raises RrArmError for a scenario the controller cannot run over LCM."""
    from rr_arm.errors import RrArmError

    check_lcm_config(scenario.lcm)
    if scenario.controller.control_period is None:
        raise RrArmError(
            "controller.control_period: must be set to control over LCM (the commands go out "
            "every control period), e.g. controller: {control_period: 0.01}"
        )


def planned_from(scenario, joint_positions):
    """``scenario`` planned from the measured ``joint_positions``: its home there, no offset."""
    arm = dataclasses.replace(scenario.arm, home=[float(q) for q in joint_positions])
    return dataclasses.replace(scenario, arm=arm, initial_joint_offset=None)


def run_control(scenario, *, lcm=None, say=print, lcm_log=None):
    """Runs the scenario's law against the driver on ``lcm`` until its duration ends.

    Args:
        scenario: a checked Scenario with a control period.
        lcm: a DrakeLcmInterface, or None for one on ``scenario.lcm.url``.
        say: called with each line the controller has to say.
        lcm_log: an object with ``write_event(utime, channel, data)`` (the
            ``lcm`` package's EventLog) to log every message on the two
            channels, or None.

    Returns:
        A ControlRun; ``ended_by`` says when the status went stale first.

    Raises:
        LinkLost: no status arrived within ``lcm.status_timeout`` of the start.
        RrArmError: the status does not fit the scenario's arm, or no path
            from the measured pose.
    """
    from drake import lcmt_iiwa_status
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmInterfaceSystem

    from rr_arm.design import make_arm_kinematics, make_design

    check_control_scenario(scenario)
    config = scenario.lcm
    lcm = lcm if lcm is not None else make_lcm(config)
    n = make_arm_kinematics(scenario.arm).num_joints
    received = {}

    def on_status(data):
        message = lcmt_iiwa_status.decode(data)
        received.setdefault(message.utime, wall_clock())

    lcm.Subscribe(config.status_channel, on_status)
    if lcm_log is not None:
        for channel in (config.status_channel, config.command_channel):
            lcm.Subscribe(
                channel,
                lambda data, channel=channel: lcm_log.write_event(
                    to_utime(wall_clock()), channel, data
                ),
            )
    # Made before the first status arrives, so that the run starts with it.
    subscriber = make_status_subscriber(lcm, config)
    start = wait_for_status(lcm, config, num_joints=n)
    design = make_design(planned_from(scenario, start))
    period = design.controller.control_period
    say(
        f"control: {design.controller.implementation} law every {1e3 * period:g} ms at "
        f"{lcm_url(config)}, planned from the measured joints "
        f"[{', '.join(f'{q:.4g}' for q in start)}]"
    )
    builder = DiagramBuilder()
    builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
    handles = AddLcmController(
        builder=builder,
        design=design,
        lcm=lcm,
        lcm_config=config,
        initial_joint_positions=start,
        subscriber=subscriber,
    )
    diagram = builder.Build()
    diagram.set_name("rr_arm_lcm_controller")
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(1.0)
    simulator.Initialize()
    ended_by = _advance(simulator, handles, scenario)
    return _control_run(design, handles.recorder.rows, received, start, ended_by)


def _control_run(design, rows, received, start, ended_by):
    from rr_arm.results import SimulationResult

    def column(name):
        return np.array([row[name] for row in rows], dtype=float)

    times = column("time")
    path = design.path
    status_time = column("status_time").ravel()
    receive_time = np.array(
        [received.get(int(round(s * 1e6)), math.nan) for s in status_time], dtype=float
    )
    utimes = sorted(received)
    period = design.scenario.lcm.status_period
    # The driver stamps its statuses a period apart: a gap is the ones lost.
    gaps = np.round(np.diff(utimes) * 1e-6 / period)
    expected = int(np.sum(gaps)) + 1 if utimes else 0
    result = SimulationResult(
        time=times,
        ee_position=column("measurement"),
        reference=column("reference"),
        path=path.vector_values(times).T,
        joint_positions=column("joint_positions"),
        joint_velocity_commands=column("joint_velocity_command"),
        goal=np.asarray(path.value(path.end_time())).ravel(),
        path_duration=path.end_time(),
        num_steps=0,
        num_derivative_evaluations=0,
        synthesis_wall_time=design.synthesis_wall_time,
        simulation_wall_time=float(times[-1]) if len(times) else 0.0,
        goal_convergence_rate=design.law.schedule.goal_rate(),
        task=design.task,
        joint_names=design.kinematics.joint_names,
        controller=design.controller,
    )
    return ControlRun(
        result=result,
        status_time=status_time,
        receive_time=receive_time,
        send_time=column("send_time").ravel(),
        round_trip=_round_trips(column("position_sent"), column("position_commanded"), receive_time)
        - column("send_time").ravel(),
        status_arrivals=np.array(
            [[utime * 1e-6, received[utime]] for utime in utimes], dtype=float
        ).reshape(-1, 2),
        statuses_expected=expected,
        status_period=period,
        ended_by=ended_by,
        start_joint_positions=start,
    )


def run_in_process(scenario, *, say=print, realtime=False):
    """The driver and the controller in one diagram on one in-process ``memq://`` LCM.

    The same systems as ``rr-arm driver`` and ``rr-arm control`` (AddArmDriver
    and AddLcmController, each on the messages of the other), for where two
    processes cannot talk: the controller plans from the driver's start.
    Without ``realtime`` the run goes as fast as it can, so the wall-clock
    times it records say nothing of latency.

    Returns:
        A ControlRun.
    """
    from drake import lcmt_iiwa_status
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmInterfaceSystem

    from rr_arm.design import make_design
    from rr_arm.driver import AddArmDriver, check_fault_config

    check_control_scenario(scenario)
    check_fault_config(scenario.faults)
    config = scenario.lcm
    lcm = DrakeLcm("memq://")
    driven = make_design(scenario)
    start = driven.initial_joint_positions
    design = make_design(planned_from(scenario, start))
    received = {}
    lcm.Subscribe(
        config.status_channel,
        lambda data: received.setdefault(lcmt_iiwa_status.decode(data).utime, wall_clock()),
    )
    builder = DiagramBuilder()
    builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
    AddArmDriver(
        builder=builder,
        design=driven,
        lcm=lcm,
        lcm_config=config,
        faults=scenario.faults,
        say=lambda text: say(f"driver: {text}"),
    )
    handles = AddLcmController(
        builder=builder, design=design, lcm=lcm, lcm_config=config, initial_joint_positions=start
    )
    diagram = builder.Build()
    # The driver has been up a moment when the controller starts: its first status.
    lcm.Publish(config.status_channel, status_message(start, utime=to_utime(wall_clock())).encode())
    lcm.HandleSubscriptions(0)
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(1.0 if realtime else 0.0)
    simulator.Initialize()
    ended_by = _advance(simulator, handles, scenario)
    return _control_run(design, handles.recorder.rows, received, start, ended_by)


def _advance(simulator, handles, scenario):
    """Advances to the scenario's duration in slices; says why if the status went stale."""
    context = simulator.get_mutable_context()
    duration, config = scenario.simulation.duration, scenario.lcm
    while context.get_time() < duration - 1e-9:
        status = simulator.AdvanceTo(min(context.get_time() + SLICE, duration))
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            now = context.get_time()
            return (
                f"control: no new status on {config.status_channel} for "
                f"{now - handles.stale.stale_since:.3f} s at t = {now:.3f} s "
                f"(lcm.status_timeout {config.status_timeout:g} s); stopped commanding"
            )
    return None


def _round_trips(sent, followed, receive_time):
    """For each command sent, the arrival of the first later status that follows it (nan: none)."""
    arrivals = np.full(len(sent), math.nan)
    for k, position in enumerate(sent):
        later = np.flatnonzero(np.all(followed[k + 1 :] == position, axis=1))
        if len(later):
            arrivals[k] = receive_time[k + 1 + later[0]]
    return arrivals


def control_summary(run):
    """The lines ``rr-arm control`` prints of a run: its errors, latency and losses."""
    from rr_arm.lcm_link import quantile_ms

    result = run.result
    metrics = result.metrics()
    trips = run.round_trip[np.isfinite(run.round_trip)]
    outcome = "stopped: the status went stale" if run.ended_by else result.outcome()
    lines = [
        f"control: {len(result.time)} control samples over {result.time[-1]:g} s; {outcome}",
        f"  RMS error to path       {metrics['rms_error_to_path'] * 1e3:9.3f} mm",
        f"  max error to path       {metrics['max_error_to_path'] * 1e3:9.3f} mm",
        f"  final error             {metrics['final_error'] * 1e3:9.3f} mm",
    ]
    if "max_orientation_error_to_path" in metrics:
        lines.append(f"  max orientation error   {metrics['max_orientation_error_to_path']:9.3f} °")
    lines += [
        f"  latency, status received → command sent: p50 "
        f"{quantile_ms(run.latency, 0.5):.3f} ms, p99 {quantile_ms(run.latency, 0.99):.3f} ms",
        f"  round trip, command sent → its status received: p50 "
        f"{quantile_ms(trips, 0.5):.3f} ms, p99 {quantile_ms(trips, 0.99):.3f} ms",
        f"  statuses: {len(run.status_arrivals)} received, {run.statuses_lost} lost of "
        f"{run.statuses_expected}",
    ]
    return lines


def in_process_run(scenario, run):
    """The same scenario simulated in one process, for comparison with a run over LCM.

    Planned from the joints the run measured first, at the same control
    period, with the measurement delay of ``loop_delay``.
    """
    from rr_arm.run import simulate

    period = scenario.controller.control_period
    delay = loop_delay(run, period)
    planned = planned_from(scenario, run.start_joint_positions)
    sensor = dataclasses.replace(planned.sensor, delay=delay)
    simulation = dataclasses.replace(
        planned.simulation, duration=float(run.result.time[-1]) or period
    )
    return simulate(dataclasses.replace(planned, sensor=sensor, simulation=simulation))


def loop_delay(run, period):
    """The measurement delay (s, whole control periods) that a run's round trips amount to.

    Without latency a command sent just after t_n is measured at t_{n+1},
    as in the sampled loop without delay; a median round trip r (command
    sent → the status that follows it received) makes that the
    ⌈r/T⌉-th sample instead, a delay of ⌈r/T⌉ − 1 periods.
    """
    trips = run.round_trip[np.isfinite(run.round_trip)]
    if not len(trips):
        return 0.0
    return max(math.ceil(float(np.median(trips)) / period - 1e-9) - 1, 0) * period
