"""EventFolder: the run log's rate limit, a flood of events of one kind as counted records."""

from __future__ import annotations

import math
from dataclasses import dataclass

FOLD_WINDOW = 1.0  # s (controller clock): EventFolder's window
EVENTS_PER_WINDOW = 10  # events of one kind listed one by one per window; the rest folded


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
