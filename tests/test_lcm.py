"""The controller and the arm's driver over LCM: one contract, Drake's messages, faults on purpose.

In one process, on an in-process memq:// bus (rr_arm.lcm_runs.run_in_process),
the loop is checked against the sampled loop simulated in one diagram, and the
driver's parts (FaultyLink, CommandHold) against what they are meant to do.
Across two processes, `rr-arm driver` and `rr-arm control` run inside a private
network namespace made for the test (unshare -n, loopback up, multicast routed
on it), so no packet leaves it, and a PID namespace, so no process outlives
it (tests/lcm_session.py runs them); where namespaces are not allowed, those
tests say so.
"""

import csv
import dataclasses
import json
import math
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import PROPERTY
from hypothesis import given
from hypothesis import strategies as st

from rr_arm import load_scenario, make_design, simulate
from rr_arm.cli import main
from rr_arm.design import make_arm_kinematics
from rr_arm.driver import CommandHold, FaultConfig, FaultyLink
from rr_arm.lcm_runs import loop_delay, planned_from, run_in_process
from rr_arm.link import POLL_PERIOD, STAMP_TOLERANCE, OneSender

SESSION = Path(__file__).with_name("lcm_session.py")
NAMESPACE_SETUP = (
    "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"
)
# A whole two-process session, from start to its last process killed (s): a
# few seconds of real time, and the starts, which a loaded machine makes slow.
SESSION_TIMEOUT = 300


def _namespace_refusal():
    """Why a private network namespace cannot be made here, or None when it can."""
    try:
        made = subprocess.run(
            ["unshare", "-n", "-p", "--fork", "sh", "-c", NAMESPACE_SETUP],
            capture_output=True,
            timeout=10,
        )
    except (OSError, subprocess.TimeoutExpired) as e:
        return str(e)
    return None if made.returncode == 0 else made.stderr.decode(errors="replace").strip()


NAMESPACE_REFUSAL = _namespace_refusal()
needs_namespace = pytest.mark.skipif(
    NAMESPACE_REFUSAL is not None,
    reason=f"no private network namespace here ({NAMESPACE_REFUSAL}); the in-process "
    "memq:// tests of this file check the loop instead",
)


