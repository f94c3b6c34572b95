"""PhriStatusReceiver: validated robot status from raw LCM bytes."""

from __future__ import annotations

import collections
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State

from drake_phri.hardware.lcm_messages import (
    STATUS_MESSAGES,
    Decoded,
    MessageError,
    decode_ball_measurement,
    decode_robot_status,
    decode_wrist_wrench,
)
from drake_phri.systems import ports

LOGGER = logging.getLogger("drake_phri.hardware")

CHANNELS = STATUS_MESSAGES  # the events' `channel` (the run log's `source`)
_SIZES = (3, 6, 3)
_DECODERS: tuple[Callable[[bytes], Decoded], ...] = (
    decode_robot_status,
    decode_wrist_wrench,
    decode_ball_measurement,
)
# Events kept in the state for a reader (the run log drains them every command period,
# more often than the receiver can fill this; `counts` covers every event regardless).
MAX_EVENTS_KEPT = 256
# The receiver's own log lines (logger drake_phri.hardware): at most this many per kind
# (channel, reason) per LOG_WINDOW s; the run log counts every event.
LOG_PER_WINDOW = 5
LOG_WINDOW = 1.0  # s, receiver clock
# s: a message's utime may run ahead of the local time elapsed since the last accepted
# one by at most this much (jitter, and the runner falling behind real time under load);
# a bigger jump is a garbage timestamp (bad_utime).
MAX_CLOCK_LEAD = 1.0
# One outlier must not lock the real stream out. Two ways it could: an outlier inside the
# lead is accepted, and every real message after it is old (old_utime) until the real
# clock passes it (up to the lead, 1 s, as long as the default lcm.silence_timeout: the
# run would end silent); or the sender's clock really jumped ahead (or the runner fell
# behind by more than the lead), and every message runs ahead (bad_utime). Either way,
# this many consecutive rejected messages that are consistent with each other
# (increasing, no faster than the local clock + the lead; for old ones also later than
# the message accepted before the last) re-anchor the channel on them (event
# "reanchored"). One outlier alone cannot.
REANCHOR_COUNT = 3


# Messages per channel a RawMessageQueue holds until the receiver's next update (the
# receiver takes all every 1/command_rate s: 1024 cover 0.2 s of a 5,000/s flood).
QUEUE_CAPACITY = 1024


class RawMessageQueue:
    """Every message of one LCM channel, as (seq, bytes) with seq = 1, 2, ..., until the
    receiver takes them: the queue the receiver drains at each update.

    Its handler runs inside lcm.HandleSubscriptions (LcmInterfaceSystem calls it at
    every simulator step, until the bus has nothing left): it appends and returns, no
    decoding. Unlike an LcmSubscriberSystem (which keeps the latest message of each
    step), no message is overwritten; beyond `capacity` waiting ones the oldest are
    dropped, and the gap in seq tells the receiver how many ("unread").
    """

    def __init__(self, lcm, channel: str, capacity: int = QUEUE_CAPACITY):
        self.received = 0  # messages handed in since start
        self._messages: collections.deque = collections.deque(maxlen=capacity)
        self._subscription = lcm.Subscribe(channel, self._on_message)

    def _on_message(self, data: bytes) -> None:
        self.received += 1
        self._messages.append((self.received, bytes(data)))

    def take(self) -> tuple[tuple[int, bytes], ...]:
        """The waiting messages, oldest first; the queue is empty afterwards."""
        messages = tuple(self._messages)
        self._messages.clear()
        return messages


class StatusEvent(NamedTuple):
    """Something the receiver rejected or noticed, for the log."""

    time: float  # s, receiver clock (context time)
    channel: str  # one of CHANNELS
    # lcm_messages.REASONS, or old_utime | bad_utime | reanchored | stale | recovered
    # | unread (messages dropped from a full queue before an update read them)
    reason: str
    detail: str
    age: float = math.nan  # s since the channel's latest valid message (stale events)
    count: int = 1  # messages the event stands for (> 1 for unread only)


