"""The hardware run log: one row per decision and every event, written off the control thread.

`DecisionRecorder` (a LeafSystem) hands each control period's row to a `DecisionLog`.
The log keeps rows and events in memory and queues them (bounded queue, never
blocking the caller) for its writer thread, which appends them as JSON lines to
`<path>.jsonl`, flushes each batch and fsyncs at most every FSYNC_INTERVAL s (a crash
loses at most the records of the last FSYNC_INTERVAL s). A record that finds the queue
full is not written to the .jsonl; it is counted (`dropped`, a "dropped" line in the
.jsonl once there is room, `meta.log_dropped` in the .npz), and it still reaches the
.npz, which `close()` writes atomically from memory (kind "hardware_log",
drake_phri/learning/artifacts.py). `EventFolder` rate-limits a flood of events of one
kind into counted "folded" records. `load_hardware_log` reads the .npz, or the .jsonl
a crashed run left behind.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import queue
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import Context, LeafSystem

from drake_phri.learning import artifacts
from drake_phri.learning.data import Transitions

KIND = "hardware_log"
ROW_FIELDS = ("t", "wall_time", "state", "action", "command", "safety_status", "status_age")
_PORTS = ("state", "action", "command", "safety_status", "status_age")
_SIZES = {"state": 7, "action": 3, "command": 3, "safety_status": 1, "status_age": 1}
QUEUE_SIZE = 10_000  # records waiting for the writer thread
FSYNC_INTERVAL = 0.1  # s: the writer fsyncs at most this often (and at close)
FOLD_WINDOW = 1.0  # s (controller clock): EventFolder's window
EVENTS_PER_WINDOW = 10  # events of one kind listed one by one per window; the rest folded


class DecisionRecorder(LeafSystem):
    """Calls `sink(row)` once per decision, for the decision at t = k control_period.

    Input ports:
      state (7): s from SensorimotorState; latched at t by a discrete update, so it is
        the value the controller's own update at t reads.
      action (3): the controller's decision made at t (m/s, m/s, rad/s).
      command (3): the SafetyFilter's output sent from t on.
      safety_status (1): the SafetyFilter's SafetyStatus code.
      status_age (1): s since the latest valid robot status.
    The row is written by a publish event `delay` s after t (a Simulator publishes
    before it applies the updates of the same instant, so at t itself the action would
    still be the previous one). row: dict with ROW_FIELDS (t = the decision time, s,
    controller clock; wall_time = `wall_clock()` when the row was taken, s).
    """

    def __init__(
        self,
        control_period: float,
        sink: Callable[[dict], None],
        delay: float = 1e-4,
        wall_clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        if not 0.0 < delay < control_period:
            raise ValueError(f"DecisionRecorder: delay must be in (0, control_period), got {delay}")
        self._sink = sink
        self._delay = delay
        self._wall_clock = wall_clock
        self._ports = {name: self.DeclareVectorInputPort(name, _SIZES[name]) for name in _PORTS}
        self._latched = self.DeclareDiscreteState(7)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._latch)
        self.DeclarePeriodicPublishEvent(control_period, delay, self._publish)

    def _latch(self, context: Context, discrete_state) -> None:
        discrete_state.get_mutable_vector(self._latched).SetFromVector(
            self._ports["state"].Eval(context)
        )

    def _publish(self, context: Context) -> None:
        row = {"t": context.get_time() - self._delay, "wall_time": self._wall_clock()}
        for name, port in self._ports.items():
            row[name] = [float(v) for v in port.Eval(context)]
        row["state"] = [float(v) for v in context.get_discrete_state(self._latched).get_value()]
        self._sink(row)


def _jsonable(value):
    """inf/nan as strings, so every line is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, list):
        return [_jsonable(v) for v in value]
    return value


def _unjson(value):
    if isinstance(value, str):
        return float(value)
    if isinstance(value, list):
        return [_unjson(v) for v in value]
    return value


