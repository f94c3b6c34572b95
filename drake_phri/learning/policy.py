"""Policies: the UCB policy argmin_a Q_UCB(s, a) and the exploratory initial policy.

Q_UCB(s, a) = m(s, a) - delta * sigma(s, a) with the Q GP's posterior mean m and latent
std sigma; the default delta = -0.5 penalises uncertainty. sigma conditions on the
`max_variance_points` Q points nearest the state (exact when Q has no more points, an upper
bound otherwise; see action_slice.py), which bounds the decision time. The minimisation
over a runs the iRprop+ action search (search.py) with analytic gradients of m and sigma
with respect to a (ActionSlice), from the previous action, zero and the best points of a
small grid.

A UCBPolicy searches a Q model (q_model.py, the type the Q-function updates), its own
copy factorised afresh from the Q-function's points, residuals and hyperparameters, so a
policy saved and loaded decides bit-identically to the one built in memory. Its settings
are UCBSettings (ucb_settings.py).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from drake_phri.gp import GaussianProcess
from drake_phri.learning import artifacts
from drake_phri.learning.q_mean import QuadraticMean
from drake_phri.learning.q_model import QModel
from drake_phri.learning.search import PivotLineHold, SearchSettings, minimise_over_actions
from drake_phri.learning.station import Decision, Policy
from drake_phri.learning.ucb_settings import (
    UCBSettings,
    settings_from_dict,
    validate_ucb_settings,
)
from drake_phri.learning.vectors import ACTION_DIM, DEFAULT_PLANK_LENGTH, DEFAULT_XI, STATE_DIM

KIND = "policy"


class UCBPolicy(Policy):
    """a = argmin_a m(s, a) - delta sigma(s, a) over |a_j| < xi_j, of a Q model."""

    def __init__(self, model: QModel, settings: UCBSettings | None = None) -> None:
        self.settings = settings or UCBSettings()
        validate_ucb_settings(self.settings)
        self.xi = np.asarray(self.settings.xi, dtype=float)
        self.model = model
        self.previous: np.ndarray | None = None
        self.hold = PivotLineHold(self.settings.search.pivot_arm, self.settings.search.hold_gain)
        self.last_active = 0

    @staticmethod
    def from_q(q, settings: UCBSettings | None = None) -> UCBPolicy:
        """The policy of a GPQFunction (its current points, targets and hyperparameters,
        factorised afresh)."""
        return UCBPolicy(q.model.refactorised(), settings)

    @property
    def gp(self) -> GaussianProcess:
        """The Q model's GP residual."""
        return self.model.gp

    @property
    def mean(self) -> QuadraticMean:
        """The Q model's quadratic mean."""
        return self.model.mean

    @property
    def size(self) -> int:
        return self.model.size

    def reset(self, seed: int | None = None) -> None:
        self.previous = None
        self.hold.reset()

    def ucb_over_actions(self, state: np.ndarray):
        """f(a) -> (J (K,), dJ/da (K, 3)), J = Q_UCB / the GP's target scale (QModel), and
        the slice, for a fixed state (7,)."""
        s = self.settings
        return self.model.ucb_over_actions(state, s.delta, s.prune, s.max_variance_points)

    def q_ucb(self, state: np.ndarray, action: np.ndarray) -> tuple[float, float]:
        """(m, sigma) of Q at one state-action pair, cost units."""
        s = self.settings
        sl = self.model.action_slice(state, s.prune, s.max_variance_points)
        return self.model.at(sl, state, action)

    def decide(self, state: np.ndarray, previous: np.ndarray | None = None) -> Decision:
        """argmin Q_UCB at `state`, plus the pivot-line hold (search.PivotLineHold) clipped
        to +-xi; the search also starts from `previous` (else from the action this object
        searched last, before the hold)."""
        state = np.asarray(state, dtype=float)
        if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)):
            return Decision.invalid()
        f, sl = self.ucb_over_actions(state)
        self.last_active = sl.n_active
        start = self.previous if previous is None else np.asarray(previous, dtype=float)
        searched, _ = minimise_over_actions(f, self.xi, self.settings.search, start)
        self.previous = searched
        a = np.clip(searched + self.hold(state), -self.xi, self.xi)
        q_mean, q_sigma = self.model.at(sl, state, a)
        return Decision(a, q_mean, q_sigma, True)

    # ------------------------------------------------------------------ artifacts
    def to_arrays(self) -> dict[str, np.ndarray]:
        return self.model.to_arrays()

    def save(self, path: str | Path, meta: dict | None = None) -> None:
        m = {"settings": asdict(self.settings), **(meta or {})}
        artifacts.save_npz(path, KIND, self.to_arrays(), m)

    @staticmethod
    def load(path: str | Path) -> UCBPolicy:
        """Loads a policy artifact; a bad file raises ArtifactError naming it."""
        arrays, meta = artifacts.load_npz(path, KIND)
        try:
            return UCBPolicy(QModel.from_arrays(arrays), settings_from_dict(meta["settings"]))
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, artifacts.ArtifactError):
                raise
            raise artifacts.ArtifactError(f"{path}: bad policy content ({err})") from None


