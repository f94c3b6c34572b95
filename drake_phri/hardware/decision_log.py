"""The hardware run log: every decision and every event, written off the control thread.

`DecisionLog` keeps the rows (from a DecisionRecorder, decision_recorder.py) and the
events (already rate-limited by an EventFolder, event_folder.py) in memory and queues
them (bounded queue, never blocking the caller) for its writer thread, which appends
them as JSON lines to `<path>.jsonl`, flushes each batch and fsyncs at most every
FSYNC_INTERVAL s (a crash loses at most the records of the last FSYNC_INTERVAL s). A
record that finds the queue full is not written to the .jsonl; it is counted
(`dropped`, a "dropped" line in the .jsonl once there is room, `meta.log_dropped` in the
.npz), and it still reaches the .npz, which `close()` writes atomically from memory
(kind "hardware_log", drake_phri/learning/artifacts.py). `load_hardware_log` reads the
.npz, or the .jsonl a crashed run left behind: the writer and the reader of one format.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import queue
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from drake_phri.learning import artifacts

KIND = "hardware_log"
QUEUE_SIZE = 10_000  # records waiting for the writer thread
FSYNC_INTERVAL = 0.1  # s: the writer fsyncs at most this often (and at close)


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


def _jsonable_record(record: dict) -> dict:
    return {
        key: ({k: _jsonable(v) for k, v in value.items()} if isinstance(value, dict) else value)
        for key, value in record.items()
    }


# row field (decision_recorder.ROW_FIELDS) -> (array name in the .npz, width; 1 = a flat (N,) array)
_ARRAYS = {
    "t": ("t", 1),
    "wall_time": ("wall_time", 1),
    "state": ("states", 7),
    "action": ("actions", 3),
    "command": ("commands", 3),
    "safety_status": ("safety_status", 1),
    "status_age": ("status_age", 1),
    # the forward model's (decision_recorder.PREDICTION_FIELDS); nan in a log of a run
    # without one, and filled with nan where an older log has none (with_prediction_arrays)
    "predicted_mean": ("predicted_mean", 7),
    "predicted_std": ("predicted_std", 7),
    "partner_changed": ("partner_changed", 1),
    "miss_share": ("miss_share", 1),
}
PREDICTION_ARRAYS = ("predicted_mean", "predicted_std", "partner_changed", "miss_share")


def _rows_to_arrays(rows: list[dict]) -> dict[str, np.ndarray]:
    arrays = {}
    for name, (array_name, width) in _ARRAYS.items():
        values = np.asarray(
            [row.get(name, [np.nan] * width) for row in rows], dtype=float
        ).reshape(len(rows), width)
        arrays[array_name] = values[:, 0] if width == 1 else values
    return arrays


def with_prediction_arrays(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """`arrays` with nan PREDICTION_ARRAYS where it has none (a log written before the
    forward model was logged, or a bag: run_log_bag does not carry them)."""
    n = len(np.asarray(arrays["t"]).reshape(-1))
    out = dict(arrays)
    for name in PREDICTION_ARRAYS:
        width = _ARRAYS[name][1]
        out.setdefault(name, np.full((n, width) if width > 1 else n, np.nan))
    return out


def load_hardware_log(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, meta) of a run log: t (N,), wall_time (N,), states (N, 7), actions (N, 3),
    commands (N, 3), safety_status (N,), status_age (N,), predicted_mean (N, 7),
    predicted_std (N, 7), partner_changed (N,), miss_share (N,) (nan without a forward
    model, and for a log written before they were); meta holds `events`. Reads `<path>`,
    or `<path>.jsonl` when a crashed run left no .npz. Raises ArtifactError."""
    path = Path(path)
    if path.is_file():
        arrays, meta = artifacts.load_npz(path, KIND)
        return with_prediction_arrays(arrays), meta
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
