"""The link between the arm's driver and the controller, whatever carries its messages.

Both sides stamp what they send with their own clock on the wall
(WallClock): a sender's stamps are a whole number of its periods apart, so
a receiver tells a stale link (StaleLink) and a second sender on a channel
(OneSender, OneSenderWatch) from the stamps alone. Nothing here knows the
transport: rr_arm.lcm_link carries the messages over LCM.
"""

import math
import time

from pydrake.systems.framework import EventStatus, LeafSystem

from rr_arm.errors import RrArmError

# The simulators of both processes step at least this often (s), so that a
# transport hands a message on within this long of its arrival, and the
# watchdogs look at the clock this often.
POLL_PERIOD = 1e-3
# Each side publishes this long (s) after it samples (the driver its arm, the
# controller its law): a publish event at the sample time itself would send
# what the sample's update has not yet taken.
PUBLISH_OFFSET = 1e-4
# One sender stamps its messages a whole number of its periods apart; a
# stamp further than this (in periods) from that grid is another sender's.
# Any value below one half tells two senders apart whatever their phase; a
# tenth leaves room for a driver whose clock jitters.
STAMP_TOLERANCE = 0.1


class LinkLost(RrArmError):
    """The other side of the link went quiet: no status within its timeout."""


class SharedLink(LinkLost):
    """A second driver or controller is on one of the link's channels."""


def wall_clock():
    """The wall clock (s since the Unix epoch), as every message's utime reads it."""
    return time.time()


def to_utime(seconds):
    return int(round(seconds * 1e6))


class WallClock(LeafSystem):
    """Its side's clock on the wall (s since the Unix epoch).

    .. pydrake_system::

        name: WallClock
        output_ports:
        - time

    The simulator's time, anchored to the wall clock when the simulation
    starts: paced in real time, it runs with the wall; when the simulator
    falls behind, the stamps it makes show it. Messages made every period
    are stamped a period apart, so a missing one is a gap.
    """

    def __init__(self):
        super().__init__()
        self._anchor = self.DeclareDiscreteState(1)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclareVectorOutputPort("time", 1, self._calc)

    def _initialize(self, context, state):
        state.set_value(self._anchor, [wall_clock() - context.get_time()])

    def _calc(self, context, output):
        anchor = context.get_discrete_state(self._anchor).value()[0]
        output.SetAtIndex(0, anchor + context.get_time())


class StaleLink(LeafSystem):
    """Ends the simulation when a message's time stamp has not changed for ``timeout``.

    .. pydrake_system::

        name: StaleLink
        input_ports:
        - stamp

    Every POLL_PERIOD it compares the stamp on its ``stamp`` input (a
    receiver's time output, in s) with the last it saw; its state holds that
    stamp and the context time it last changed. An update that finds no
    change for longer than ``timeout`` ends the simulation
    (EventStatus.ReachedTermination); ``last_change(context)`` then says
    when the stamp last changed.

    Args:
        timeout: how long the stamp may stay the same (s).
    """

    def __init__(self, *, timeout):
        super().__init__()
        self._timeout = timeout
        self._stamp = self.DeclareVectorInputPort("stamp", 1)
        # [last stamp seen, context time it changed]
        self._state = self.DeclareDiscreteState(2)
        self.DeclarePeriodicDiscreteUpdateEvent(POLL_PERIOD, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)

    def get_stamp_input_port(self):
        return self._stamp

    def _initialize(self, context, state):
        state.set_value(self._state, [self._stamp.Eval(context)[0], context.get_time()])

    def _update(self, context, state):
        last, changed = context.get_discrete_state(self._state).value()
        stamp, now = self._stamp.Eval(context)[0], context.get_time()
        if stamp != last:
            state.set_value(self._state, [stamp, now])
        elif now - changed > self._timeout:
            return EventStatus.ReachedTermination(self, "the stamp went stale")
        return EventStatus.Succeeded()

    def last_change(self, context):
        """The context time at which the stamp last changed (s)."""
        return float(context.get_discrete_state(self._state).value()[1])


