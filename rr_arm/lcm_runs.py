"""The two processes over LCM, and both in one: ``rr-arm driver`` and ``rr-arm control``.

``run_driver`` runs a scenario's simulated arm as the driver
(rr_arm.driver.AddArmDriver) and ``run_control`` its law as the controller
(rr_arm.lcm_controller.AddLcmController), each in its own real-time Simulator
on the scenario's LCM URL. ``run_in_process`` puts both in one diagram on an
in-process ``memq://`` bus. A controller's run comes back as a ControlRun:
the run as ``simulate`` records one, with the times of its messages, and
what ``rr-arm control`` prints and plots of it.
"""

import dataclasses
import functools
import math
import time
import typing

import numpy as np
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from rr_arm.control_run import ControlRun, StatusArrivals, round_trips
from rr_arm.design import make_arm_kinematics, make_design
from rr_arm.driver import AddArmDriver, check_fault_config, describe
from rr_arm.errors import RrArmError
from rr_arm.lcm_controller import AddLcmController
from rr_arm.lcm_link import (
    PythonLcmInterface,
    check_lcm_config,
    checked_commands,
    checked_status,
    lcm_url,
    make_lcm,
    quantile_ms,
    status_message,
    wait_for_status,
)
from rr_arm.limits import MAX_PACED_SECONDS
from rr_arm.link import POLL_PERIOD, SharedLink, to_utime, wall_clock
from rr_arm.metric_format import metric_lines
from rr_arm.results import SimulationResult
from rr_arm.run import simulate
from rr_arm.scenario import Scenario

# The simulators run in slices of this long (s), between which the process
# can be interrupted.
SLICE = 0.05


def check_control_scenario(scenario, *, realtime=True):
    """Raises RrArmError for a scenario the controller cannot run over LCM.

    ``realtime``: whether the run is paced to the wall clock, as every run
    against a driver in another process is; its duration is then bounded
    as a paced simulation's is (MAX_PACED_SECONDS).

    Raises:
        TypeError: ``scenario`` is not a Scenario (rr_arm.load_scenario).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(
            f"the controller over LCM runs a Scenario (from load_scenario), "
            f"got {type(scenario).__name__} {scenario!r:.40}"
        )
    check_link_periods(scenario)
    if scenario.controller.control_period is None:
        raise RrArmError(
            "controller.control_period: must be set to control over LCM (the commands go out "
            "every control period), e.g. controller: {control_period: 0.01}"
        )
    duration = scenario.simulation.duration
    if realtime and duration > MAX_PACED_SECONDS:
        raise RrArmError(
            f"simulation.duration: the controller runs in real time over LCM, so "
            f"{duration:g} s is {duration:g} s of wall-clock time; at most "
            f"{MAX_PACED_SECONDS:g} s are allowed"
        )


def check_link_periods(scenario):
    """Raises RrArmError for periods and timeouts of the link that cannot work together.

    The status timeout must outlast a status period (or every run would end
    at once), the command timeout a control period (or the driver would hold
    between commands), and the control period the simulators' step
    (POLL_PERIOD), after which each command goes out.
    """
    config, period = scenario.lcm, scenario.controller.control_period
    check_lcm_config(config)
    if not config.status_timeout > config.status_period:
        raise RrArmError(
            f"lcm.status_timeout: must exceed lcm.status_period ({config.status_period:g} s), "
            f"got {config.status_timeout:g} s"
        )
    if period is None:
        return
    if period < POLL_PERIOD:
        raise RrArmError(
            f"controller.control_period: must be at least {POLL_PERIOD:g} s over LCM, "
            f"got {period:g} s"
        )
    if not config.command_timeout > period:
        raise RrArmError(
            f"lcm.command_timeout: must exceed controller.control_period ({period:g} s), "
            f"got {config.command_timeout:g} s"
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
        A ControlRun; ``ended_by`` says why it stopped early: the status
        went stale, or a second driver or controller came on the link.

    Raises:
        LinkLost: no status arrived within ``lcm.startup_timeout`` of the start.
        SharedLink: a second driver or controller was on the link before the
            run started.
        RrArmError: the first status does not fit the scenario's arm, or no
            path from the measured pose.
    """

    check_control_scenario(scenario)
    config = scenario.lcm
    lcm = lcm if lcm is not None else make_lcm(config)
    kinematics = make_arm_kinematics(scenario.arm)
    n = kinematics.num_joints
    arrivals = StatusArrivals()
    if lcm_log is not None:
        for channel in (config.status_channel, config.command_channel):
            lcm.Subscribe(
                channel,
                lambda data, channel=channel: lcm_log.write_event(
                    to_utime(wall_clock()), channel, data
                ),
            )
    # Made before the first status arrives, so that the run starts with it,
    # and both hear a second sender from the start.
    status = checked_status(lcm, config, num_joints=n, say=say, on_message=arrivals.add)
    commands = checked_commands(
        lcm, config, num_joints=n, control_period=scenario.controller.control_period
    )
    start = wait_for_status(lcm, config, kinematics=kinematics)
    design = make_design(planned_from(scenario, start))
    period = design.controller.control_period
    say(
        f"control: {design.controller.implementation} law every {1e3 * period:g} ms at "
        f"{lcm_url(config)}, planned from the measured joints "
        f"[{', '.join(f'{q:.4g}' for q in start)}]"
    )
    add = _controller(design, lcm, config, start, status=status, commands=commands)
    diagram, handles = _process(lcm, add, name="rr_arm_lcm_controller")
    # The newest status, checked, into the subscriber before the run starts:
    # those passed on before it was made reached no one. What came while it
    # planned shows a second sender before it commands anything.
    lcm.HandleSubscriptions(0)
    conflict = status.conflict or commands.conflict
    if conflict is not None:
        raise SharedLink(f"control: {conflict}; did not start commanding")
    status.pass_on_last()
    status.lcm.HandleSubscriptions(0)
    return _run_controller(diagram, handles, scenario, design, arrivals, start, rate=1.0, say=say)


