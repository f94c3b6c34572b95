"""The twist integrated into pose setpoints for the JT Cartesian controller.

The JT controller tracks a pose; the policy commands a velocity. SetpointStream turns
the latest twist into the next setpoint once per command period, under two bounds:
- the setpoint moves no faster than xi (each component, per second), so no setpoint
  velocity exceeds the policy's own bound;
- it stays within `max_lead` of the measured pose (x, z, theta), the Cartesian twin of
  the simulated arm's max_tracking_error, so a blocked or yielding arm is never asked
  to catch up with a setpoint that ran away. When the measured pose leaves the bound
  faster than xi lets the setpoint follow (the partner pushed the hand), the stream
  publishes nothing and starts again from the measured pose.
After any gap (reset()) the first setpoint is the measured pose itself: commands are
never queued, and nothing from before the gap is replayed.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np


class SetpointStream:
    """Setpoints [x, z, theta] (m, m, rad; base frame) from twists, bounded."""

    def __init__(self, max_velocity: Sequence[float], max_lead: Sequence[float]):
        self.max_velocity = np.asarray(max_velocity, dtype=float).reshape(3)
        self.max_lead = np.asarray(max_lead, dtype=float).reshape(3)
        if not (np.all(self.max_velocity > 0) and np.all(self.max_lead > 0)):
            raise ValueError("SetpointStream: max_velocity and max_lead must be > 0")
        self.setpoint: Optional[np.ndarray] = None  # None: the next step re-anchors

    def reset(self) -> None:
        """A gap: the next setpoint is the measured pose."""
        self.setpoint = None

    def step(self, twist: Sequence[float], measured: Sequence[float], dt: float
             ) -> Optional[np.ndarray]:
        """The next setpoint after dt s of `twist` (m/s, m/s, rad/s), or None when none
        may be sent (the measured pose is not finite, or it ran out of the lead bound
        faster than xi): the stream then re-anchors at its next step."""
        measured = np.asarray(measured, dtype=float).reshape(3)
        twist = np.asarray(twist, dtype=float).reshape(3)
        if not (np.all(np.isfinite(measured)) and np.all(np.isfinite(twist)) and dt >= 0):
            self.reset()
            return None
        if self.setpoint is None:
            self.setpoint = measured.copy()
            return self.setpoint.copy()
        limit = self.max_velocity * dt
        proposed = self.setpoint + np.clip(twist, -self.max_velocity, self.max_velocity) * dt
        inside = np.clip(proposed, measured - self.max_lead, measured + self.max_lead)
        new = self.setpoint + np.clip(inside - self.setpoint, -limit, limit)
        if np.any(np.abs(new - measured) > self.max_lead * (1 + 1e-9)):
            self.reset()
            return None
        self.setpoint = new
        return new.copy()
