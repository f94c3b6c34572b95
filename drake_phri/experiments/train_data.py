"""`drake-phri train --data`: iteration 0 learns from the robot's run logs.

Each --data path is a run log: run-hardware's .npz (or the .jsonl its crashed run left),
or a ROS run's bag holding the run log (drake-phri log-to-bag; hardware/run_log_bag.py).
Its transitions are hardware_collect.log_to_transitions(..., control_period=the
scenario's): a transition whose wall-clock period was off by more than 20 % is dropped.
Together they are iteration 0's data, in place of its exploration run; the later
iterations collect on the scenario's station as always. A run's metadata records what
was loaded (`data`: path, rows, transitions, sha256 of the transitions), so --resume
never loads them again and refuses other data.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_phri.learning.data import Transitions
from drake_phri.learning.station import Policy, Station


class RunLogDataError(ValueError):
    """A --data run log cannot be used; the message names it."""


@dataclass(frozen=True)
class LoggedData:
    """The transitions of the --data run logs and one record per log (for metadata)."""

    transitions: Transitions
    records: list[dict]

    def fingerprint(self) -> list[str]:
        return [r["sha256"] for r in self.records]


def transitions_sha256(data: Transitions) -> str:
    """SHA-256 of the transitions' arrays: the same for a run's .npz and its bag."""
    h = hashlib.sha256()
    for a in (data.states, data.actions, data.next_states):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


def _check_path(path: Path) -> None:
    from drake_phri.hardware.run_log_bag import is_bag

    jsonl = path.with_name(path.name + ".jsonl")
    if path.is_dir():
        raise RunLogDataError(f"--data {path}: is a folder, a run log file is needed")
    if not path.is_file() and (is_bag(path) or not jsonl.is_file()):
        raise RunLogDataError(f"--data {path}: no such run log")


def load_logged_data(paths: list[str | Path], control_period: float) -> LoggedData:
    """Checks every path first (exists), then reads each (a readable log, recorded at
    `control_period` where its meta says), then turns them into transitions. Raises
    RunLogDataError naming the path."""
    from drake_phri.hardware.hardware_collect import log_to_transitions
    from drake_phri.hardware.run_log_bag import load_run_log
    from drake_phri.learning.artifacts import ArtifactError

    paths = [Path(p) for p in paths]
    for path in paths:
        _check_path(path)
    logs = []
    for path in paths:
        try:
            arrays, meta = load_run_log(path)
        except ArtifactError as err:
            raise RunLogDataError(f"--data {path}: {err}") from None
        recorded = meta.get("control_period")
        if isinstance(recorded, (int, float)) and not math.isclose(
            recorded, control_period, rel_tol=1e-9, abs_tol=1e-12
        ):
            raise RunLogDataError(
                f"--data {path}: recorded with control_period {recorded} s, the scenario's "
                f"is {control_period} s"
            )
        logs.append((path, arrays))
    parts, records = [], []
    for path, arrays in logs:
        data = log_to_transitions(arrays, episode=0, control_period=control_period)
        valid = len(log_to_transitions(arrays))
        parts.append(data)
        records.append({
            "path": str(path.resolve()),
            "rows": int(len(arrays["t"])),
            "transitions": len(data),
            "off_period": valid - len(data),
            "sha256": transitions_sha256(data),
        })  # fmt: skip
    data = Transitions.concatenate(parts)
    if len(data) < 2:
        raise RunLogDataError(
            f"--data: the run logs give {len(data)} usable transitions; iteration 0 needs 2"
        )
    return LoggedData(data, records)


class LoggedDataStation(Station):
    """Iteration 0's collection (episode 0) is the logged data; every later one is
    `station`'s."""

    def __init__(self, station: Station, data: Transitions):
        self.station = station
        self.data = data

    def collect(
        self, policy: Policy, num_steps: int, *, seed: int = 0, episode: int = 0
    ) -> Transitions:
        if episode == 0:
            return self.data
        return self.station.collect(policy, num_steps, seed=seed, episode=episode)

    def start_pose(self) -> np.ndarray | None:
        """The station's, after its first collection; before (iteration 0), None: the
        pose reference is then the pose of the first logged state."""
        return self.station.start_pose()
