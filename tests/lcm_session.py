"""Runs `rr-arm driver` and `rr-arm control` as two processes, with faults, and reports in JSON.

Run inside a private network namespace made for it (tests/test_lcm.py does
this with `unshare -n`, loopback up and multicast routed on it), so that no
packet leaves it, and a PID namespace of its own (`unshare -p --fork
--kill-child`), so that every process it starts ends with it. Usage:
``python lcm_session.py CASE FOLDER``; it prints one JSON object. It kills
every process it started before it exits.

Each driver runs until told to stop (SIGINT, as Ctrl-C), once its
controllers are done: however late a loaded machine starts a controller,
the driver is still there. Each process says how far behind real time it
runs when it acts on a timeout ("… ms behind real time"), so the wall-clock
bounds of the tests add what the machine delayed it by.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

# The report's run over LCM, shortened: a 2 s path, 3 s in all; a restart
# then holds the goal for 3 s.
SHORT = "trajectory: {duration: 2.0}\nsimulation: {duration: 3.0}"
RESTART = "trajectory: {duration: 2.0}\nsimulation: {duration: 5.0}"


class Session:
    def __init__(self, folder):
        self.folder = Path(folder)
        self.processes = []

    def start(self, name, *args):
        log = open(self.folder / f"{name}.log", "w")
        process = subprocess.Popen(
            [sys.executable, "-m", "rr_arm", *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
        )
        self.processes.append(process)
        return process

    def log(self, name):
        return (self.folder / f"{name}.log").read_text()

    def wait_for(self, name, text, timeout=30.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log(name):
                return time.monotonic()
            time.sleep(0.01)
        raise TimeoutError(f"{name} never said {text!r}: {self.log(name)!r}")

    def close(self):
        for process in self.processes:
            if process.poll() is None:
                process.kill()
                process.wait()


class StatusListener:
    """Records every status on the bus, with its arrival (monotonic clock), in a thread."""

    def __init__(self, channel="IIWA_STATUS"):
        from drake import lcmt_iiwa_status

        from rr_arm.lcm_link import LcmConfig, make_lcm

        self.rows = []
        # The link's own receive buffer, so that a large message is not
        # dropped here before the driver sees it.
        self._lcm = make_lcm(LcmConfig())
        self._lcm.Subscribe(channel, self._on_status)
        self._decode = lcmt_iiwa_status.decode
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _on_status(self, data):
        message = self._decode(data)
        self.rows.append((time.monotonic(), message.utime, list(message.joint_position_measured)))

    def _run(self):
        while not self._stop:
            self._lcm.HandleSubscriptions(10)

    def stop(self):
        self._stop = True
        self._thread.join()


def stop(process):
    """Ctrl-C to a driver: its exit status (130)."""
    process.send_signal(signal.SIGINT)
    return process.wait(timeout=30)


def report(session):
    """The report's run over LCM, with its CSV, LCM log and figure."""
    driver = session.start("driver", "driver", "--scenario-name", "report_over_lcm")
    session.wait_for("driver", "driver: the")
    control = session.start(
        "control",
        "control",
        "--scenario-name",
        "report_over_lcm",
        "--output",
        str(session.folder / "run.csv"),
        "--lcm-log",
        str(session.folder / "run.lcmlog"),
        "--figure",
        str(session.folder / "run.png"),
    )
    control_exit = control.wait(timeout=60)
    return {"control_exit": control_exit, "driver_exit": stop(driver)}


def driver_killed(session):
    """SIGTERM to the driver mid-run: the controller stops within its status timeout."""
    driver = session.start("driver", "driver", "--scenario-name", "report_over_lcm")
    session.wait_for("driver", "driver: the")
    control = session.start("control", "control", "--scenario-name", "report_over_lcm")
    session.wait_for("control", "planned from")
    time.sleep(1.0)
    killed = time.monotonic()
    driver.send_signal(signal.SIGTERM)
    driver_exit = driver.wait(timeout=30)
    stopped = session.wait_for("control", "stopped commanding,", timeout=30)
    control_exit = control.wait(timeout=60)
    return {
        "driver_exit": driver_exit,
        "control_exit": control_exit,
        "control_stopped_after": stopped - killed,
    }