def _process(lcm, add, *, name=None):
    """One process's diagram: a PythonLcmInterface of ``lcm``, then ``add(builder=…)``'s systems.

    Returns:
        (the diagram, what ``add`` returned).
    """
    builder = DiagramBuilder()
    builder.AddNamedSystem("lcm", PythonLcmInterface(lcm))
    handles = add(builder=builder)
    diagram = builder.Build()
    if name is not None:
        diagram.set_name(name)
    return diagram, handles


def _driver(scenario, design, lcm, say):
    """What adds the scenario's driver of ``design`` on ``lcm`` to a builder (_process)."""
    return functools.partial(
        AddArmDriver,
        design=design,
        lcm=lcm,
        lcm_config=scenario.lcm,
        faults=scenario.faults,
        say=say,
    )


def _controller(design, lcm, config, start, *, status, commands=None):
    """What adds the controller of ``design``, planned from ``start``, to a builder (_process)."""
    return functools.partial(
        AddLcmController,
        design=design,
        lcm=lcm,
        lcm_config=config,
        initial_joint_positions=start,
        status=status,
        commands=commands,
    )


def _run_controller(diagram, handles, scenario, design, arrivals, start, *, rate, say):
    """Runs a controller's diagram at real-time ``rate`` (0: as fast as it can); its ControlRun."""
    simulator = Simulator(diagram)
    pace = RealTime(simulator, rate=rate)
    ending = _advance(simulator, handles, scenario, pace=pace, say=say)
    recorder = handles.remote.recorder
    rows = recorder.rows(recorder.GetMyContextFromRoot(simulator.get_context()))
    return _control_run(design, handles, rows, arrivals, start, ending)


