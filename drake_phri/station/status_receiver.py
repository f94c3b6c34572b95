"""PhriStatusReceiver: validated robot status from raw LCM bytes."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State

from drake_phri.station.lcm_messages import (
    Decoded,
    MessageError,
    decode_ball_measurement,
    decode_robot_status,
    decode_wrist_wrench,
)

LOGGER = logging.getLogger("drake_phri.hardware")

CHANNELS = ("robot_status", "wrist_wrench", "ball_measurement")
_SIZES = (3, 6, 3)
_DECODERS: tuple[Callable[[bytes], Decoded], ...] = (
    decode_robot_status,
    decode_wrist_wrench,
    decode_ball_measurement,
)
MAX_EVENTS_KEPT = 100
# s: a message's utime may run ahead of the local time elapsed since the last accepted
# one by at most min(MAX_CLOCK_LEAD, the channel's timeout / 2) (jitter); a bigger jump is
# a garbage timestamp (bad_utime). Half the timeout: an outlier just inside the lead that
# is accepted holds the real messages off (old_utime) for less than that, so one outlier
# can never make the channel stale (with a lead of 1 s it did, for a second).
MAX_CLOCK_LEAD = 1.0
# A sender whose clock really jumped ahead (or a receiver that fell behind real time) sends
# messages that all run ahead: this many in a row, consistent with each other, re-anchor
# the channel on the new clock (event "reanchored"). One outlier cannot.
REANCHOR_COUNT = 3


class StatusEvent(NamedTuple):
    """Something the receiver rejected or noticed, for the log."""

    time: float  # s, receiver clock (context time)
    channel: str  # one of CHANNELS
    reason: str  # lcm_messages.REASONS, or old_utime | bad_utime | reanchored | stale | recovered
    detail: str
    age: float = math.nan  # s since the channel's latest valid message (stale events)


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
    ahead_utime: int = -1  # the latest message rejected as running ahead (bad_utime)
    ahead_time: float = -math.inf  # its receipt time
    ahead_count: int = 0  # consecutive such messages consistent with each other


@dataclass(frozen=True)
class ReceiverState:
    channels: tuple[_Channel, ...]
    events: tuple[StatusEvent, ...] = ()  # the latest MAX_EVENTS_KEPT
    num_events: int = 0  # all events since start


class PhriStatusReceiver(LeafSystem):
    """Decodes and validates the status channels every `period` s, at (k + 1/2) period.

    Input ports (abstract: the (seq, bytes) history of an LcmSubscriberSystem with
    RawLcmHistorySerializer): robot_status_bytes, wrist_wrench_bytes,
    ball_measurement_bytes.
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
      status_events (abstract ReceiverState): events (rejections, staleness), for logs.
    Every message is processed once, in order of arrival; one with the same bytes as
    the previous is a repeat and ignored; a message is accepted when it decodes,
    validates, and its utime is later than the last accepted one but not further ahead
    of it than the local time elapsed since + min(MAX_CLOCK_LEAD, timeout / 2), or when it
    is the REANCHOR_COUNT-th of consecutive messages that run ahead consistently.
    """

    def __init__(self, period: float, status_timeout: float, ball_timeout: float):
        super().__init__()
        if period <= 0 or status_timeout <= 0 or ball_timeout <= 0:
            raise ValueError("period, status_timeout and ball_timeout must be > 0")
        self._timeouts = (status_timeout, status_timeout, ball_timeout)
        self._leads = tuple(min(MAX_CLOCK_LEAD, 0.5 * timeout) for timeout in self._timeouts)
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
        self.DeclareVectorOutputPort("ee_pose", 3, self._calc_pose, depends)
        self.DeclareVectorOutputPort("wrist_wrench", 6, self._calc_wrench, depends)
        self.DeclareVectorOutputPort("ball_measurement", 3, self._calc_ball, depends)
        self.DeclareVectorOutputPort("status_age", 1, self._calc_age, depends)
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
        for i, name in enumerate(CHANNELS):
            channel = channels[i]
            for seq, raw in self._inputs[i].Eval(context):
                if seq <= channel.seq:
                    continue  # processed at an earlier update
                if raw == channel.raw:  # the same bytes again: a repeat, not news
                    channel = replace(channel, seq=seq)
                    continue
                channel, event = self._receive(name, i, channel, seq, raw, t, self._leads[i])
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
        for event in events:
            LOGGER.warning("t=%.3f %s: %s: %s", *event[:4])
        kept = (old.events + tuple(events))[-MAX_EVENTS_KEPT:]
        new = ReceiverState(tuple(channels), kept, old.num_events + len(events))
        state.get_mutable_abstract_state(self._state_index).set_value(new)

    @staticmethod
    def _receive(name: str, i: int, channel: _Channel, seq: int, raw: bytes, t: float,
                 lead: float):
        rejected = replace(channel, seq=seq, raw=raw, ok=False, ahead_count=0)
        try:
            decoded = _DECODERS[i](raw)
        except MessageError as err:
            return rejected, StatusEvent(t, name, err.reason, err.detail)
        if decoded.utime <= channel.utime:
            detail = f"utime {decoded.utime} us not after the last accepted {channel.utime} us"
            return rejected, StatusEvent(t, name, "old_utime", detail)
        event = None
        if channel.utime >= 0:
            ahead = (decoded.utime - channel.utime) * 1e-6
            elapsed = t - channel.receipt_time
            if ahead > elapsed + lead:  # the sender's clock cannot run that fast
                consistent = (
                    channel.ahead_count > 0
                    and decoded.utime > channel.ahead_utime
                    and (decoded.utime - channel.ahead_utime) * 1e-6
                    <= t - channel.ahead_time + lead
                )
                count = channel.ahead_count + 1 if consistent else 1
                if count < REANCHOR_COUNT:
                    detail = f"utime jumped {ahead:.3f} s ahead in {elapsed:.3f} s"
                    return (
                        replace(rejected, ahead_utime=decoded.utime, ahead_time=t,
                                ahead_count=count),
                        StatusEvent(t, name, "bad_utime", detail),
                    )
                detail = (f"{REANCHOR_COUNT} consistent messages {ahead:.3f} s ahead of the "
                          "last accepted one: the sender's clock moved on")
                event = StatusEvent(t, name, "reanchored", detail)
        if event is None and (not channel.ok or channel.stale_reported):
            event = StatusEvent(t, name, "recovered", f"valid message, utime {decoded.utime} us")
        held = channel.ball_held
        if name == "ball_measurement" and decoded.values[2] == 1.0:
            held = (float(decoded.values[0]), float(decoded.values[1]))
        values = tuple(float(v) for v in decoded.values)
        return _Channel(seq, raw, decoded.utime, values, t, True, False, held), event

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