class DecisionLog:
    """Rows and events of a run: in memory, and appended to `<path>.jsonl` by a writer
    thread; close() writes the .npz `<path>`.

    add_row / add_event never block and never do file I/O: they hand the record to a
    bounded queue (`queue_size` records). When the queue is full the record is left
    out of the .jsonl and counted in `dropped` (by record kind); it stays in memory, so
    the .npz has it. wall_time() is the log's wall clock: s since the log was opened
    (time.monotonic), `meta["wall_start"]` = the Unix time (s) of that instant.
    """

    def __init__(
        self,
        path: str | Path,
        meta: dict | None = None,
        queue_size: int = QUEUE_SIZE,
        fsync_interval: float = FSYNC_INTERVAL,
    ):
        if queue_size < 1 or not fsync_interval >= 0:
            raise ValueError("DecisionLog: queue_size must be >= 1 and fsync_interval >= 0")
        self.path = Path(path)
        self.meta = dict(meta or {})
        self.rows: list[dict] = []
        self.events: list[dict] = []
        self.dropped = {"row": 0, "event": 0}  # records the .jsonl lost to a full queue
        self.write_error = ""  # the writer's OSError, if it had one (the .jsonl stops there)
        self._fsync_interval = fsync_interval
        self._start = time.monotonic()
        self.meta["wall_start"] = time.time()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.jsonl_path = self.path.with_name(self.path.name + ".jsonl")
        self._file = open(self.jsonl_path, "w", encoding="utf-8")
        self._file.write(_line({"meta": self.meta}))
        self._file.flush()
        os.fsync(self._file.fileno())
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._gate = threading.Lock()  # held by the writer while it handles a batch
        self._writer = threading.Thread(target=self._write_loop, name="decision-log", daemon=True)
        self._writer.start()

    def wall_time(self) -> float:
        """s since the log was opened (monotonic)."""
        return time.monotonic() - self._start

    def add_row(self, row: dict) -> None:
        self.rows.append(row)
        self._enqueue("row", row)

    def add_event(self, event: dict) -> None:
        event = {key: _jsonable(value) for key, value in event.items()}
        self.events.append(event)
        self._enqueue("event", event)

    def _enqueue(self, kind: str, record: dict) -> None:
        try:
            self._queue.put_nowait((kind, record))
        except queue.Full:
            self.dropped[kind] += 1

    def flush(self) -> None:
        """Blocks until every record queued so far is written (and flushed to the OS)."""
        self._queue.join()

    @contextlib.contextmanager
    def paused(self) -> Iterator[None]:
        """Holds the writer (as a stalled disk would): records queue up, then are
        dropped and counted. For tests and benches."""
        with self._gate:
            yield

    def _write_loop(self) -> None:
        last_sync = time.monotonic()
        unsynced = False
        reported = dict(self.dropped)
        while True:
            with self._gate:
                try:
                    batch = [self._queue.get(timeout=max(self._fsync_interval, 0.01))]
                except queue.Empty:
                    batch = []
                while True:  # everything already waiting goes into this batch
                    try:
                        batch.append(self._queue.get_nowait())
                    except queue.Empty:
                        break
                stop = any(item is None for item in batch)
                try:
                    lines = [_line({kind: record}) for kind, record in filter(None, batch)]
                    dropped = dict(self.dropped)
                    if dropped != reported:
                        lines.append(_line({"dropped": dropped}))
                        reported = dropped
                    if lines and not self.write_error:
                        self._file.write("".join(lines))
                        self._file.flush()
                        unsynced = True
                    if unsynced and (stop or time.monotonic() - last_sync >= self._fsync_interval):
                        os.fsync(self._file.fileno())
                        last_sync, unsynced = time.monotonic(), False
                except Exception as err:  # noqa: BLE001 (disk full, a value JSON refuses, ...)
                    # The .jsonl stops here; the .npz still gets everything (from memory).
                    self.write_error = self.write_error or f"{type(err).__name__}: {err}"
                finally:
                    for _ in batch:
                        self._queue.task_done()
            if stop:
                return

    def close(self, **meta) -> Path:
        """Lets the writer finish the queue, ends the .jsonl, writes the .npz
        (atomically) with the rows, events and extra `meta`. Blocks (the run is over)."""
        self.meta.update(meta)
        if self._writer.is_alive():
            self._queue.put(None)  # blocking: the writer is draining
            self._writer.join()
        if any(self.dropped.values()):
            self.meta["log_dropped"] = dict(self.dropped)
        if self.write_error:
            self.meta["log_write_error"] = self.write_error
        if not self._file.closed:
            with contextlib.suppress(OSError):
                self._file.write(_line({"end": meta}))
                self._file.flush()
                os.fsync(self._file.fileno())
            self._file.close()
        arrays = _rows_to_arrays(self.rows)
        artifacts.save_npz(self.path, KIND, arrays, {**self.meta, "events": self.events})
        return self.path