def _session(case, folder):
    """Runs one case of tests/lcm_session.py in a fresh network namespace; its JSON."""
    process = subprocess.Popen(
        # Its own PID namespace too: when the session ends, however it ends,
        # the kernel ends every process in it.
        ["unshare", "-n", "-p", "--fork", "--kill-child", "sh", "-c"]
        + [f'{NAMESPACE_SETUP} && exec "$0" "$@"']
        + [sys.executable, str(SESSION), case, str(folder)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        cwd=Path(__file__).parents[1],
    )
    try:
        out, err = process.communicate(timeout=SESSION_TIMEOUT)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 0, err.decode()
    return json.loads(out.decode().strip().splitlines()[-1])


# How long after a process writes a line the session may notice it (s): it
# looks every 10 ms, when a loaded machine lets it.
NOTICE = 0.5


def _behind(line):
    """How far behind real time a process says it ran when it said ``line`` (s; ≥ 0)."""
    match = re.search(r"([\d.]+) ms (behind|ahead of) real time", line)
    assert match, line
    return float(match.group(1)) * 1e-3 if match.group(2) == "behind" else 0.0


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _scenario(text=""):
    return load_scenario(
        name="report_over_lcm",
        text=f"trajectory: {{duration: 2.0}}\nsimulation: {{duration: 3.0}}\n{text}",
    )


def _kinematics():
    """The report's 2R, whose joint limits are ±2π and ±π."""
    return make_arm_kinematics(load_scenario(name="report_over_lcm").arm)


# In one process: the loop over a bus, and the driver's parts.


def test_over_a_bus_without_latency_the_loop_is_the_sampled_loop():
    scenario = _scenario()
    run = run_in_process(scenario, say=lambda text: None)
    alone = simulate(scenario)
    result = run.result
    np.testing.assert_allclose(result.time, np.arange(len(result.time)) * 0.01, atol=1e-9)
    # The measured tool at each sample is the tool the one-diagram loop has then.
    tool = np.array([np.interp(result.time, alone.time, c) for c in alone.ee_position.T]).T
    assert np.abs(result.ee_position - tool).max() < 1e-9
    commands = np.array(
        [np.interp(result.time, alone.time, c) for c in alone.joint_velocity_commands.T]
    ).T
    assert np.abs(result.joint_velocity_commands - commands).max() < 1e-9
    assert run.statuses_lost == 0
    assert run.ended_by is None
    assert loop_delay(run, 0.01) == 0.0


def test_a_latency_each_way_is_a_measurement_delay_of_both():
    # 20 ms on the commands and 20 ms on the statuses: the controller measures
    # each command's effect 40 ms later than without them, exactly as the
    # one-diagram loop does with sensor.delay = 0.04 s (and no other delay).
    scenario = _scenario("faults: {latency: 0.02}")
    run = run_in_process(scenario, say=lambda text: None)
    seen = run.result.ee_position
    for delay, close in ((0.03, False), (0.04, True), (0.05, False)):
        alone = simulate(
            dataclasses.replace(scenario, sensor=dataclasses.replace(scenario.sensor, delay=delay))
        )
        assert (np.abs(seen - alone.measurements[: len(seen)]).max() < 1e-9) == close, delay


def test_dropped_statuses_are_counted_as_lost():
    scenario = _scenario("faults: {drop: 0.2, seed: 4}")
    run = run_in_process(scenario, say=lambda text: None)
    expected = run.statuses_expected
    assert expected == 600
    # Each status dropped independently with probability 0.2: binomial.
    assert abs(run.statuses_lost - 0.2 * expected) < 4 * math.sqrt(expected * 0.2 * 0.8)
    assert run.ended_by is None


def test_a_frozen_status_stops_the_controller_within_its_timeout():
    scenario = _scenario("faults: {freeze_at: 1.0, freeze_duration: 5.0}")
    run = run_in_process(scenario, say=lambda text: None)
    assert run.ended_by is not None and "no new status on IIWA_STATUS" in run.ended_by
    stopped, timeout = run.result.time[-1], scenario.lcm.status_timeout
    # The last status before the freeze was made at 1.0 s at the latest.
    assert 1.0 + timeout - 0.01 <= stopped <= 1.0 + timeout + 0.01 + POLL_PERIOD


def _link_run(faults, stamps, *, period=0.001, freezes=False):
    """Feeds stamped messages (one per period) through a FaultyLink; what came out, and when."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    builder = DiagramBuilder()
    times = np.arange(len(stamps)) * period
    source = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, np.vstack([stamps, stamps])))
    )
    link = builder.AddSystem(
        FaultyLink(size=2, period=period, faults=faults, seed=faults.seed, freezes=freezes)
    )
    builder.Connect(source.get_output_port(), link.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = link.GetMyContextFromRoot(simulator.get_context())
    out = []
    simulator.Initialize()
    for t in times[1:]:
        simulator.AdvanceTo(t + period / 2)
        out.append((t, link.get_output_port().Eval(context)[0]))
    return np.array(out), link.counts(context)


def test_a_faulty_link_drops_its_fraction_and_delays_by_its_latency():
    stamps = np.arange(1.0, 4001.0)
    faults = FaultConfig(drop=0.2, seed=3)
    out, (taken, dropped) = _link_run(faults, stamps)
    # Each message independently: a binomial count within 4 standard deviations.
    assert abs(dropped - 0.2 * taken) < 4 * math.sqrt(taken * 0.2 * 0.8)
    delivered = set(out[:, 1])
    assert len(delivered) == taken - dropped + 1 or len(delivered) == taken - dropped
    # The same seed drops the same messages.
    again, counts = _link_run(faults, stamps)
    np.testing.assert_array_equal(out, again)
    assert counts == (taken, dropped)

    # A latency of 10 ms: each message comes out 10 ms after it went in.
    late, _ = _link_run(FaultConfig(latency=0.01), np.arange(1.0, 201.0))
    went_in = {stamp: 0.001 * (stamp - 1) for stamp in np.arange(1.0, 201.0)}
    for t, stamp in late[late[:, 1] > 1.0]:
        assert t - went_in[stamp] == pytest.approx(0.01, abs=1.5e-3)

    # Frozen from 0.05 s for 0.03 s: nothing new comes out then.
    frozen, _ = _link_run(
        FaultConfig(freeze_at=0.05, freeze_duration=0.03), np.arange(1.0, 201.0), freezes=True
    )
    during = frozen[(frozen[:, 0] >= 0.05) & (frozen[:, 0] < 0.08), 1]
    assert len(set(during)) == 1
    plain, _ = _link_run(FaultConfig(), np.arange(1.0, 201.0))
    assert frozen[-1, 1] == plain[-1, 1]
    np.testing.assert_array_equal(frozen[frozen[:, 0] < 0.05], plain[plain[:, 0] < 0.05])


def test_the_driver_holds_the_arm_when_commands_stop():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    # Commands every 10 ms, the last at 0.29 s, the joint moving at 1 rad/s; then none.
    times = np.arange(0.0, 0.301, 0.01)
    stamps = 1.0 + times
    positions = times
    said = []
    builder = DiagramBuilder()
    stamp = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, stamps[None, :]))
    )
    command = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, positions[None, :]))
    )
    hold = builder.AddSystem(
        CommandHold(num_joints=1, timeout=0.1, initial_positions=[-1.0], say=said.append)
    )
    builder.Connect(stamp.get_output_port(), hold.GetInputPort("stamp"))
    builder.Connect(command.get_output_port(), hold.GetInputPort("position_commanded"))
    # The ideal servo: the arm is at the target.
    builder.Connect(hold.get_output_port(), hold.get_position_measured_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = hold.GetMyContextFromRoot(simulator.get_context())
    simulator.Initialize()
    # Held at its start until the first command.
    assert hold.get_output_port().Eval(context)[0] == -1.0
    simulator.AdvanceTo(0.2)
    assert not hold.is_held(context)
    assert hold.get_output_port().Eval(context)[0] == pytest.approx(0.2)
    simulator.AdvanceTo(0.29 + 0.1 - POLL_PERIOD)
    assert not hold.is_held(context)
    simulator.AdvanceTo(0.29 + 0.1 + POLL_PERIOD + 1e-9)
    assert hold.is_held(context)
    assert "holding the arm" in said[-1]
    held = hold.get_output_port().Eval(context)[0]
    simulator.AdvanceTo(1.0)
    assert hold.get_output_port().Eval(context)[0] == held == pytest.approx(0.29)


def test_a_status_for_another_arm_is_refused_not_handed_to_drake():
    # Drake's IiwaStatusReceiver aborts the process on a status for another
    # number of joints; behind its CheckedChannel it never sees one.
    from pydrake.lcm import DrakeLcm
    from pydrake.manipulation import IiwaStatusReceiver
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.lcm import LcmInterfaceSystem

    from rr_arm.lcm_link import LcmConfig, PythonLcmInterface, checked_status, status_message

    lcm, config = DrakeLcm("memq://"), LcmConfig()
    said = []
    status = checked_status(lcm, config, num_joints=2, say=said.append)
    builder = DiagramBuilder()
    builder.AddSystem(PythonLcmInterface(lcm))
    builder.AddSystem(LcmInterfaceSystem(status.lcm))
    subscriber = builder.AddSystem(status.subscriber())
    receiver = builder.AddSystem(IiwaStatusReceiver(2))
    builder.Connect(subscriber.get_output_port(), receiver.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = receiver.GetMyContextFromRoot(simulator.get_context())
    simulator.Initialize()
    lcm.Publish(config.status_channel, status_message([0.1, 0.2], utime=5).encode())
    simulator.AdvanceTo(0.01)
    lcm.Publish(config.status_channel, status_message([0.3, 0.4, 0.5], utime=6).encode())
    lcm.Publish(config.status_channel, b"not a status")
    simulator.AdvanceTo(0.02)
    np.testing.assert_array_equal(
        receiver.get_position_measured_output_port().Eval(context), [0.1, 0.2]
    )
    assert status.refused == 2 and said == [
        status.refusal.replace("2 message(s)", "1 message(s)").replace(
            "a message that is not an lcmt_iiwa_status", "a message for 3 joints; the arm has 2"
        )
    ]
    assert status.refusal == (
        "IIWA_STATUS: refused 2 message(s), the last a message that is not an lcmt_iiwa_status"
    )


def _header(num_joints, size, *, kind="status"):
    """The bytes of a message that an lcmt_iiwa_* header starts, padded to ``size``."""
    from drake import lcmt_iiwa_command, lcmt_iiwa_status

    message_type = lcmt_iiwa_status if kind == "status" else lcmt_iiwa_command
    head = message_type._get_packed_fingerprint() + struct.pack(">qi", 9, num_joints)
    return head + bytes(size - len(head))


def _with(message, **fields):
    for name, value in fields.items():
        setattr(message, name, value)
    return message.encode()


def _bad_messages():
    from rr_arm.lcm_link import command_message, status_message

    nan, inf = math.nan, math.inf
    return [
        (
            "status",
            status_message([nan, 0.2], utime=9).encode(),
            "a message whose joint_position_measured is not finite",
        ),
        (
            "status",
            _with(status_message([0.1, 0.2], utime=9), joint_velocity_estimated=[inf, 0.0]),
            "a message whose joint_velocity_estimated is not finite",
        ),
        ("status", _header(10**6, 60_000), "a message for 1000000 joints; the arm has 2"),
        ("status", _header(2, 60_000), "a message of 60000 bytes; one for 2 joints has 132"),
        ("status", os.urandom(60_000), "a message that is not an lcmt_iiwa_status"),
        (
            "command",
            command_message([nan, 0.0], utime=9).encode(),
            "a message whose joint_position is not finite",
        ),
        (
            "command",
            command_message([0.0, -inf], utime=9).encode(),
            "a message whose joint_position is not finite",
        ),
        (
            "command",
            command_message([0.0, 4.0], utime=9).encode(),
            r"a command of joint_position\[1\] = 4, outside its limits \[-3.14159, 3.14159\]",
        ),
        (
            "command",
            _header(10**6, 60_000, kind="command"),
            "a message for 1000000 joints; the arm has 2",
        ),
    ]


@pytest.mark.parametrize(("kind", "data", "match"), _bad_messages())
def test_a_message_that_does_not_fit_the_arm_never_reaches_drake(kind, data, match):
    # Drake's receivers abort on another joint count, and the dynamic arm on
    # a command that is not finite: the relay refuses them, each in one
    # line, and checks the length before it decodes anything.
    from pydrake.lcm import DrakeLcm

    from rr_arm.lcm_link import (
        LcmConfig,
        checked_commands,
        checked_status,
        command_message,
        status_message,
    )

    lcm, config, said, passed = DrakeLcm("memq://"), LcmConfig(), [], []
    arm = _kinematics()
    if kind == "status":
        channel = checked_status(lcm, config, num_joints=2, say=said.append)
        good = status_message([0.1, 0.2], utime=5).encode()
    else:
        channel = checked_commands(
            lcm,
            config,
            num_joints=2,
            control_period=0.01,
            limits=(arm.lower_limits, arm.upper_limits),
            say=said.append,
        )
        good = command_message([0.1, 0.2], utime=5).encode()
    channel.lcm.Subscribe(channel.channel, passed.append)
    for message in (good, data):
        lcm.Publish(channel.channel, message)
        lcm.HandleSubscriptions(0)
        channel.lcm.HandleSubscriptions(0)
    assert passed == [good]
    assert channel.refused == 1 and said == [channel.refusal]
    assert re.search(f"^IIWA_{kind.upper()}: refused 1 message\\(s\\), the last {match}", said[0])


@pytest.mark.parametrize("plant", ["kinematic", "dynamic"])
def test_a_driver_holds_its_arm_against_commands_that_are_not_finite(plant):
    # A rogue publisher of NaN commands, 200 Hz for 0.5 s: the arm stays
    # where it started, every status is finite, and the driver says so once.
    from drake import lcmt_iiwa_status
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from rr_arm.driver import AddArmDriver
    from rr_arm.lcm_link import PythonLcmInterface, command_message

    scenario = _scenario(f"plant: {plant}\nlcm: {{url: 'memq://'}}")
    design = make_design(scenario)
    lcm, said, statuses = DrakeLcm("memq://"), [], []
    lcm.Subscribe("IIWA_STATUS", lambda data: statuses.append(lcmt_iiwa_status.decode(data)))
    builder = DiagramBuilder()
    builder.AddSystem(PythonLcmInterface(lcm))
    driver = AddArmDriver(
        builder=builder,
        design=design,
        lcm=lcm,
        lcm_config=scenario.lcm,
        faults=scenario.faults,
        say=said.append,
    )
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    for k in range(1, 101):
        lcm.Publish("IIWA_COMMAND", command_message([math.nan] * 2, utime=k * 5000).encode())
        simulator.AdvanceTo(0.005 * k)
    simulator.AdvanceTo(0.6)
    assert driver.commands.refused == 100
    assert said == [
        "IIWA_COMMAND: refused 1 message(s), the last a message whose joint_position is not finite"
    ]
    measured = np.array([status.joint_position_measured for status in statuses])
    assert len(measured) >= 115 and np.isfinite(measured).all()
    for status in statuses:
        fields = (status.joint_velocity_estimated, status.joint_torque_commanded)
        assert np.isfinite(fields).all()
    assert np.abs(measured - design.initial_joint_positions).max() < 1e-6


@pytest.mark.parametrize(
    ("first", "match"),
    [
        ("nan", "is a message whose joint_position_measured is not finite"),
        ("far", "has joint1 at 1e+06, outside its limits [-6.28319, 6.28319]: is the driver"),
        ("huge", "is a message for 1000000 joints; the arm has 2"),
    ],
)
def test_a_first_status_that_does_not_fit_is_the_link_s_not_the_scenario_s(
    first, match, monkeypatch, capsys
):
    from pydrake.lcm import DrakeLcm

    from rr_arm.lcm_link import status_message

    data = {
        "nan": status_message([math.nan, 0.1], utime=9).encode(),
        "far": status_message([1e6, 0.1], utime=9).encode(),
        "huge": _header(10**6, 60_000),
    }[first]
    lcm = DrakeLcm("memq://")
    monkeypatch.setattr("rr_arm.lcm_runs.make_lcm", lambda config: lcm)
    with _Rogue(lcm, "IIWA_STATUS", data):
        code = main(["control", "--scenario-name", "report_over_lcm"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith(
        "rr-arm: error: lcm.status_channel: the driver's first status on IIWA_STATUS "
    )
    assert match in err


class _Rogue:
    """A publisher in a thread: ``data`` on ``channel`` at 200 Hz, while in its ``with``."""

    def __init__(self, lcm, channel, data):
        self._lcm, self._channel, self._data = lcm, channel, data
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self._stop.wait(0.005):
            self._lcm.Publish(self._channel, self._data)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def _strtol(text):
    """C's strtol(text, NULL, 0), as LCM reads a URL's port and TTL: 0x hex, 0 octal."""
    if text.lower().startswith("0x"):
        return int(text, 16)
    if text.startswith("0") and len(text) > 1:
        return int(re.match("[0-7]*", text[1:]).group() or "0", 8)
    return int(text)


# The parts of a group, a port or a TTL as someone might write them:
# decimal, octal with a leading 0, hex with 0x.
_NUMBER = st.one_of(
    st.integers(0, 300).map(str),
    st.integers(0, 0o777).map(lambda v: f"0{v:o}"),
    st.integers(0, 0xFF).map(lambda v: f"0x{v:x}"),
)


@PROPERTY
@given(
    parts=st.lists(_NUMBER, min_size=1, max_size=5),
    port=st.one_of(_NUMBER, st.integers(1, 65535).map(str)),
    ttl=st.one_of(st.none(), _NUMBER),
    first=st.sampled_from(["224", "239", "0340", "0xe0", "0224", "240"]),
)
def test_every_url_accepted_is_read_by_lcm_as_a_multicast_group_on_the_machine(
    parts, port, ttl, first
):
    # LCM reads the group with inet_aton and the port and the TTL with
    # strtol: a URL passes the check only if LCM reads what it says.
    import ipaddress

    from rr_arm.errors import RrArmError
    from rr_arm.lcm_link import LcmConfig, check_lcm_config

    group = ".".join([first, *parts[:3]])
    url = f"udpm://{group}:{port}" + ("" if ttl is None else f"?ttl={ttl}")
    try:
        check_lcm_config(LcmConfig(url=url))
    except RrArmError:
        return
    read = ipaddress.IPv4Address(socket.inet_aton(group))
    assert read in ipaddress.IPv4Network("224.0.0.0/4") and str(read) == group
    assert _strtol(port) == int(port) and (ttl is None or _strtol(ttl) == int(ttl) <= 255)


def test_the_url_check_refuses_a_group_lcm_reads_as_unicast(capsys):
    # inet_aton reads 0224.255.76.67 as 148.255.76.67, a public unicast address.
    assert socket.inet_aton("0224.255.76.67") == bytes([148, 255, 76, 67])
    assert main(["driver", "--scenario-text", "lcm: {url: 'udpm://0224.255.76.67:7667'}"]) == 2
    assert "lcm.url: must be null" in capsys.readouterr().err


def test_control_refuses_a_duration_past_the_paced_bound_before_it_waits(capsys):
    text = "simulation: {duration: 9000}\nlcm: {url: 'memq://', startup_timeout: 30}"
    started = time.monotonic()
    assert main(["control", "--scenario-name", "report_over_lcm", "--scenario-text", text]) == 2
    assert time.monotonic() - started < 10
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "simulation.duration: the controller runs in real time over LCM, so 9000 s" in err
    assert "at most 600 s are allowed" in err


def _sender(period=0.005):
    return OneSender(
        channel="IIWA_STATUS",
        sender="driver",
        message="status",
        period=period,
        period_name="lcm.status_period",
        quiet=0.2,
    )


def test_one_sender_keeps_whole_periods_and_tells_a_second_at_any_phase():
    one = _sender()
    # Stamps a period apart, some lost, each repeated (a status republished),
    # and jitter within the tolerance.
    stamps = [0, 5000, 5000, 15000, 40000, 45000 + int(4000 * STAMP_TOLERANCE)]
    assert all(one.hear(1_000_000 + stamp, now=0.0) for stamp in stamps)
    assert one.conflict is None
    for phase in (1, 100, 2000, 4999):
        two = _sender()
        heard = [
            two.hear(stamp, now=0.0) for k in range(3) for stamp in (k * 5000, k * 5000 + phase)
        ]
        assert not all(heard), phase
        assert two.conflict.startswith(
            "another driver is on IIWA_STATUS (or its period is not lcm.status_period, 5 ms): "
            f"a status stamped {min(phase, 5000 - phase) / 1e3:.3f} ms after the newest"
        )
    back = _sender()
    assert back.hear(10_000, now=0.0) and not back.hear(7_000, now=0.001)
    assert (
        back.conflict
        == "another driver is on IIWA_STATUS: a status stamped 3.000 ms before the newest"
    )
    # Its messages are refused while they come; once the channel has been
    # quiet for its timeout, a sender starts afresh.
    assert not back.hear(15_000, now=0.1)
    assert back.hear(123_456, now=0.35) and back.conflict is None
    # So does a stamp more than the timeout after the newest (a status frozen,
    # or one held by a latency fault before the first delivery), and a second
    # sender still goes back then.
    assert back.hear(10_000_000, now=0.36) and back.hear(10_005_000, now=0.37)
    assert not back.hear(123_456 + 5000, now=0.38)
    # A sender whose period is not known tells only a stamp going back.
    unknown = _sender(period=None)
    assert unknown.hear(1000, now=0.0) and unknown.hear(3500, now=0.0)
    assert not unknown.hear(2000, now=0.0)


def _set_clock(simulator, diagram, name, anchor):
    """Sets the WallClock ``name`` of an initialized simulator to read ``anchor`` at t = 0."""
    clock = diagram.GetSubsystemByName(name)
    context = clock.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    context.get_mutable_discrete_state(0).set_value([anchor])


def _lockstep(scenario, *, drivers, controllers, until, phase):
    """Drivers and controllers in diagrams of their own on one memq:// bus, stepped together.

    Each side's clock is set ``phase`` (s) after the one before, so that two
    senders of a channel differ by that. Returns (what each driver said, the
    driver handles, the controllers' handles and the simulator statuses at
    which they stopped, or None).
    """
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from rr_arm.driver import AddArmDriver
    from rr_arm.lcm_controller import AddLcmController
    from rr_arm.lcm_link import PythonLcmInterface

    lcm = DrakeLcm("memq://")
    driven = make_design(scenario)
    start = driven.initial_joint_positions
    design = make_design(planned_from(scenario, start))
    sides, said = [], []
    for k in range(drivers + controllers):
        builder = DiagramBuilder()
        builder.AddSystem(PythonLcmInterface(lcm))
        if k < drivers:
            handles = AddArmDriver(
                builder=builder,
                design=driven,
                lcm=lcm,
                lcm_config=scenario.lcm,
                faults=scenario.faults,
                say=said.append,
            )
            clock = "status_clock"
        else:
            handles = AddLcmController(
                builder=builder,
                design=design,
                lcm=lcm,
                lcm_config=scenario.lcm,
                initial_joint_positions=start,
            )
            clock = "command_clock"
        diagram = builder.Build()
        simulator = Simulator(diagram)
        simulator.Initialize()
        _set_clock(simulator, diagram, clock, 1e6 + k * phase)
        sides.append([simulator, handles, None])
    for t in np.arange(1, round(until / POLL_PERIOD) + 1) * POLL_PERIOD:
        for side in sides:
            if side[2] is None:
                status = side[0].AdvanceTo(t)
                if status.reason() == status.ReturnReason.kReachedTerminationCondition:
                    side[2] = t
    return said, [side[1] for side in sides[:drivers]], [(s[1], s[2]) for s in sides[drivers:]]


def test_a_second_driver_on_the_status_channel_stops_the_controller_at_once():
    # Two drivers, their clocks 2.1 ms apart: the controller hears two
    # streams of statuses and stops within a few status periods.
    scenario = _scenario()
    _, _, [(controller, stopped)] = _lockstep(
        scenario, drivers=2, controllers=1, until=0.5, phase=0.0021
    )
    assert stopped is not None and stopped < 0.05
    assert controller.watch.second() == "another driver is on IIWA_STATUS"
    assert "a status stamped 2.100 ms after the newest" in controller.watch.conflict()


def test_a_second_controller_holds_the_arm_and_stops_both_controllers():
    scenario = _scenario()
    said, [driver], controllers = _lockstep(
        scenario, drivers=1, controllers=2, until=0.5, phase=0.0037
    )
    conflicts = [line for line in said if "another controller is on IIWA_COMMAND" in line]
    assert len(conflicts) == 1 and "holding the arm and refusing commands" in conflicts[0]
    assert driver.commands.conflict is not None
    for controller, stopped in controllers:
        assert stopped is not None and stopped < 0.05
        assert controller.watch.second() == "another controller is on IIWA_COMMAND"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("lcm: {status_period: 0.0}", r"lcm.status_period: must lie in \[0.001, 1\] s"),
        ("lcm: {command_timeout: -1}", r"lcm.command_timeout: must lie in \(0, 60\] s"),
        ("lcm: {url: 'tcp://x'}", "lcm.url: must be null, memq:// or udpm://GROUP:PORT"),
        ("lcm: {url: 'udpm://239.255.76.67:99999?ttl=0'}", "PORT in \\[1, 65535\\]"),
        ("lcm: {url: 'udpm://8.8.8.8:7667?ttl=0'}", "GROUP a multicast address"),
        ("lcm: {url: 'udpm://239.255.76.67:7667?ttl=0&ttl=5'}", "lcm.url: must be null"),
        ("lcm: {url: 'udpm://0224.255.76.67:7667?ttl=0'}", "without leading zeros"),
        ("lcm: {url: 'udpm://0xe0.0.0.1:7667?ttl=0'}", "in four decimal parts"),
        ("lcm: {url: 'udpm://224.1:7667?ttl=0'}", "in four decimal parts"),
        ("lcm: {url: 'udpm://239.255.76.67:07667?ttl=0'}", "without leading zeros"),
        ("lcm: {url: 'udpm://239.255.76.67:7667?ttl=01'}", "without leading zeros"),
        ("lcm: {status_channel: 'a b'}", "lcm.status_channel: must be 1 to 63 letters"),
        ("lcm: {startup_timeout: 0}", r"lcm.startup_timeout: must lie in \(0, 60\] s"),
        ("lcm: {command_channel: IIWA_STATUS}", "lcm.command_channel: must differ"),
        ("faults: {drop: 1.0}", r"faults.drop: must lie in \[0, 1\)"),
        ("faults: {jitter: 11}", r"faults.jitter: must lie in \[0, 10\] s"),
        ("faults: {seed: -1}", "faults.seed: must be an integer"),
        ("lcm: {status_timeout: 0.005}", "lcm.status_timeout: must exceed lcm.status_period"),
        (
            "controller: {control_period: 0.1}\nlcm: {command_timeout: 0.05}",
            r"lcm.command_timeout: must exceed controller.control_period \(0.1 s\)",
        ),
    ],
)
def test_a_bad_link_is_one_line_naming_the_field(text, match, capsys):
    assert main(["driver", "--scenario-text", text, "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert re.search(match, err), err


def test_the_first_status_is_waited_for_past_messages_that_are_not_statuses():
    from pydrake.lcm import DrakeLcm

    from rr_arm.lcm_link import LcmConfig, status_message, wait_for_status

    lcm, config = DrakeLcm("memq://"), LcmConfig(startup_timeout=5.0)
    got = []
    waiting = threading.Thread(
        target=lambda: got.append(wait_for_status(lcm, config, kinematics=_kinematics())),
        daemon=True,
    )
    waiting.start()
    time.sleep(0.3)  # it is waiting
    lcm.Publish(config.status_channel, b"\x00garbage" * 3)
    lcm.Publish(config.status_channel, status_message([0.1, 0.2], utime=7).encode())
    waiting.join(timeout=5.0)
    np.testing.assert_array_equal(got[0], [0.1, 0.2])


def test_control_needs_a_control_period_and_a_driver(capsys):
    assert main(["control", "--scenario-text", "lcm: {url: 'memq://'}"]) == 2
    assert "controller.control_period: must be set" in capsys.readouterr().err
    text = "controller: {control_period: 0.01}\nlcm: {url: 'memq://', startup_timeout: 0.1}"
    assert main(["control", "--scenario-text", text]) == 3
    err = capsys.readouterr().err
    assert "no status on IIWA_STATUS at memq:// within lcm.startup_timeout = 0.1 s" in err
    assert len(err.strip().splitlines()) == 1


# Two processes, in a private network namespace.


@needs_namespace
def test_two_processes_track_the_report_as_one_does(tmp_path):
    outcome = _session("report", tmp_path)
    assert outcome == {"control_exit": 0, "driver_exit": 130}
    rows = _rows(tmp_path / "run.csv")
    header = list(rows[0])
    assert header[:11] == "time,x,y,x_ref,y_ref,x_path,y_path,theta1,theta2,u1,u2".split(",")
    assert header[11:] == ["status_time", "receive_time", "send_time"]
    column = {name: np.array([float(r[name]) for r in rows]) for name in header}
    t, period = column["time"], 0.01
    tool = np.column_stack([column["x"], column["y"]])
    measured = np.column_stack([column["theta1"], column["theta2"]])
    u = np.column_stack([column["u1"], column["u2"]])
    scenario = load_scenario(name="report_over_lcm")
    planned = planned_from(scenario, measured[0])
    # Every command is the law at what the controller measured then, however
    # late that measurement was: the law did its part.
    law = make_design(planned).law.sampled()
    np.testing.assert_allclose(u, law.command(t, tool), atol=1e-9)
    # The arm (an ideal position servo) is where a command put it: the
    # integral of the commands sent before the sample, or, where its status
    # came late, of fewer of them.
    commanded = measured[0] + period * np.vstack([np.zeros(2), np.cumsum(u, axis=0)])
    followed = [
        min(range(n + 1), key=lambda m: np.abs(commanded[m] - measured[n]).max())
        for n in range(len(t))
    ]
    for n, m in enumerate(followed):
        assert np.abs(commanded[m] - measured[n]).max() < 1e-9, n
    # Until a status comes late, the loop over LCM is the sampled loop in one
    # process, sample for sample; a loaded machine now and then delivers one
    # late (the arm measured a command or more behind), after which the runs
    # differ by what the law makes of it, and the goal makes them agree again.
    late = [n for n, m in enumerate(followed) if m < n]
    alone = simulate(planned)
    expected = np.array([np.interp(t, alone.time, c) for c in alone.ee_position.T]).T
    apart = np.linalg.norm(tool - expected, axis=1)
    assert apart[: late[0] if late else None].max() < 1e-9
    assert apart[-1] < 1e-4
    for row in rows:
        # Received before its command went out (one clock); made before it was
        # received (the driver's clock never leads the wall's by more than a step).
        assert float(row["receive_time"]) <= float(row["send_time"])
        assert float(row["status_time"]) <= float(row["receive_time"]) + 1e-3
    log = (tmp_path / "control.log").read_text()
    assert "statuses:" in log and "round trip" in log
    lcm = pytest.importorskip("lcm")
    channels = {event.channel for event in lcm.EventLog(str(tmp_path / "run.lcmlog"), "r")}
    assert channels == {"IIWA_STATUS", "IIWA_COMMAND"}
    assert (tmp_path / "run.png").stat().st_size > 10_000


@needs_namespace
def test_a_killed_driver_stops_the_controller_within_its_timeout(tmp_path):
    outcome = _session("driver_killed", tmp_path)
    assert outcome["driver_exit"] == 143
    assert outcome["control_exit"] == 3
    log = (tmp_path / "control.log").read_text()
    line = [line for line in log.splitlines() if "stopped commanding," in line][-1]
    stale = float(line.split("for ")[1].split(" s")[0])
    # The status timeout plus one control period (the watchdog looks every millisecond).
    timeout = load_scenario(name="report_over_lcm").lcm.status_timeout
    assert timeout <= stale <= timeout + 0.01
    # On the wall: that, plus how far behind real time the controller ran then
    # (a loaded machine delays it) and the time to notice its line.
    assert outcome["control_stopped_after"] < timeout + 0.01 + _behind(line) + NOTICE


@needs_namespace
def test_a_killed_controller_leaves_the_arm_held_and_a_restart_reaches_the_goal(tmp_path):
    outcome = _session("controller_killed", tmp_path)
    assert outcome["control_exit"] == 143
    driver = (tmp_path / "driver.log").read_text()
    line = [line for line in driver.splitlines() if "holding the arm" in line][-1]
    quiet = float(line.split("no command for ")[1].split(" s")[0])
    # The command timeout plus one status period, from the last command.
    timeout = load_scenario(name="report_over_lcm").lcm.command_timeout
    assert timeout <= quiet <= timeout + 0.005
    assert outcome["held_after_kill"] < timeout + 0.005 + _behind(line) + NOTICE
    assert outcome["statuses_after_hold"] > 50 and outcome["motion_after_hold"] == 0.0
    # The restarted controller plans from the held pose, not home, and gets there.
    restart = (tmp_path / "restart.log").read_text()
    assert outcome["restart_exit"] == 0
    assert "planned from the measured joints [0.1, 0.1]" not in restart
    rows = _rows(tmp_path / "restart.csv")
    start = [float(rows[0]["theta1"]), float(rows[0]["theta2"])]
    final = np.array([float(rows[-1]["x"]), float(rows[-1]["y"])])
    # Where the same law, planned from the same pose, takes the arm in one
    # process (a status now and then a period late moves it by micrometres).
    scenario = load_scenario(
        name="report_over_lcm", text="trajectory: {duration: 2.0}\nsimulation: {duration: 5.0}"
    )
    alone = simulate(planned_from(scenario, start))
    np.testing.assert_allclose(final, alone.ee_position[-1], atol=1e-4)
    assert np.linalg.norm(final - [-0.5, 0.6]) < 1e-3
    # Ctrl-C ends the driver as it ends every command.
    assert outcome["driver_exit"] == 130


@needs_namespace
def test_a_controller_plans_from_an_arm_away_from_home(tmp_path):
    outcome = _session("away_from_home", tmp_path)
    assert outcome == {"control_exit": 0, "driver_exit": 130}
    log = (tmp_path / "control.log").read_text()
    assert "planned from the measured joints [0.4, 0.3]" in log
    rows = _rows(tmp_path / "run.csv")
    assert float(rows[0]["theta1"]) == pytest.approx(0.4)
    final = np.array([float(rows[-1]["x"]), float(rows[-1]["y"])])
    assert np.linalg.norm(final - [-0.5, 0.6]) < 1e-3


@needs_namespace
def test_a_second_driver_on_the_channel_stops_the_controller_in_one_line(tmp_path):
    # A driver left running, its arm elsewhere, would have the controller
    # plan from whichever status came first, and track the other arm.
    outcome = _session("two_drivers", tmp_path)
    assert outcome == {"control_exit": 3, "driver_exits": [130, 130]}
    log = (tmp_path / "control.log").read_text()
    last = log.strip().splitlines()[-1]
    assert last.startswith("rr-arm: control: ")
    assert "another driver is on IIWA_STATUS" in last
    assert "converged" not in log


@needs_namespace
def test_a_driver_refuses_rogue_commands_over_udp_in_one_line_and_stays_finite(tmp_path):
    outcome = _session("rogue_commands", tmp_path)
    assert outcome["driver_exit"] == 0
    # A delayed listener loses statuses (one waits per subscription), so only
    # that they came, finite and still.
    assert outcome["finite"] and outcome["statuses"] > 100 and outcome["motion"] < 1e-6
    log = (tmp_path / "driver.log").read_text()
    # No warning from LCM about the 8 MB message: the link's receive buffer
    # is large enough that it does not print one.
    assert "LCM" not in log, log
    lines = log.strip().splitlines()
    refused = [line for line in lines if "refused" in line]
    assert refused[0].startswith(
        "driver: IIWA_COMMAND: refused 1 message(s), the last a message whose joint_position "
        "is not finite"
    )
    # Said at once, once; the summary counts the rest: the NaN commands, the
    # one for a million joints and the one that is not a command, as many
    # as reached it (a delayed driver loses some, and the kernel may drop
    # some of the 8 MB).
    assert len(refused) == 2 and lines[-1] == refused[1] and len(lines) == 3
    count = int(re.search(r"IIWA_COMMAND: refused (\d+) message", refused[1]).group(1))
    assert 2 <= count <= 102


def test_control_in_process_runs_the_driver_beside_it(tmp_path, capsys):
    text = "trajectory: {duration: 2.0}\nsimulation: {duration: 3.0}"
    output = tmp_path / "run.csv"
    args = ["--scenario-name", "report_over_lcm", "--scenario-text", text]
    assert main(["control", "--in-process", *args, "--output", str(output)]) == 0
    out = capsys.readouterr().out
    assert "statuses: 600 received, 0 lost of 600" in out
    # Not in real time: no latency is claimed.
    assert "no latency to measure" in out and "round trip" not in out
    assert len(output.read_text().splitlines()) == 1 + 300


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--markdown", "docs/lcm.md"], "--markdown: writes the in-process fault study: add"),
        (["--in-process", "--lcm-log", "x.lcmlog"], "--lcm-log: logs a real link, not an"),
    ],
)
def test_control_in_process_options_that_do_not_go_together(args, message, capsys):
    assert main(["control", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rr-arm: error: {message}") and err.count("\n") == 1


@needs_namespace
@pytest.mark.parametrize("command", ["driver", "control"])
def test_without_a_multicast_route_each_side_says_so_in_one_line(command):
    # Loopback up, no route: LCM would open the URL, warn, and hear nothing.
    completed = subprocess.run(
        ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$0" "$@"']
        + [sys.executable, "-m", "rr_arm", command, "--scenario-name", "report_over_lcm"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert completed.returncode == 2
    assert completed.stderr.count("\n") == 1 and completed.stdout == ""
    assert "lcm.url: no route to the multicast group 239.255.76.67" in completed.stderr
    assert "ip route add 224.0.0.0/4 dev lo" in completed.stderr


@pytest.mark.parametrize("wrong", ["report", None])
def test_the_link_runs_refuse_what_is_not_a_scenario(wrong):
    with pytest.raises(TypeError, match=r"runs a Scenario \(from load_scenario\), got"):
        run_in_process(wrong)