@dataclass
class ExplorationSettings:
    """The exploratory initial policy (see ExplorationPolicy)."""

    xi: tuple[float, float, float] = DEFAULT_XI  # TrainingRun: the scenario's max_velocity
    # Uniform noise amplitude per axis as a fraction of xi: the pitch rate is excited with
    # the whole pivot-line range (0.1 rad/s, where z_dot = 1 m * theta_dot reaches its
    # bound); x gets none (the pivot search never moves it, and x noise pulls on the
    # partner's grip until the 60 N stop).
    noise_fraction: tuple[float, float, float] = (0.0, 0.0, 0.5)
    # 1/s, pull back to the start pose. Weak on theta, so the actions are mostly the
    # excitation and not state feedback (identification: the forward model must see the
    # command's effect apart from the state's); x and z only hold the pivot line.
    pose_gain: tuple[float, float, float] = (1.0, 1.0, 0.5)
    hold_periods: int = 2  # a new random draw every this many decisions
    # The pitch noise also moves z by pivot_arm * theta_dot, i.e. the plank turns about the
    # partner's grip (whose hands hold their height), and z's pull-back follows that line;
    # False: independent axes.
    pivot: bool = True
    # m, TrainingRun sets it from the scenario: the plank's length when pivot, else 0.
    pivot_arm: float = DEFAULT_PLANK_LENGTH

    @property
    def arm(self) -> float:
        """The pivot arm the exploration uses (m): pivot_arm, or 0 without pivot."""
        return float(self.pivot_arm) if self.pivot else 0.0


class ExplorationPolicy(Policy):
    """Open-loop excitation that keeps the end effector near its starting pose.

    a = clip(n - pose_gain * (p - p_ref), -xi, xi), with p = [x, z, theta], the noise
    n_j = noise_fraction_j xi_j u_j (u_j uniform in [-1, 1], redrawn every `hold_periods`
    decisions, seeded by reset(seed)) plus pivot_arm * n_theta on z, and the reference
    p_ref = p0 + [0, pivot_arm sin(theta - theta0), 0] (p0 = the pose at the first decision
    after reset): the plank mostly turns about the partner's grip instead of fighting it.
    """

    def __init__(self, settings: ExplorationSettings | None = None, seed: int = 0) -> None:
        self.settings = settings or ExplorationSettings()
        self.xi = np.asarray(self.settings.xi, dtype=float)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(0 if seed is None else seed)
        self.p0: np.ndarray | None = None
        self.k = 0
        self.u = np.zeros(ACTION_DIM)

    def decide(self, state: np.ndarray, previous: np.ndarray | None = None) -> Decision:
        state = np.asarray(state, dtype=float)
        if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)):
            return Decision.invalid()
        p = state[:3]
        if self.p0 is None:
            self.p0 = p.copy()
        if self.k % max(1, self.settings.hold_periods) == 0:
            self.u = self.rng.uniform(-1.0, 1.0, ACTION_DIM)
        self.k += 1
        s = self.settings
        noise = np.asarray(s.noise_fraction, dtype=float) * self.xi * self.u
        noise[1] += s.arm * noise[2]
        ref = self.p0.copy()
        ref[1] += s.arm * np.sin(p[2] - self.p0[2])
        a = noise - np.asarray(s.pose_gain, dtype=float) * (p - ref)
        return Decision(np.clip(a, -self.xi, self.xi))


class GreedyQPolicy(Policy):
    """argmin_a m(s, a) of a GPQFunction's mean (the greedy part of the simulated
    episodes)."""

    def __init__(self, q, xi=DEFAULT_XI, search: SearchSettings | None = None) -> None:
        self.q = q
        self.xi = np.asarray(xi, dtype=float)
        self.search = search

    def decide(self, state: np.ndarray, previous: np.ndarray | None = None) -> Decision:
        state = np.asarray(state, dtype=float)
        if state.shape != (STATE_DIM,) or not np.all(np.isfinite(state)):
            return Decision.invalid()
        f = self.q.mean_over_actions(state)
        a, v = minimise_over_actions(f, self.xi, self.search)
        return Decision(a, float(v * self.q.model.objective_scale), float("nan"))
