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
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rr_arm import load_scenario, make_design, simulate
from rr_arm.cli import main
from rr_arm.driver import CommandHold, FaultConfig, FaultyLink
from rr_arm.lcm_link import POLL_PERIOD
from rr_arm.lcm_runs import loop_delay, planned_from, run_in_process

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
    stopped = run.result.time[-1]
    # The last status before the freeze was made at 1.0 s at the latest.
    assert 1.0 + 0.2 - 0.01 <= stopped <= 1.0 + 0.2 + 0.01 + POLL_PERIOD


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


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("lcm: {status_period: 0.0}", r"lcm.status_period: must lie in \[0.001, 1\] s"),
        ("lcm: {command_timeout: -1}", r"lcm.command_timeout: must lie in \(0, 60\] s"),
        ("lcm: {url: 'tcp://x'}", "lcm.url: must be null, memq:// or udpm://GROUP:PORT"),
        ("lcm: {url: 'udpm://239.255.76.67:99999?ttl=0'}", "PORT in \\[1, 65535\\]"),
        ("lcm: {url: 'udpm://8.8.8.8:7667?ttl=0'}", "GROUP a multicast address"),
        ("lcm: {url: 'udpm://239.255.76.67:7667?ttl=0&ttl=5'}", "lcm.url: must be null"),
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
        target=lambda: got.append(wait_for_status(lcm, config, num_joints=2)), daemon=True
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
    assert 0.2 <= stale <= 0.2 + 0.01
    # On the wall: that, plus how far behind real time the controller ran then
    # (a loaded machine delays it) and the time to notice its line.
    assert outcome["control_stopped_after"] < 0.2 + 0.01 + _behind(line) + NOTICE


@needs_namespace
def test_a_killed_controller_leaves_the_arm_held_and_a_restart_reaches_the_goal(tmp_path):
    outcome = _session("controller_killed", tmp_path)
    assert outcome["control_exit"] == 143
    driver = (tmp_path / "driver.log").read_text()
    line = [line for line in driver.splitlines() if "holding the arm" in line][-1]
    quiet = float(line.split("no command for ")[1].split(" s")[0])
    # The command timeout plus one status period, from the last command.
    assert 0.2 <= quiet <= 0.2 + 0.005
    assert outcome["held_after_kill"] < 0.2 + 0.005 + _behind(line) + NOTICE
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