def controller_killed(session):
    """SIGTERM to the controller mid-move: the driver holds the arm; a restart reaches the goal."""
    listener = StatusListener()
    driver = session.start(
        "driver",
        "driver",
        "--scenario-name",
        "report_over_lcm",
        "--scenario-text",
        SHORT,
    )
    session.wait_for("driver", "driver: the")
    control = session.start(
        "control", "control", "--scenario-name", "report_over_lcm", "--scenario-text", SHORT
    )
    session.wait_for("control", "planned from")
    time.sleep(0.8)
    killed = time.monotonic()
    control.send_signal(signal.SIGTERM)
    control_exit = control.wait(timeout=30)
    held_at = session.wait_for("driver", "holding the arm", timeout=30)
    time.sleep(0.5)
    after = [q for t, _, q in listener.rows if t > held_at + 0.01]
    motion = float(np.ptp(np.array(after), axis=0).max()) if after else None
    restart = session.start(
        "restart",
        "control",
        "--scenario-name",
        "report_over_lcm",
        "--scenario-text",
        RESTART,
        "--output",
        str(session.folder / "restart.csv"),
    )
    restart_exit = restart.wait(timeout=60)
    driver_exit = stop(driver)
    listener.stop()
    return {
        "control_exit": control_exit,
        "restart_exit": restart_exit,
        "driver_exit": driver_exit,
        "held_after_kill": held_at - killed,
        "motion_after_hold": motion,
        "statuses_after_hold": len(after),
    }


def away_from_home(session):
    """A driver whose arm starts away from home: the controller plans from where it is."""
    offset = "initial_joint_offset: [0.3, 0.2]"
    driver = session.start(
        "driver",
        "driver",
        "--scenario-name",
        "report_over_lcm",
        "--scenario-text",
        f"{RESTART}\n{offset}",
    )
    session.wait_for("driver", "driver: the")
    control = session.start(
        "control",
        "control",
        "--scenario-name",
        "report_over_lcm",
        "--scenario-text",
        RESTART,
        "--output",
        str(session.folder / "run.csv"),
    )
    control_exit = control.wait(timeout=60)
    return {"control_exit": control_exit, "driver_exit": stop(driver)}


def two_drivers(session):
    """A second driver left running, its arm elsewhere: the controller stops, saying so."""
    first = session.start("driver", "driver", "--scenario-name", "report_over_lcm")
    session.wait_for("driver", "driver: the")
    second = session.start(
        "second",
        "driver",
        "--scenario-name",
        "report_over_lcm",
        "--scenario-text",
        "initial_joint_offset: [0.3, 0.2]",
    )
    session.wait_for("second", "driver: the")
    control = session.start(
        "control",
        "control",
        "--scenario-name",
        "report_over_lcm",
        "--output",
        str(session.folder / "run.csv"),
    )
    control_exit = control.wait(timeout=60)
    return {"control_exit": control_exit, "driver_exits": [stop(first), stop(second)]}


def rogue_commands(session):
    """A rogue publisher on the command channel of a dynamic driver: NaN, huge, not a command.

    NaN commands at 200 Hz for 0.5 s, then one for a million joints (8 MB)
    and 60 kB that are no command at all; the driver runs 5 s and reports
    what it refused.
    """
    from rr_arm.lcm_link import LcmConfig, command_message, make_lcm

    listener = StatusListener()
    driver = session.start(
        "driver",
        "driver",
        "--scenario-name",
        "report_over_lcm",
        "--scenario-text",
        "plant: dynamic",
        "--duration",
        "5",
    )
    session.wait_for("driver", "driver: the")
    rogue = make_lcm(LcmConfig())
    time.sleep(0.5)
    for _ in range(100):
        nan = command_message([float("nan")] * 2, utime=int(1e6 * time.time()))
        rogue.Publish("IIWA_COMMAND", nan.encode())
        time.sleep(0.005)
    rogue.Publish("IIWA_COMMAND", command_message([0.0] * 10**6, utime=1).encode())
    time.sleep(0.2)
    rogue.Publish("IIWA_COMMAND", os.urandom(60_000))
    driver_exit = driver.wait(timeout=60)
    listener.stop()
    positions = np.array([q for _, _, q in listener.rows])
    return {
        "driver_exit": driver_exit,
        "statuses": len(positions),
        "finite": bool(np.isfinite(positions).all()),
        "motion": float(np.ptp(positions, axis=0).max()) if len(positions) else None,
    }


CASES = {
    case.__name__: case
    for case in (
        report,
        driver_killed,
        controller_killed,
        away_from_home,
        two_drivers,
        rogue_commands,
    )
}


def main():
    case, folder = sys.argv[1], sys.argv[2]
    session = Session(folder)
    try:
        outcome = CASES[case](session)
    finally:
        session.close()
    print(json.dumps(outcome))


if __name__ == "__main__":
    main()