@dataclass(frozen=True)
class _Channel:
    seq: int = 0  # sequence number of the latest message processed
    raw: bytes = b""  # the latest bytes seen (valid or not)
    utime: int = -1  # sender timestamp of the latest valid message, us
    values: tuple = ()  # the latest valid values
    receipt_time: float = -math.inf  # context time at which they arrived
    ok: bool = True  # False while the latest message is invalid
    stale_reported: bool = False
    ball_held: tuple = (math.nan, math.nan)  # ball only: the latest valid [d, d_dot]
    prev_utime: int = -1  # the utime accepted before the latest one
    pending_utime: int = -1  # the latest message rejected for its utime (old or ahead)
    pending_time: float = -math.inf  # its receipt time
    pending_count: int = 0  # consecutive such messages consistent with each other


@dataclass(frozen=True)
class ReceiverState:
    """Immutable (a new one per update, `counts` included), so copies share it."""

    channels: tuple[_Channel, ...]
    events: tuple[StatusEvent, ...] = ()  # the latest MAX_EVENTS_KEPT
    num_events: int = 0  # all events since start
    # (channel, reason) -> messages of that kind since start (the sum of event.count;
    # "repeat": messages ignored as exact repeats, counted without an event)
    counts: Mapping[tuple[str, str], int] = field(default_factory=dict)

    def __deepcopy__(self, memo) -> ReceiverState:
        # Drake copies abstract state with deepcopy at every update: an immutable
        # state can be shared, where a real copy costs time with every event kept.
        return self


