"""The hardware run log: one row per decision, appended and fsync'd as it happens.

`DecisionRecorder` (a LeafSystem) hands each control period's row to a `DecisionLog`,
which appends it as one JSON line to `<path>.jsonl` (flushed and fsync'd: a crash
loses at most the current period) and, on `close()`, writes the checked .npz artifact
`<path>` (kind "hardware_log", drake_phri/learning/artifacts.py) atomically.
`load_hardware_log` reads the .npz, or the .jsonl a crashed run left behind.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.framework import Context, LeafSystem

from drake_phri.learning import artifacts
from drake_phri.learning.data import Transitions

KIND = "hardware_log"
ROW_FIELDS = ("t", "state", "action", "command", "safety_status", "status_age")
_SIZES = {"state": 7, "action": 3, "command": 3, "safety_status": 1, "status_age": 1}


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
    still be the previous one). row: dict with ROW_FIELDS (t = the decision time).
    """

    def __init__(self, control_period: float, sink: Callable[[dict], None], delay: float = 1e-4):
        super().__init__()
        if not 0.0 < delay < control_period:
            raise ValueError(f"DecisionRecorder: delay must be in (0, control_period), got {delay}")
        self._sink = sink
        self._delay = delay
        self._ports = {
            name: self.DeclareVectorInputPort(name, _SIZES[name]) for name in ROW_FIELDS[1:]
        }
        self._latched = self.DeclareDiscreteState(7)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._latch)
        self.DeclarePeriodicPublishEvent(control_period, delay, self._publish)

    def _latch(self, context: Context, discrete_state) -> None:
        discrete_state.get_mutable_vector(self._latched).SetFromVector(
            self._ports["state"].Eval(context)
        )

    def _publish(self, context: Context) -> None:
        row = {"t": context.get_time() - self._delay}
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


@dataclass
class DecisionLog:
    """Appends rows and events to `<path>.jsonl`; close() writes the .npz `<path>`."""

    path: Path
    meta: dict = field(default_factory=dict)
    rows: list = field(default_factory=list)
    events: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.jsonl_path = self.path.with_name(self.path.name + ".jsonl")
        self._file = open(self.jsonl_path, "w", encoding="utf-8")
        self._write({"meta": self.meta})

    def _write(self, record: dict) -> None:
        self._file.write(json.dumps(_jsonable_record(record), allow_nan=False) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def add_row(self, row: dict) -> None:
        self.rows.append(row)
        self._write({"row": row})

    def add_event(self, event: dict) -> None:
        event = {key: _jsonable(value) for key, value in event.items()}
        self.events.append(event)
        self._write({"event": event})

    def close(self, **meta) -> Path:
        """Writes the .npz (atomically) with the rows, events and extra `meta`."""
        self.meta.update(meta)
        if not self._file.closed:
            self._write({"end": meta})
            self._file.close()
        arrays = _rows_to_arrays(self.rows)
        artifacts.save_npz(self.path, KIND, arrays, {**self.meta, "events": self.events})
        return self.path


def _jsonable_record(record: dict) -> dict:
    return {
        key: ({k: _jsonable(v) for k, v in value.items()} if isinstance(value, dict) else value)
        for key, value in record.items()
    }


# row field -> (array name in the .npz, width; 1 = a flat (N,) array)
_ARRAYS = {
    "t": ("t", 1),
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
    """(arrays, meta) of a run log: t (N,), states (N, 7), actions (N, 3), commands
    (N, 3), safety_status (N,), status_age (N,); meta holds `events`. Reads `<path>`,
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
    return _rows_to_arrays(rows), {**meta, "events": events, "crashed": True}


def log_to_transitions(arrays: dict[str, np.ndarray], episode: int = 0) -> Transitions:
    """Consecutive decisions k, k+1 as transitions (s_k, a_k, s_k+1), a_k = the command
    actually sent (after the SafetyFilter)."""
    states, commands = arrays["states"], arrays["commands"]
    if len(states) < 2:
        return Transitions.empty()
    return Transitions.from_trajectory(states, commands[:-1], episode=episode)