def _line(record: dict) -> str:
    return json.dumps(_jsonable_record(record), allow_nan=False) + "\n"


@dataclass
class _Window:
    start: float  # s, the first event of the window
    listed: int = 0  # events written one by one
    folded: int = 0  # events only counted
    t_first: float = math.nan  # s, the first and last folded event
    t_last: float = math.nan


class EventFolder:
    """Rate limit for the log's events, per kind (source, reason).

    In each window of `window` s (controller clock, opened by the kind's first event)
    the first `per_window` events of a kind are listed one by one; later ones are only
    counted, and when the window is over (`due`) or the log closes (`flush`) one record
    says how many: {"t", "source", "reason": "folded", "kind": the folded reason,
    "count", "t_first", "t_last", "detail"}. An event may stand for several (its
    "count", default 1). Listed + folded counts = every event.
    """

    def __init__(self, per_window: float = EVENTS_PER_WINDOW, window: float = FOLD_WINDOW):
        if not per_window >= 0 or not window > 0:
            raise ValueError("EventFolder: per_window must be >= 0 and window > 0")
        self.per_window = per_window
        self.window = window
        self._windows: dict[tuple[str, str], _Window] = {}

    def add(self, event: dict) -> list[dict]:
        """The records to write now for `event` (itself, or nothing if folded, after
        the folded record of the kind's previous window if that one is over)."""
        kind = (event["source"], event["reason"])
        out, window = self._open(kind, event["t"])
        if window.listed < self.per_window:
            window.listed += 1
            out.append(event)
        else:
            self._fold(window, int(event.get("count", 1)), event["t"])
        return out

    def add_count(self, source: str, reason: str, count: int, t: float) -> list[dict]:
        """`count` events of a kind known by number only (never listed one by one)."""
        if count <= 0:
            return []
        out, window = self._open((source, reason), t)
        self._fold(window, count, t)
        return out

    def due(self, t: float) -> list[dict]:
        """Folded records of the windows that are over at t (s)."""
        over = [k for k, w in self._windows.items() if t >= w.start + self.window]
        return [r for k in over for r in self._close(k)]

    def flush(self) -> list[dict]:
        """Every pending folded record (at the end of the run)."""
        return [r for k in list(self._windows) for r in self._close(k)]

    def _open(self, kind: tuple[str, str], t: float) -> tuple[list[dict], _Window]:
        window = self._windows.get(kind)
        out = []
        if window is not None and t >= window.start + self.window:
            out, window = self._close(kind), None
        if window is None:
            window = self._windows[kind] = _Window(start=t)
        return out, window

    @staticmethod
    def _fold(window: _Window, count: int, t: float) -> None:
        if window.folded == 0:
            window.t_first = t
        window.folded += count
        window.t_last = t

    def _close(self, kind: tuple[str, str]) -> list[dict]:
        window = self._windows.pop(kind)
        if window.folded == 0:
            return []
        source, reason = kind
        return [
            {
                "t": window.t_last,
                "source": source,
                "reason": "folded",
                "kind": reason,
                "count": window.folded,
                "t_first": window.t_first,
                "t_last": window.t_last,
                "detail": (
                    f"{window.folded} more {reason} events from t = {window.t_first:.3f} to "
                    f"{window.t_last:.3f} s, after the {window.listed} listed in the "
                    f"{self.window:g} s from t = {window.start:.3f} s"
                ),
            }
        ]


