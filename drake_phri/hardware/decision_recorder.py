"""DecisionRecorder: one row per decision of the run-hardware loop, for the run log."""

from __future__ import annotations

import time
from collections.abc import Callable

from pydrake.systems.framework import Context, LeafSystem

# The forward model's fields (nan when the loop has none: the ports are optional).
PREDICTION_FIELDS = ("predicted_mean", "predicted_std", "partner_changed", "miss_share")
ROW_FIELDS = (
    "t", "wall_time", "state", "action", "command", "safety_status", "status_age",
    *PREDICTION_FIELDS,
)
_PORTS = ("state", "action", "command", "safety_status", "status_age", *PREDICTION_FIELDS)
_SIZES = {"state": 7, "action": 3, "command": 3, "safety_status": 1, "status_age": 1,
          "predicted_mean": 7, "predicted_std": 7, "partner_changed": 1, "miss_share": 1}


class DecisionRecorder(LeafSystem):
    """Calls `sink(row)` once per decision, for the decision at t = k control_period.

    Input ports:
      state (7): s from SensorimotorState; latched at t by a discrete update, so it is
        the value the controller's own update at t reads.
      action (3): the controller's decision made at t (m/s, m/s, rad/s).
      command (3): the SafetyFilter's output sent from t on.
      safety_status (1): the SafetyFilter's SafetyStatus code.
      status_age (1): s since the latest valid robot status.
      predicted_mean (7), predicted_std (7): the forward model's prediction of s at t,
        made one period earlier (station/forward_model_side.py's holds; units of s).
        Optional, as the two below: unconnected, the row holds nan.
      partner_changed (1): the ModelMonitor's flag after comparing s with it.
      miss_share (1): the ModelMonitor's running miss share.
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
            if name in PREDICTION_FIELDS and not port.HasValue(context):
                row[name] = [float("nan")] * _SIZES[name]
                continue
            row[name] = [float(v) for v in port.Eval(context)]
        row["state"] = [float(v) for v in context.get_discrete_state(self._latched).get_value()]
        self._sink(row)