class OneSender:
    """Tells from the stamps on a channel when a second sender is on it.

    One sender (a driver of its statuses, a controller of its commands)
    stamps its messages a whole number of its periods apart, each later
    than the one before (WallClock). A new stamp before the newest, or off
    that grid by more than STAMP_TOLERANCE periods, is another sender's:
    ``conflict`` says so from then on, until no message at all has come for
    ``quiet`` seconds, after which the next one starts afresh. So does a
    stamp more than ``quiet`` after the newest, where a receiver would have
    timed out on the old stream (a driver's status frozen, or held before
    its first delivery by a latency fault): a second sender's stamps still
    go back then, or off the grid.

    It hears messages as the transport delivers them, outside any
    simulation, so its record is its own rather than a Context's.

    Args:
        channel: the channel's name.
        sender: who sends on it ("driver", "controller").
        message: what one message is ("status", "command").
        period: the sender's period (s), or None where it is not known:
            then only a stamp going back tells.
        period_name: the scenario field that gives ``period``.
        quiet: how long the channel must stay quiet to start afresh (s).
    """

    def __init__(self, *, channel, sender, message, period, period_name, quiet):
        self.second = f"another {sender} is on {channel}"
        self._message, self._period, self._period_name = message, period, period_name
        self._quiet = quiet
        self.conflict = None
        self._newest, self._heard = None, -math.inf

    def hear(self, utime, now):
        """Takes a stamp (µs) heard at ``now`` (monotonic, s); whether it is the one sender's."""
        if now - self._heard > self._quiet:
            self.conflict, self._newest = None, None
        self._heard = now
        if self.conflict is not None:
            return False
        if self._newest is None or utime - self._newest > 1e6 * self._quiet:
            self._newest = utime
            return True
        gap = 1e-6 * (utime - self._newest)
        if gap == 0:
            return True
        if gap < 0:
            self.conflict = (
                f"{self.second}: a {self._message} stamped {-1e3 * gap:.3f} ms before the newest"
            )
            return False
        if self._period is not None:
            periods = gap / self._period
            if round(periods) < 1 or abs(periods - round(periods)) > STAMP_TOLERANCE:
                self.conflict = (
                    f"{self.second} (or its period is not {self._period_name}, "
                    f"{1e3 * self._period:g} ms): a {self._message} stamped {1e3 * gap:.3f} ms "
                    f"after the newest, not a whole number of periods"
                )
                return False
        self._newest = utime
        return True


class OneSenderWatch(LeafSystem):
    """Ends the simulation once one of ``channels`` hears a second sender.

    .. pydrake_system::

        name: OneSenderWatch

    It looks when each command goes out, every ``period`` at PUBLISH_OFFSET
    (EventStatus.ReachedTermination): no later, in commands, than looking
    every POLL_PERIOD would stop it, since the command of the instant it
    stops still goes out either way. ``conflict()`` then says what it heard.

    Args:
        channels: what hears each channel: anything with a ``conflict`` (a
            OneSender's, or None) and a ``second`` (who a second sender
            would be), as rr_arm.lcm_link.CheckedChannel has.
        period: the control period (s).
    """

    def __init__(self, channels, *, period):
        super().__init__()
        self._channels = channels
        self.DeclarePeriodicPublishEvent(period, PUBLISH_OFFSET, self._look)

    def conflict(self):
        """The first channel's conflict, or None."""
        return next((c.conflict for c in self._channels if c.conflict is not None), None)

    def second(self):
        """Who the second sender of ``conflict()`` is ("another driver is on …"), or None."""
        return next((c.second for c in self._channels if c.conflict is not None), None)

    def _look(self, context):
        if self.conflict() is None:
            return EventStatus.Succeeded()
        return EventStatus.ReachedTermination(self, "a second sender on the link")
