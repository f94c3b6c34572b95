"""The run-hardware log's collector: decisions, the receiver's events and the
SafetyFilter's changes into a DecisionLog, with LogTap, the LeafSystem that ticks it.

    DecisionRecorder --row---> RunLogCollector ------------------> DecisionLog
    LogTap ------------tick---> RunLogCollector --> EventFolder --> DecisionLog
    (every command period)      (the receiver's events, SafetyFilter changes)

A row whose ModelMonitor flag (partner_changed) rose is also an event: source
"forward_model", reason "partner_changed", at the row's t.
"""

from __future__ import annotations

from collections.abc import Callable

from pydrake.systems.framework import Context, LeafSystem

from drake_phri.hardware.decision_log import DecisionLog
from drake_phri.hardware.event_folder import EventFolder
from drake_phri.hardware.status_receiver import ReceiverState
from drake_phri.systems.safety_filter import SafetyStatus


class LogTap(LeafSystem):
    """Calls `sink(t, safety_status)` every `period` s from t = 0. At the command
    period these are the instants at which commands are published and the SafetyFilter
    updates (publish events of one instant see the same values), so every change of
    the status that was sent is seen.

    Input port: safety_status (1): the SafetyFilter's SafetyStatus code.
    """

    def __init__(self, period: float, sink: Callable[[float, int], None]):
        super().__init__()
        self._sink = sink
        self._status = self.DeclareVectorInputPort("safety_status", 1)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)

    def _publish(self, context: Context) -> None:
        self._sink(context.get_time(), int(self._status.Eval(context)[0]))


class RunLogCollector:
    """Moves a run's decisions, the status receiver's events and the SafetyFilter's
    status changes into a DecisionLog, through an EventFolder (a flood of one kind
    becomes counted "folded" records). Only appends to in-memory lists and the log's
    queue: no file I/O on the control thread.

    `row` is the DecisionRecorder's sink, `tick` the LogTap's (it reads the receiver's
    state from `root_context`, which the caller sets once the Simulator exists);
    `finish` (the close path) collects what came after the last tick.
    """

    def __init__(self, log: DecisionLog, folder: EventFolder | None = None):
        self.log = log
        self.folder = folder if folder is not None else EventFolder()
        self.receiver_system: LeafSystem | None = None  # set by build_hardware_loop
        self.root_context: Context | None = None
        self.last_safety = SafetyStatus.OK
        self.force_stopped = False  # a FORCE_STOP was seen (the SafetyFilter latches it)
        self.receiver: ReceiverState | None = None  # the latest state seen
        self._taken = 0  # receiver events taken from its buffer (its num_events)
        self._seen: dict[tuple[str, str], int] = {}  # messages listed or folded, per kind
        self.monitor = None  # the loop's ModelMonitor, when it has a forward model
        self._flag = 0.0  # the monitor's flag in the last row

    def row(self, row: dict) -> None:
        self.log.add_row(row)
        flag = (row.get("partner_changed") or [0.0])[0]
        if flag > 0.5 and not self._flag > 0.5:
            self._add(self._monitor_event(row))
        self._flag = flag

    def _monitor_event(self, row: dict) -> dict:
        share = (row.get("miss_share") or [float("nan")])[0]
        rule = ""
        if self.monitor is not None:
            rule = (f" > {self.monitor.threshold:g} over the last {self.monitor.window} "
                    f"predicted periods (outside {self.monitor.sigmas:g} sigma)")
        return {
            "t": row["t"],
            "source": "forward_model",
            "reason": "partner_changed",
            "detail": f"miss share {share:.3f}{rule}: the partner is not the one this "
            "model learned",
        }

    def receiver_state(self) -> ReceiverState:
        """The station's PhriStatusReceiver state (ReceiverState) in the root context."""
        receiver = self.receiver_system
        return receiver.GetOutputPort("status_events").Eval(
            receiver.GetMyContextFromRoot(self.root_context)
        )

    def silence(self) -> float:
        """Seconds since the older of the latest valid status and wrench messages (since
        the start while none has been received yet)."""
        status, wrench = self.receiver_state().channels[:2]
        oldest = max(0.0, min(status.receipt_time, wrench.receipt_time))
        return self.root_context.get_time() - oldest

    def tick(self, t: float, safety_status: int) -> None:
        """One command period: new receiver events, a SafetyFilter change, folded records
        of windows that are over."""
        self._take_receiver_events(t, self.receiver_state())
        safety = SafetyStatus(safety_status)
        self.force_stopped |= safety == SafetyStatus.FORCE_STOP
        if safety != self.last_safety:
            self._add(
                {
                    "t": t,
                    "source": "safety_filter",
                    "reason": safety.name,
                    "detail": f"{self.last_safety.name} -> {safety.name}",
                }
            )
            self.last_safety = safety
        for record in self.folder.due(t):
            self._write(record)

    def finish(self, t: float, safety_status: int | None) -> None:
        """The close path: the receiver's events since the last tick and the
        SafetyFilter's last change (safety_status None: unknown), then every pending
        folded record."""
        if self.root_context is not None:
            if safety_status is None:
                self._take_receiver_events(t, self.receiver_state())
            else:
                self.tick(t, safety_status)
        for record in self.folder.flush():
            self._write(record)

    def _take_receiver_events(self, t: float, receiver: ReceiverState) -> None:
        if receiver is self.receiver:
            return  # nothing new (the receiver makes a new state per update)
        self.receiver = receiver
        new = receiver.num_events - self._taken
        for event in receiver.events[len(receiver.events) - min(new, len(receiver.events)) :]:
            kind = (event.channel, event.reason)
            self._seen[kind] = self._seen.get(kind, 0) + event.count
            record = {
                "t": event.time,
                "source": event.channel,
                "reason": event.reason,
                "detail": event.detail,
                "age": event.age,
            }
            if event.count != 1:
                record["count"] = event.count
            self._add(record)
        self._taken = receiver.num_events
        # Events that left the receiver's buffer before this tick: known by count only.
        for (source, reason), total in receiver.counts.items():
            missing = total - self._seen.get((source, reason), 0)
            if missing > 0:
                self._seen[(source, reason)] = total
                for record in self.folder.add_count(source, reason, missing, t):
                    self._write(record)

    def _add(self, event: dict) -> None:
        for record in self.folder.add(event):
            self._write(record)

    def _write(self, record: dict) -> None:
        self.log.add_event({**record, "wall_time": self.log.wall_time()})
