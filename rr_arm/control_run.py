"""A run of the controller over a link, as recorded: the run, and the times of its messages.

Whatever carried them: ``rr_arm.lcm_runs`` makes a ControlRun of each run
of the controller, over LCM or in one process.
"""

import dataclasses
import math

import numpy as np

from rr_arm.link import PUBLISH_OFFSET, wall_clock


class StatusArrivals:
    """Each distinct status that arrives: when, and the command it follows.

    The status channel's check hands it each status it passes on
    (``add``), as the transport hands them on (wall clock).
    ``received`` maps each utime to its first arrival; ``followed`` lists
    (arrival, position commanded) in order.
    """

    def __init__(self):
        self.received, self.followed = {}, []

    def add(self, message):
        if message.utime not in self.received:
            now = wall_clock()
            self.received[message.utime] = now
            self.followed.append((now, tuple(message.joint_position_commanded)))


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
        status_arrivals: each distinct status received after the one the
            run started on (those sent while it planned are not read), in
            order: [when it was made (s since the Unix epoch), when it
            arrived (wall, s)].
        statuses_expected: how many the driver should have sent over that
            time, at its status period.
        status_period: the driver's status period (s), as the scenario has it.
        ended_by: None, or the LinkLost message that ended the run.
        stopped_for: None, or why in a few words ("the status went stale").
        refusal: what the status channel's check refused
            (CheckedChannel.refusal), or None.
        start_joint_positions: the measured joints it planned from.
        cpu_share: the controller's CPU time over the run's wall-clock time
            (1 is one core busy).
        realtime: whether the run was paced in real time; if not, its
            wall-clock times say nothing of latency.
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
    cpu_share: float = math.nan
    realtime: bool = True
    stopped_for: str | None = None
    refusal: str | None = None

    @property
    def latency(self):
        """Status received → the first command sent on it (s), one per status used.

        A sample that reuses the status of the sample before (none newer had
        come) is not counted again.
        """
        new = np.r_[True, np.diff(self.status_time) != 0]
        return (self.send_time - self.receive_time)[new]

    @property
    def missed_periods(self):
        """Commands sent more than 1.5 control periods after the one before: late by over T/2."""
        period = self.result.controller.control_period
        return int(np.sum(np.diff(self.send_time) > 1.5 * period))

    @property
    def lag(self):
        """How much later than its schedule the run's last command went out (s; < 0: earlier)."""
        if len(self.send_time) < 2:
            return 0.0
        return float(
            (self.send_time[-1] - self.send_time[0]) - (self.result.time[-1] - self.result.time[0])
        )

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


def round_trips(sent, send_time, arrivals):
    """For each command: from its sending to the first later status that follows it (s, or nan)."""
    by_position = {}
    for arrival, position in arrivals.followed:
        by_position.setdefault(position, []).append(arrival)
    trips = np.full(len(sent), math.nan)
    for k, (position, sent_at) in enumerate(zip(sent, send_time, strict=True)):
        later = [t for t in by_position.get(tuple(position), ()) if t > sent_at]
        if later:
            trips[k] = later[0] - sent_at
    return trips
