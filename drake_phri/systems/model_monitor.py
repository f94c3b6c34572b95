"""ModelMonitor: notices when the outcomes leave the forward model's 2-sigma band for long
enough that the partner is not the one the model learned."""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from drake_phri.learning.vectors import POSE_INDICES, STATE_DIM

LOGGER = logging.getLogger("drake_phri.forward_model")

# The rule (docs/decisions.md, 2026-12-24: chosen on 20 equal-partner trials, measured on
# others): a period misses in an entry when the outcome is more than SIGMAS predicted stds
# from the prediction; the share of misses over the pose entries of the last WINDOW
# periods that had a prediction; the flag rises when a full window's share exceeds
# THRESHOLD.
WINDOW = 40  # periods (10 s at the 0.25 s control period)
THRESHOLD = 0.25
SIGMAS = 2.0
ENTRIES: tuple[int, ...] = POSE_INDICES  # x, z, theta: where the partner's answer shows

# discrete state layout: [flag, t_fired, share, count, head, window...]
_FLAG, _T_FIRED, _SHARE, _COUNT, _HEAD, _BUFFER = range(6)


class ModelMonitor(LeafSystem):
    """Compares each outcome with the one-period-ahead prediction; raises a flag when a
    sustained share of them is outside the prediction's band.

    Input ports:
      predicted_mean (7): the forward model's prediction of s at this tick, made one
        control period earlier (ForwardModelSystem's next_state_mean read just before
        the tick; nan: no prediction), units of s.
      predicted_std (7): its marginal std per entry (units of s).
      state (7): s at this tick (SensorimotorState's state, what the controller reads).

    Output ports:
      partner_changed (1): 1 from the tick the rule fired on (latched for the run),
        else 0: "the partner is not the one this model learned".
      miss_share (1): the share of misses over `entries` in the last `window` periods
        that had a prediction (fewer at the start; nan before the first).

    Every control period (t = 0, T, 2T, ...), when the prediction and the outcome are
    finite in `entries`: a miss per entry with |s - mean| > sigmas std, the period's
    share of misses into a window of the last `window` such periods; the flag rises
    when the window is full and its share exceeds `threshold`. A period without a
    prediction (the first tick, a non-finite state) counts for nothing.
    """

    def __init__(
        self,
        control_period: float,
        window: int = WINDOW,
        threshold: float = THRESHOLD,
        sigmas: float = SIGMAS,
        entries: Sequence[int] = ENTRIES,
    ) -> None:
        super().__init__()
        entries = tuple(int(i) for i in entries)
        if not control_period > 0 or window < 1 or not 0.0 <= threshold < 1.0 or not sigmas > 0:
            raise ValueError(
                "ModelMonitor: needs control_period > 0, window >= 1, 0 <= threshold < 1 "
                f"and sigmas > 0, got {control_period}, {window}, {threshold}, {sigmas}"
            )
        if not entries or any(not 0 <= i < STATE_DIM for i in entries):
            raise ValueError(f"ModelMonitor: entries must be indices of s, got {entries}")
        self.control_period = float(control_period)
        self.window, self.threshold, self.sigmas = int(window), float(threshold), float(sigmas)
        self.entries = entries
        self._mean = self.DeclareVectorInputPort("predicted_mean", STATE_DIM)
        self._std = self.DeclareVectorInputPort("predicted_std", STATE_DIM)
        self._state = self.DeclareVectorInputPort("state", STATE_DIM)
        initial = np.zeros(_BUFFER + self.window)
        initial[[_T_FIRED, _SHARE]] = np.nan
        self._memory = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._update)
        self.DeclareVectorOutputPort("partner_changed", 1, self._calc_flag)
        self.DeclareVectorOutputPort("miss_share", 1, self._calc_share)

    def fired_at(self, context: Context) -> float:
        """The time (s) of the tick the flag rose at; nan while it has not."""
        return float(context.get_discrete_state(self._memory).GetAtIndex(_T_FIRED))

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        memory = np.array(context.get_discrete_state(self._memory).get_value())
        idx = list(self.entries)
        mean = np.asarray(self._mean.Eval(context), dtype=float)[idx]
        std = np.asarray(self._std.Eval(context), dtype=float)[idx]
        s = np.asarray(self._state.Eval(context), dtype=float)[idx]
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std)) and np.all(np.isfinite(s))):
            return  # nothing to compare: the memory stays as it is
        head, count = int(memory[_HEAD]), int(memory[_COUNT])
        memory[_BUFFER + head] = np.count_nonzero(np.abs(s - mean) > self.sigmas * std) / len(idx)
        head, count = (head + 1) % self.window, min(count + 1, self.window)
        share = float(np.mean(memory[_BUFFER : _BUFFER + count]))
        memory[[_HEAD, _COUNT, _SHARE]] = head, count, share
        if memory[_FLAG] < 0.5 and count == self.window and share > self.threshold:
            memory[_FLAG], memory[_T_FIRED] = 1.0, context.get_time()
            LOGGER.info(
                "t=%.3f forward model: %.0f%% of the last %d periods' outcomes outside %g "
                "sigma: the partner is not the one this model learned",
                context.get_time(), 100 * share, self.window, self.sigmas,
            )
        discrete_state.get_mutable_vector(self._memory).SetFromVector(memory)

    def _calc_flag(self, context: Context, output) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._memory).GetAtIndex(_FLAG))

    def _calc_share(self, context: Context, output) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._memory).GetAtIndex(_SHARE))