def _jsonable_record(record: dict) -> dict:
    return {
        key: ({k: _jsonable(v) for k, v in value.items()} if isinstance(value, dict) else value)
        for key, value in record.items()
    }


# row field -> (array name in the .npz, width; 1 = a flat (N,) array)
_ARRAYS = {
    "t": ("t", 1),
    "wall_time": ("wall_time", 1),
    "state": ("states", 7),
    "action": ("actions", 3),
    "command": ("commands", 3),
    "safety_status": ("safety_status", 1),
    "status_age": ("status_age", 1),
}


def _rows_to_arrays(rows: list[dict]) -> dict[str, np.ndarray]:
    arrays = {}
    for name, (array_name, width) in _ARRAYS.items():
        values = np.asarray([row[name] for row in rows], dtype=float).reshape(len(rows), width)
        arrays[array_name] = values[:, 0] if width == 1 else values
    return arrays


def load_hardware_log(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, meta) of a run log: t (N,), wall_time (N,), states (N, 7), actions (N, 3),
    commands (N, 3), safety_status (N,), status_age (N,); meta holds `events`. Reads `<path>`,
    or `<path>.jsonl` when a crashed run left no .npz. Raises ArtifactError."""
    path = Path(path)
    if path.is_file():
        return artifacts.load_npz(path, KIND)
    jsonl = path.with_name(path.name + ".jsonl")
    if not jsonl.is_file():
        raise artifacts.ArtifactError(f"{path}: no hardware log (nor {jsonl.name}) found")
    rows, events, meta = [], [], {}
    with open(jsonl, encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                if number > 1 and not line.endswith("\n"):
                    break  # the line a crash cut short
                raise artifacts.ArtifactError(f"{jsonl}: line {number} is not JSON") from None
            if "row" in record:
                rows.append({k: _unjson(v) for k, v in record["row"].items()})
            elif "event" in record:
                events.append(record["event"])
            elif "meta" in record:
                meta.update(record["meta"])
            elif "dropped" in record:
                meta["log_dropped"] = record["dropped"]
    return _rows_to_arrays(rows), {**meta, "events": events, "crashed": True}


MAX_PERIOD_ERROR = 0.2  # a transition whose wall-clock period is off by more is dropped


def off_period(
    arrays: dict[str, np.ndarray], control_period: float, tolerance: float = MAX_PERIOD_ERROR
) -> np.ndarray:
    """(N - 1,) bool: transition k -> k+1 took a wall-clock time (wall_time[k+1] -
    wall_time[k], s) off control_period by more than tolerance x control_period."""
    periods = np.diff(arrays["wall_time"])
    return ~(np.abs(periods - control_period) <= tolerance * control_period)


def log_to_transitions(
    arrays: dict[str, np.ndarray], episode: int = 0, control_period: float | None = None
) -> Transitions:
    """Consecutive decisions k, k+1 as transitions (s_k, a_k, s_k+1), a_k = the command
    actually sent (after the SafetyFilter). Rows with a non-finite state drop the
    transitions that touch them; with control_period (s), so do transitions whose
    wall-clock period is off by more than MAX_PERIOD_ERROR (`off_period`): the robot
    moved for another time than the model assumes."""
    states, commands = arrays["states"], arrays["commands"]
    if len(states) < 2:
        return Transitions.empty()
    actions = np.array(commands[:-1], dtype=float)
    if control_period is not None:
        actions[off_period(arrays, control_period)] = np.nan
    return Transitions.from_trajectory(states, actions, episode=episode)
