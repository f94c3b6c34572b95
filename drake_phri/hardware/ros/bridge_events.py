"""The bridge's events: what it refuses or does, as JSON lines on stdout.

run-hardware reads them and adds them to its run log (source "ros_bridge"); the
`{"ready": ...}` line after the start-up checks goes the same way.
"""

from __future__ import annotations

import json
import sys
import threading
import time

EVENT_WINDOW = 1.0  # s: a flood of one reason is listed once per window, then counted


class Events:
    """The bridge's events as JSON lines on stdout. A flood (fold=True: a message the
    bridge refuses, at the sensor's rate) is listed once per EVENT_WINDOW s and counted:
    a `folded` record says how many were not listed; a transition is always listed."""

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stdout
        self.counts = {}  # reason -> every occurrence
        self._windows = {}  # reason -> [window start (monotonic), not listed since]
        self._lock = threading.Lock()

    def emit(self, reason: str, detail: str = "", fold: bool = False) -> None:
        now = time.monotonic()
        with self._lock:
            self.counts[reason] = self.counts.get(reason, 0) + 1
            window = self._windows.get(reason)
            if fold and window is not None and now - window[0] < EVENT_WINDOW:
                window[1] += 1
                return
            if window is not None and window[1]:
                self._folded(reason, window[1])
            if fold:
                self._windows[reason] = [now, 0]
            self._record(reason, detail)

    def flush(self, final: bool = False) -> None:
        """Lists the counts of floods whose window is over (all of them when final)."""
        now = time.monotonic()
        with self._lock:
            for reason, window in self._windows.items():
                if window[1] and (final or now - window[0] >= EVENT_WINDOW):
                    self._folded(reason, window[1])
                    window[1] = 0

    def _folded(self, reason: str, count: int) -> None:
        self._record("folded", f"{count} more '{reason}' events", kind=reason, count=count)

    def _record(self, reason: str, detail: str, **extra) -> None:
        record = {"source": "ros_bridge", "reason": reason, "detail": detail,
                  "bridge_time": time.time()}
        record.update(extra)
        self.line({"event": record})

    def line(self, record: dict) -> None:
        self.stream.write(json.dumps(record) + "\n")
        self.stream.flush()
