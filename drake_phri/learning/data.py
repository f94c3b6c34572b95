"""Transitions (s, a, s') collected from a station, one row per control period."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_phri.learning import artifacts
from drake_phri.learning.vectors import ACTION_DIM, STATE_DIM

KIND = "transitions"


def _check_matrix(name: str, a: np.ndarray, cols: int, rows: int | None = None) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != cols or (rows is not None and a.shape[0] != rows):
        want = f"({rows if rows is not None else 'N'}, {cols})"
        raise ValueError(f"transitions: array '{name}' must have shape {want}, got {a.shape}")
    bad = ~np.all(np.isfinite(a), axis=1)
    if np.any(bad):
        raise ValueError(
            f"transitions: array '{name}' has non-finite values in row {int(np.argmax(bad))}"
        )
    return a


@dataclass
class Transitions:
    """N transitions: states (N, 7), actions (N, 3), next_states (N, 7), episode ids (N,).

    Row k says: in state states[k] the robot commanded actions[k] for one control period
    and then measured next_states[k]. `episode` numbers the collection run each row came
    from (a next state is the following row's state only within one episode).
    """

    states: np.ndarray
    actions: np.ndarray
    next_states: np.ndarray
    episode: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.states = _check_matrix("states", self.states, STATE_DIM)
        n = self.states.shape[0]
        self.actions = _check_matrix("actions", self.actions, ACTION_DIM, n)
        self.next_states = _check_matrix("next_states", self.next_states, STATE_DIM, n)
        if self.episode is None:
            self.episode = np.zeros(n, dtype=np.int64)
        self.episode = np.asarray(self.episode, dtype=np.int64)
        if self.episode.shape != (n,):
            raise ValueError(
                f"transitions: array 'episode' must have shape ({n},), got {self.episode.shape}"
            )

    def __len__(self) -> int:
        return self.states.shape[0]

    @property
    def inputs(self) -> np.ndarray:
        """The forward model's inputs [s, a], (N, 10)."""
        return np.hstack([self.states, self.actions])

    def previous_states(self) -> np.ndarray:
        """(N, 7): row k's previous state, the state of row k - 1 where that row led into
        row k (same episode, its next state is row k's state); nan where row k has no such
        predecessor (an episode's first row, or a row after a dropped sample)."""
        prev = np.full_like(self.states, np.nan)
        if len(self) > 1:
            joined = (self.episode[1:] == self.episode[:-1]) & np.all(
                self.states[1:] == self.next_states[:-1], axis=1
            )
            prev[1:][joined] = self.states[:-1][joined]
        return prev

    @staticmethod
    def empty() -> Transitions:
        return Transitions(
            np.zeros((0, STATE_DIM)), np.zeros((0, ACTION_DIM)), np.zeros((0, STATE_DIM))
        )

    @staticmethod
    def concatenate(parts: list[Transitions]) -> Transitions:
        parts = [p for p in parts if len(p)] or [Transitions.empty()]
        return Transitions(
            np.vstack([p.states for p in parts]),
            np.vstack([p.actions for p in parts]),
            np.vstack([p.next_states for p in parts]),
            np.concatenate([p.episode for p in parts]),
        )

    @staticmethod
    def from_trajectory(states: np.ndarray, actions: np.ndarray, episode: int = 0) -> Transitions:
        """Pairs a trajectory s_0..s_T (T+1, 7) with actions a_0..a_{T-1} (T, 3).

        Rows whose state, action or next state is not finite (e.g. a vision dropout) are
        dropped, so one bad sample removes the two transitions that touch it.
        """
        states = np.asarray(states, dtype=float)
        actions = np.asarray(actions, dtype=float)
        if states.ndim != 2 or states.shape[1] != STATE_DIM:
            raise ValueError(f"trajectory: 'states' must be (T+1, {STATE_DIM}), got {states.shape}")
        if actions.shape != (states.shape[0] - 1, ACTION_DIM):
            raise ValueError(
                f"trajectory: 'actions' must be ({states.shape[0] - 1}, {ACTION_DIM}), "
                f"got {actions.shape}"
            )
        s, s1 = states[:-1], states[1:]
        ok = (
            np.all(np.isfinite(s), 1) & np.all(np.isfinite(s1), 1) & np.all(np.isfinite(actions), 1)
        )
        return Transitions(
            s[ok], actions[ok], s1[ok], np.full(int(ok.sum()), episode, dtype=np.int64)
        )

    def save(self, path: str | Path, meta: dict | None = None) -> None:
        artifacts.save_npz(
            path,
            KIND,
            {
                "states": self.states,
                "actions": self.actions,
                "next_states": self.next_states,
                "episode": self.episode,
            },
            meta,
        )

    @staticmethod
    def load(path: str | Path) -> Transitions:
        arrays, _ = artifacts.load_npz(path, KIND)
        try:
            return Transitions(
                artifacts.require(arrays, "states", path),
                artifacts.require(arrays, "actions", path),
                artifacts.require(arrays, "next_states", path),
                artifacts.require(arrays, "episode", path),
            )
        except ValueError as err:
            if isinstance(err, artifacts.ArtifactError):
                raise
            raise artifacts.ArtifactError(f"{path}: {err}") from None