class RealTime:
    """Starts a simulator paced in real time, and says how far behind the wall clock it runs.

    Drake paces a simulation from the start of ``Initialize``, before the
    initialization events anchor the messages' clocks (WallClock) to the
    wall: a slow initialization would make every stamp lead the wall by its
    length. Paced from the end of ``Initialize`` instead, a stamp never
    leads the wall by more than the step being taken.

    Args:
        simulator: a Simulator of the process's diagram, not yet initialized.
        rate: its target real-time rate; 0 runs as fast as it can.
    """

    def __init__(self, simulator, *, rate=1.0):
        self._simulator = simulator
        simulator.set_target_realtime_rate(rate)
        simulator.Initialize()
        simulator.ResetStatistics()
        self._started = time.monotonic()

    def behind(self):
        """How far the simulation's time is behind the wall clock's since the start (s)."""
        return time.monotonic() - self._started - self._simulator.get_context().get_time()

    def describe(self):
        """``behind``, as the processes say it."""
        behind = self.behind()
        return f"{1e3 * abs(behind):.1f} ms {'behind' if behind >= 0 else 'ahead of'} real time"


def _control_run(design, handles, rows, arrivals, start, ending):
    """The ControlRun of a run: its recorder's rows, its arrivals, and how it ended (_advance)."""
    received = arrivals.received

    def column(name):
        return np.array([row[name] for row in rows], dtype=float)

    times = column("time")
    status_time = column("status_time").ravel()
    receive_time = np.array([received.get(to_utime(s), math.nan) for s in status_time], dtype=float)
    # After the status the run started on: those sent while it planned are
    # not read (LCM keeps only what fits its receive buffer meanwhile).
    first = to_utime(status_time[0]) if len(status_time) else 0
    utimes = sorted(utime for utime in received if utime > first)
    period = design.scenario.lcm.status_period
    # The driver stamps its statuses a period apart: a gap is the ones lost.
    gaps = np.round(np.diff(utimes) * 1e-6 / period)
    expected = int(np.sum(gaps)) + 1 if utimes else 0
    result = SimulationResult.from_design(
        design,
        time=times,
        ee_position=column("measurement"),
        reference=column("reference"),
        joint_positions=column("joint_positions"),
        joint_velocity_commands=column("joint_velocity_command"),
        num_steps=0,
        simulation_wall_time=float(times[-1]) if len(times) else 0.0,
    )
    return ControlRun(
        result=result,
        status_time=status_time,
        receive_time=receive_time,
        send_time=column("send_time").ravel(),
        round_trip=round_trips(column("position_sent"), column("send_time").ravel(), arrivals),
        status_arrivals=np.array(
            [[utime * 1e-6, received[utime]] for utime in utimes], dtype=float
        ).reshape(-1, 2),
        statuses_expected=expected,
        status_period=period,
        ended_by=ending.ended_by,
        start_joint_positions=start,
        cpu_share=ending.cpu_share,
        stopped_for=ending.stopped_for,
        refusal=handles.status.refusal,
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

    check_control_scenario(scenario, realtime=realtime)
    check_fault_config(scenario.faults)
    config = scenario.lcm
    lcm = DrakeLcm("memq://")
    driven = make_design(scenario)
    start = driven.initial_joint_positions
    design = make_design(planned_from(scenario, start))
    arrivals = StatusArrivals()
    n = design.kinematics.num_joints
    status = checked_status(lcm, config, num_joints=n, say=say, on_message=arrivals.add)
    driver = _driver(scenario, driven, lcm, lambda text: say(f"driver: {text}"))
    controller = _controller(design, lcm, config, start, status=status)
    diagram, (_, handles) = _process(
        lcm, lambda builder: (driver(builder=builder), controller(builder=builder))
    )
    # The driver has been up a moment when the controller starts: its first
    # status, as the controller's receiver would have it. It goes on the
    # checked bus itself, since the driver's clock, which will stamp the
    # statuses that follow, does not start until the simulation does.
    first = status_message(start, utime=to_utime(wall_clock()))
    arrivals.add(first)
    status.lcm.Publish(config.status_channel, first.encode())
    status.lcm.HandleSubscriptions(0)
    rate = 1.0 if realtime else 0.0
    run = _run_controller(diagram, handles, scenario, design, arrivals, start, rate=rate, say=say)
    return dataclasses.replace(run, realtime=realtime)


class _Ending(typing.NamedTuple):
    """How a controller's run ended (_advance)."""

    # None, or the line that says why it stopped early.
    ended_by: str | None
    # None, or why in a few words.
    stopped_for: str | None
    # Its CPU time over the wall-clock time it took (1 is one core).
    cpu_share: float


def _advance(simulator, handles, scenario, *, pace, say):
    """Advances to the scenario's duration in slices; says when and why it stopped early.

    Returns:
        An _Ending.
    """
    context = simulator.get_mutable_context()
    duration, config = scenario.simulation.duration, scenario.lcm
    cpu, wall = time.process_time(), time.monotonic()
    ended_by = stopped_for = None
    while context.get_time() < duration - 1e-9:
        status = simulator.AdvanceTo(min(context.get_time() + SLICE, duration))
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            now = context.get_time()
            if handles.watch.conflict() is not None:
                stopped_for = handles.watch.second()
                ended_by = (
                    f"control: t = {now:.3f} s: {handles.watch.conflict()}; stopped commanding"
                )
            else:
                stale = handles.remote.stale
                since = stale.last_change(stale.GetMyContextFromRoot(context))
                refused = handles.status.refusal
                stopped_for = "the status went stale"
                ended_by = (
                    f"control: no new status on {config.status_channel} for "
                    f"{now - since:.3f} s at t = {now:.3f} s "
                    f"(lcm.status_timeout {config.status_timeout:g} s); stopped commanding"
                    + (f"; {refused}" if refused else "")
                )
            say(f"{ended_by}, {pace.describe()}")
            break
    cpu_share = (time.process_time() - cpu) / max(time.monotonic() - wall, 1e-9)
    return _Ending(ended_by, stopped_for, cpu_share)


def _quantiles(values):
    values = values[np.isfinite(values)]
    if not len(values):
        return "none measured"
    return f"p50 {quantile_ms(values, 0.5):.3f} ms, p99 {quantile_ms(values, 0.99):.3f} ms"


def control_summary(run):
    """The lines ``rr-arm control`` prints of a run: its errors, latency and losses."""
    result = run.result
    metrics = result.metrics()
    trips = run.round_trip[np.isfinite(run.round_trip)]
    stopped_error = result.task.distance(result.ee_position[-1:], result.path[-1:])[0]
    outcome = f"stopped: {run.stopped_for}" if run.ended_by else result.outcome()
    lines = [
        f"control: {len(result.time)} control samples over {result.time[-1]:g} s; {outcome}",
        *metric_lines(metrics, ("rms_error_to_path", "max_error_to_path")),
        *(
            metric_lines(metrics, ("final_error",))
            if not run.ended_by
            else [f"  error to path, stopped  {1e3 * stopped_error:9.3f} mm"]
        ),
        *metric_lines(metrics, ("max_orientation_error_to_path",)),
    ]
    statuses = (
        f"  statuses: {len(run.status_arrivals)} received, {run.statuses_lost} lost of "
        f"{run.statuses_expected}" + (f"; {run.refusal}" if run.refusal else "")
    )
    if not run.realtime:
        return [*lines, statuses, "  in one process, not in real time: no latency to measure"]
    return [
        *lines,
        f"  latency, status received → first command on it: {_quantiles(run.latency)}",
        f"  round trip, command sent → first status following it received: {_quantiles(trips)}",
        statuses,
        f"  real time: {run.missed_periods} of {len(run.send_time)} commands over half a "
        f"period late; the run ended {1e3 * abs(run.lag):.1f} ms "
        f"{'behind' if run.lag > 0 else 'ahead of'} its schedule; "
        f"CPU {100 * run.cpu_share:.0f}% of one core",
    ]


def in_process_run(scenario, run):
    """The same scenario simulated in one process, for comparison with a run over LCM.

    Planned from the joints the run measured first, at the same control
    period, with the measurement delay of ``loop_delay``.
    """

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


# The faults of the fault study (``fault_study``): the YAML of each run's
# faults section, none first.
FAULT_STUDY = (
    "{}",
    "{drop: 0.05, seed: 1}",
    "{drop: 0.2, seed: 1}",
    "{latency: 0.01}",
    "{latency: 0.05}",
)


def fault_study(scenario):
    """The scenario over an in-process link with each of FAULT_STUDY's faults.

    Each run is ``run_in_process`` (no real time, so it is the same on every
    machine), compared with the fault-free run and, for a latency L each
    way, with the one-process sampled loop at ``sensor.delay`` 2L, which it
    should equal.

    Returns:
        A list of dicts, one per fault: ``faults`` (its YAML), ``max_error_to_path``,
        ``final_error`` (m), ``more_than_fault_free`` (max, final; m),
        ``statuses_lost``, ``statuses_expected`` and ``delayed_difference``
        (m, or None for drops).
    """
    from rr_arm.scenario import load_scenario

    rows, fault_free = [], None
    for faults in FAULT_STUDY:
        faulty = load_scenario(base=scenario, text=f"faults: {faults}")
        run = run_in_process(faulty, say=lambda text: None)
        metrics = run.result.metrics()
        fault_free = fault_free or metrics
        delayed = None
        if faulty.faults.latency > 0:
            sensor = dataclasses.replace(faulty.sensor, delay=2 * faulty.faults.latency)
            alone = simulate(
                dataclasses.replace(planned_from(faulty, run.start_joint_positions), sensor=sensor)
            )
            delayed = float(
                np.abs(run.result.ee_position - alone.measurements[: len(run.result.time)]).max()
            )
        rows.append(
            {
                "faults": faults,
                "max_error_to_path": metrics["max_error_to_path"],
                "final_error": metrics["final_error"],
                "more_than_fault_free": (
                    metrics["max_error_to_path"] - fault_free["max_error_to_path"],
                    metrics["final_error"] - fault_free["final_error"],
                ),
                "statuses_lost": run.statuses_lost,
                "statuses_expected": run.statuses_expected,
                "delayed_difference": delayed,
            }
        )
    return rows


def run_driver(scenario, *, lcm=None, say=print, duration=None):
    """Runs the scenario's simulated arm as the driver on ``lcm``, in real time.

    Until ``duration`` (s; None: until interrupted). Returns a DriverRun.
    """

    check_link_periods(scenario)
    check_fault_config(scenario.faults)
    design = make_design(scenario)
    lcm = lcm if lcm is not None else make_lcm(scenario.lcm)
    paced = []  # the RealTime, once the simulator starts: its lines say how late they come

    def say_when(text):
        say(f"driver: {text}" + (f", {paced[0].describe()}" if paced else ""))

    diagram, driver = _process(
        lcm, _driver(scenario, design, lcm, say_when), name="rr_arm_lcm_driver"
    )
    say(describe(design, scenario.lcm, scenario.faults))
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    paced.append(RealTime(simulator))
    end = math.inf if duration is None else duration
    cpu, wall = time.process_time(), time.monotonic()
    while context.get_time() < end - 1e-9:
        simulator.AdvanceTo(min(context.get_time() + SLICE, end))
    wall = time.monotonic() - wall
    hold = driver.remote.hold
    return DriverRun(
        holds=hold.holds(hold.GetMyContextFromRoot(context)),
        cpu_share=(time.process_time() - cpu) / max(wall, 1e-9),
        lag=paced[0].behind(),
        refusal=driver.commands.refusal,
    )


@dataclasses.dataclass
class DriverRun:
    """What a driver's run ended with.

    Attributes:
        holds: how many times it held the arm for want of commands.
        cpu_share: its CPU time over the run's wall-clock time (1 is one core).
        lag: how far behind the wall clock its simulation ended (s).
        refusal: what its command channel's check refused
            (CheckedChannel.refusal), or None.
    """

    holds: int
    cpu_share: float
    lag: float
    refusal: str | None = None
