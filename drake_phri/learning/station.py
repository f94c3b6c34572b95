"""The interfaces Algorithm 1 runs on: a Policy and a Station that collects data with it.

Algorithm 1 depends only on these two abstract classes, so a simulated station and the
hardware station serve it the same way.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from drake_phri.learning.data import Transitions
from drake_phri.learning.vectors import ACTION_DIM


@dataclass
class Decision:
    """One decision: the action (3,), the policy's Q_UCB mean and sigma (nan if it has
    none), and `valid` = False when the state was not usable (the action is then zero)."""

    action: np.ndarray
    q_mean: float = float("nan")
    q_sigma: float = float("nan")
    valid: bool = True

    @staticmethod
    def invalid() -> Decision:
        return Decision(np.zeros(ACTION_DIM), float("nan"), float("nan"), False)


class Policy(ABC):
    """Maps the sensorimotor state s (7,) to an action a (3,) once per control period."""

    def reset(self, seed: int | None = None) -> None:  # noqa: B027 (optional hook)
        """Called at the start of each collection run or trial."""

    @abstractmethod
    def decide(self, state: np.ndarray, previous: np.ndarray | None = None) -> Decision:
        """The action for `state`; a non-finite state must give Decision.invalid().

        `previous` is the action held since the last decision, where the caller keeps it
        (a Drake system keeps it in its context); a policy may use it as a warm start.
        """


class Station(ABC):
    """Something the robot collects data on: the simulated station or the real robot."""

    @abstractmethod
    def collect(
        self, policy: Policy, num_steps: int, *, seed: int = 0, episode: int = 0
    ) -> Transitions:
        """Runs `policy` for `num_steps` control periods and returns the transitions.

        `seed` selects this run's random draws (noise, start condition) where the station
        has any; `episode` is stored in the returned Transitions.episode.
        """

    def start_pose(self) -> np.ndarray | None:
        """The end-effector pose [x, z, theta] (m, m, rad) the latest collection run started
        from, measured before its first action; None where the station does not know it
        (Algorithm 1 then takes the pose of the first collected state)."""
        return None