class PhriStatusReceiver(LeafSystem):
    """Decodes and validates the status channels every `period` s, at (k + 1/2) period.

    Messages come from `queues` (one RawMessageQueue per channel in CHANNELS order; the
    hardware station's way: every message is read, none overwritten), or else from
    the input ports (abstract: the (seq, bytes) history of an LcmSubscriberSystem with
    RawLcmHistorySerializer, which keeps one message per channel per simulator step):
    robot_status_bytes, wrist_wrench_bytes, ball_measurement_bytes.
    Output ports:
      ee_pose (3): [x, z, theta] (m, m, rad), base frame; the latest valid status
        (NaN before the first: no measurement is not a zero pose, and a controller
        reading NaN commands zero).
      wrist_wrench (6): [tx, ty, tz, fx, fy, fz] (N m, N), F/T sensor frame (NaN
        before the first).
      ball_measurement (3): [d, d_dot, valid]; valid = 0 on a vision dropout, on a bad
        ball message, or when no ball message came for `ball_timeout` s (d and d_dot
        then hold the latest valid values; NaN before the first).
      status_age (1): seconds since the older of the latest valid robot status and
        wrench messages; +inf before both arrived or while either channel's latest
        message is invalid.
      status_events (abstract ReceiverState): events (rejections, staleness), for logs:
        the latest MAX_EVENTS_KEPT, and `counts` of every kind since start.
    Every message taken is processed once, in order of arrival (work per message: one
    decode and at most one event; messages that left a full queue or history unread
    are counted in one "unread" event); one with the same bytes as
    the previous is a repeat and ignored; a message is accepted when it decodes,
    validates, and its utime is later than the last accepted one but not further ahead
    of it than the local time elapsed since + MAX_CLOCK_LEAD, or when it is the
    REANCHOR_COUNT-th consecutive message rejected for its utime consistently with the
    ones before it (the module's REANCHOR_COUNT comment says why).
    """

    def __init__(
        self,
        period: float,
        status_timeout: float,
        ball_timeout: float,
        queues: Sequence[RawMessageQueue] | None = None,
    ):
        super().__init__()
        if period <= 0 or status_timeout <= 0 or ball_timeout <= 0:
            raise ValueError("period, status_timeout and ball_timeout must be > 0")
        if queues is not None and len(queues) != len(CHANNELS):
            raise ValueError(f"queues: needs one per channel {CHANNELS}")
        self._queues = tuple(queues) if queues is not None else None
        self._timeouts = (status_timeout, status_timeout, ball_timeout)
        self._period = period
        self._log_windows: dict[tuple[str, str], tuple[float, int]] = {}
        self._inputs = [
            self.DeclareAbstractInputPort(f"{name}_bytes", AbstractValue.Make(()))
            for name in CHANNELS
        ]
        initial = ReceiverState(channels=tuple(_Channel() for _ in CHANNELS))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(initial))
        # Offset by half a period: the receiver never updates at a decision time
        # t = k T, so a controller and a logger deciding at k T see the same status.
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, period / 2, self._update)
        depends = {self.time_ticket(), self.abstract_state_ticket(self._state_index)}
        self.DeclareVectorOutputPort(ports.EE_POSE, 3, self._calc_pose, depends)
        self.DeclareVectorOutputPort(ports.WRIST_WRENCH, 6, self._calc_wrench, depends)
        self.DeclareVectorOutputPort(ports.BALL_MEASUREMENT, 3, self._calc_ball, depends)
        self.DeclareVectorOutputPort(ports.STATUS_AGE, 1, self._calc_age, depends)
        self.DeclareAbstractOutputPort(
            "status_events",
            lambda: AbstractValue.Make(initial),
            self._calc_events,
            {self.abstract_state_ticket(self._state_index)},
        )

    def _state(self, context: Context) -> ReceiverState:
        return context.get_abstract_state(self._state_index).get_value()

    def _update(self, context: Context, state: State) -> None:
        old = self._state(context)
        t = context.get_time()
        channels = list(old.channels)
        events: list[StatusEvent] = []
        repeats: dict[str, int] = {}  # counted, no event each
        for i, name in enumerate(CHANNELS):
            channel = channels[i]
            if self._queues is not None:
                history = self._queues[i].take()
            else:
                history = self._inputs[i].Eval(context)
            if history and history[0][0] > channel.seq + 1:
                # more messages arrived between two updates than the history holds
                missed = history[0][0] - channel.seq - 1
                detail = (
                    f"{missed} messages were dropped unread (more than {len(history)} "
                    f"arrived in {self._period:g} s)"
                )
                events.append(StatusEvent(t, name, "unread", detail, count=missed))
            for seq, raw in history:
                if seq <= channel.seq:
                    continue  # processed at an earlier update
                if raw == channel.raw:  # the same bytes again: a repeat, not news
                    channel = replace(channel, seq=seq)
                    repeats[name] = repeats.get(name, 0) + 1
                    continue
                channel, event = self._receive(name, i, channel, seq, raw, t)
                if event is not None:
                    events.append(event)
            if (
                channel.ok
                and not channel.stale_reported
                and t - channel.receipt_time > self._timeouts[i] > 0
                and channel.receipt_time > -math.inf
            ):
                age = t - channel.receipt_time
                detail = f"no valid message for {age:.3f} s"
                events.append(StatusEvent(t, name, "stale", detail, age))
                channel = replace(channel, stale_reported=True)
            channels[i] = channel
        counts = dict(old.counts) if events or repeats else old.counts  # never changed in place
        for name, n in repeats.items():
            counts[(name, "repeat")] = counts.get((name, "repeat"), 0) + n
        for event in events:
            kind = (event.channel, event.reason)
            counts[kind] = counts.get(kind, 0) + event.count
            self._log(event)
        kept = (old.events + tuple(events))[-MAX_EVENTS_KEPT:] if events else old.events
        new = ReceiverState(tuple(channels), kept, old.num_events + len(events), counts)
        state.get_mutable_abstract_state(self._state_index).set_value(new)

    def _log(self, event: StatusEvent) -> None:
        """A warning on logger drake_phri.hardware, at most LOG_PER_WINDOW per kind per
        LOG_WINDOW s (a log side effect only: the state and the run log count all)."""
        kind = (event.channel, event.reason)
        start, n = self._log_windows.get(kind, (-math.inf, 0))
        if event.time >= start + LOG_WINDOW:
            start, n = event.time, 0
        self._log_windows[kind] = (start, n + 1)
        if n < LOG_PER_WINDOW:
            LOGGER.warning("t=%.3f %s: %s: %s", *event[:4])
        elif n == LOG_PER_WINDOW:
            LOGGER.warning(
                "t=%.3f %s: more %s events until t=%.3f are counted, not printed",
                event.time,
                event.channel,
                event.reason,
                start + LOG_WINDOW,
            )

    @staticmethod
    def _receive(name: str, i: int, channel: _Channel, seq: int, raw: bytes, t: float):
        rejected = replace(channel, seq=seq, raw=raw, ok=False, pending_count=0)
        try:
            decoded = _DECODERS[i](raw)
        except MessageError as err:
            return rejected, StatusEvent(t, name, err.reason, err.detail)
        reason = ""
        if decoded.utime <= channel.utime:
            reason = "old_utime"
            detail = f"utime {decoded.utime} us not after the last accepted {channel.utime} us"
            # a real stream held off by an accepted outlier is later than what came before it
            could_reanchor = decoded.utime > channel.prev_utime
        elif channel.utime >= 0:
            ahead = (decoded.utime - channel.utime) * 1e-6
            elapsed = t - channel.receipt_time
            if ahead > elapsed + MAX_CLOCK_LEAD:  # the sender's clock cannot run that fast
                reason = "bad_utime"
                detail = f"utime jumped {ahead:.3f} s ahead in {elapsed:.3f} s"
                could_reanchor = True
        event = None
        if reason:
            consistent = (
                channel.pending_count > 0
                and decoded.utime > channel.pending_utime
                and (decoded.utime - channel.pending_utime) * 1e-6
                <= t - channel.pending_time + MAX_CLOCK_LEAD
            )
            count = (channel.pending_count + 1 if consistent else 1) if could_reanchor else 0
            if count < REANCHOR_COUNT:
                pending = replace(
                    rejected, pending_utime=decoded.utime, pending_time=t, pending_count=count
                )
                return pending, StatusEvent(t, name, reason, detail)
            event = StatusEvent(
                t,
                name,
                "reanchored",
                f"{REANCHOR_COUNT} consistent messages ({reason} against the last accepted "
                f"utime {channel.utime} us): now on utime {decoded.utime} us",
            )
        if event is None and (not channel.ok or channel.stale_reported):
            event = StatusEvent(t, name, "recovered", f"valid message, utime {decoded.utime} us")
        held = channel.ball_held
        if name == CHANNELS[2] and decoded.values[2] == 1.0:  # the ball
            held = (float(decoded.values[0]), float(decoded.values[1]))
        values = tuple(float(v) for v in decoded.values)
        return _Channel(
            seq, raw, decoded.utime, values, t, True, False, held, prev_utime=channel.utime
        ), event

    def _values(self, context: Context, i: int) -> np.ndarray:
        channel = self._state(context).channels[i]
        return np.array(channel.values) if channel.values else np.full(_SIZES[i], np.nan)

    def _calc_pose(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._values(context, 0))

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._values(context, 1))

    def _calc_ball(self, context: Context, output: BasicVector) -> None:
        channel = self._state(context).channels[2]
        fresh = channel.ok and context.get_time() - channel.receipt_time <= self._timeouts[2]
        if fresh and channel.values and channel.values[2] == 1.0:
            output.SetFromVector(np.array(channel.values))
        else:
            output.SetFromVector(np.array([*channel.ball_held, 0.0]))

    def _calc_age(self, context: Context, output: BasicVector) -> None:
        status, wrench = self._state(context).channels[:2]
        if status.ok and wrench.ok:
            age = context.get_time() - min(status.receipt_time, wrench.receipt_time)
        else:
            age = math.inf
        output.SetFromVector([age])

    def _calc_events(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._state(context))
