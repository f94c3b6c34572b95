"""Policies: the UCB policy argmin_a Q_UCB(s, a) and the exploratory initial policy.

Q_UCB(s, a) = m(s, a) - delta * sigma(s, a) with the Q GP's posterior mean m and latent
std sigma; the default delta = -0.5 penalises uncertainty. sigma conditions on the
`max_variance_points` Q points nearest the state (exact when Q has no more points, an upper
bound otherwise; see action_slice.py), which bounds the decision time. The minimisation
over a runs the iRprop+ action search (search.py) with analytic gradients of m and sigma
with respect to a (ActionSlice), from the previous action, zero and the best points of a
small grid.

A UCBPolicy is built from a Q-function's points, targets and hyperparameters only; it
factorises its own kernel matrix, so a policy saved and loaded decides bit-identically to
the one built in memory.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from drake_phri.gp import GaussianProcess
from drake_phri.learning import artifacts
from drake_phri.learning.action_slice import ActionSlice, SEARDModel
from drake_phri.learning.q_function import check_q_model_arrays, q_model_arrays
from drake_phri.learning.q_mean import QuadraticMean
from drake_phri.learning.rprop import RpropSettings
from drake_phri.learning.search import (
    PivotLineHold,
    SearchSettings,
    minimise_over_actions,
    pivot_search,
)
from drake_phri.learning.station import Decision, Policy
from drake_phri.learning.vectors import ACTION_DIM, DEFAULT_XI, STATE_DIM

KIND = "policy"


@dataclass
class UCBSettings:
    """The action choice: UCB weight, bounds xi and the search."""

    delta: float = -0.5
    xi: tuple[float, float, float] = DEFAULT_XI  # TrainingRun: the scenario's max_velocity
    prune: float = 1e-12  # ActionSlice: mean pruning level (relative kernel value)
    max_variance_points: int = 128  # ActionSlice: points the variance conditions on
    search: SearchSettings = field(default_factory=pivot_search)


def validate_ucb_settings(settings: UCBSettings) -> None:
    """ValueError naming the first bad setting (a policy file's settings are checked when
    it is loaded, not at its first decision)."""
    def fail(key: str, why: str, value) -> None:
        raise ValueError(f"setting '{key}' {why}, got {value!r}")

    xi = np.asarray(settings.xi, dtype=float)
    if xi.shape != (ACTION_DIM,) or not np.all(np.isfinite(xi)) or not np.all(xi > 0):
        fail("xi", f"must be {ACTION_DIM} finite bounds > 0", list(settings.xi))
    if not np.isfinite(settings.delta):
        fail("delta", "must be finite", settings.delta)
    if not (np.isfinite(settings.prune) and settings.prune >= 0):
        fail("prune", "must be finite and >= 0", settings.prune)
    if settings.max_variance_points < 1:
        fail("max_variance_points", "must be >= 1", settings.max_variance_points)
    s = settings.search
    if not np.all(np.isfinite(np.asarray(s.grid_levels, dtype=float))):
        fail("search.grid_levels", "must be finite", list(s.grid_levels))
    if s.n_grid_starts < 0:
        fail("search.n_grid_starts", "must be >= 0", s.n_grid_starts)
    if not (np.isfinite(s.pivot_arm) and s.pivot_arm >= 0):
        fail("search.pivot_arm", "must be finite and >= 0 m", s.pivot_arm)
    if not 0.0 <= s.deviation_fraction <= 1.0:
        fail("search.deviation_fraction", "must be in [0, 1]", s.deviation_fraction)
    if not (np.isfinite(s.hold_gain) and s.hold_gain >= 0):
        fail("search.hold_gain", "must be finite and >= 0 1/s", s.hold_gain)
    if s.hold_gain > 0 and not s.pivot_arm > 0:
        fail("search.hold_gain", "> 0 needs search.pivot_arm > 0", s.hold_gain)
    r = s.rprop
    if r.max_iter < 1:
        fail("search.rprop.max_iter", "must be >= 1", r.max_iter)
    for key in ("eta_plus", "eta_minus", "step0", "step_min", "step_max", "step_tol", "f_tol"):
        v = getattr(r, key)
        if not (np.isfinite(v) and v >= 0):
            fail(f"search.rprop.{key}", "must be finite and >= 0", v)


class UCBPolicy(Policy):
    """a = argmin_a m(s, a) - delta sigma(s, a) over |a_j| < xi_j."""

    def __init__(
        self,
        Z: np.ndarray,
        y: np.ndarray,
        lengthscales: np.ndarray,
        signal_std: float,
        noise_std: float,
        input_scale: np.ndarray,
        target_scale: float,
        settings: UCBSettings | None = None,
        mean: QuadraticMean | None = None,
    ) -> None:
        self.settings = settings or UCBSettings()
        validate_ucb_settings(self.settings)
        self.xi = np.asarray(self.settings.xi, dtype=float)
        gp = GaussianProcess(optimize=False)
        gp.set_hyperparameters(lengthscales, signal_std, noise_std)
        gp.set_data(Z, y)
        self.gp = gp
        self.input_scale = np.asarray(input_scale, dtype=float)
        self.target_scale = float(target_scale)
        noise_var = gp.noise_std_**2 + gp.jitter_
        self.model = SEARDModel(gp.X_train_, gp.alpha_, gp.lengthscales_, gp.signal_std_, noise_var)
        self.mean = mean if mean is not None else QuadraticMean()
        self.previous: np.ndarray | None = None
        self.hold = PivotLineHold(self.settings.search.pivot_arm, self.settings.search.hold_gain)
        self.last_active = 0

    def mean_at(self, state: np.ndarray, action: np.ndarray) -> float:
        """Q's quadratic mean m(s, a) (q_mean.py; 0 for the paper's zero-mean Q)."""
        return float(self.mean(np.concatenate([state, action])))

    @staticmethod
    def from_q(q, settings: UCBSettings | None = None) -> UCBPolicy:
        """The policy of a GPQFunction (its current points, targets and hyperparameters)."""
        gp = q.gp
        return UCBPolicy(
            gp.X_train_,
            gp.y_train_,
            gp.lengthscales_,
            gp.signal_std_,
            gp.noise_std_,
            q.input_scale,
            q.target_scale,
            settings,
            q.mean,
        )

    @property
    def size(self) -> int:
        return int(self.model.X.shape[0])

    def reset(self, seed: int | None = None) -> None:
        self.previous = None
        self.hold.reset()

    def _action_slice(self, state: np.ndarray) -> ActionSlice:
        """Q's GP as a function of the action at a fixed state (7,), with its variance."""
        return ActionSlice(
            self.model,
            np.asarray(state, dtype=float) / self.input_scale[:STATE_DIM],
            with_variance=True,
            prune=self.settings.prune,
            max_variance_points=self.settings.max_variance_points,
        )

    def ucb_over_actions(self, state: np.ndarray):
        """f(a) -> (J (K,), dJ/da (K, 3)), J = Q_UCB / target_scale (the GP's residual and
        sigma in its scaled units plus the quadratic mean m(s, a) / target_scale), and the
        slice, for a fixed state (7,)."""
        sl = self._action_slice(state)
        sa = self.input_scale[STATE_DIM:]
        delta = self.settings.delta
        mean = self.mean.over_actions(state)
        ts = self.target_scale

        def f(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a = np.atleast_2d(a)
            m, s, gm, gs = sl.mean_std(a / sa)
            m0, g0 = mean(a)
            return m + m0 / ts - delta * s, (gm - delta * gs) / sa + g0 / ts

        return f, sl

    def q_ucb(self, state: np.ndarray, action: np.ndarray) -> tuple[float, float]:
        """(m, sigma) of Q at one state-action pair, cost units."""
        sl = self._action_slice(state)
        m, s, _, _ = sl.mean_std(np.reshape(action, (1, ACTION_DIM)) / self.input_scale[STATE_DIM:])
        m0 = self.mean_at(state, np.reshape(action, ACTION_DIM))
        return float(m[0] * self.target_scale + m0), float(s[0] * self.target_scale)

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
        m, s, _, _ = sl.mean_std(a[None] / self.input_scale[STATE_DIM:])
        ts = self.target_scale
        return Decision(a, float(m[0] * ts + self.mean_at(state, a)), float(s[0] * ts), True)

    # ------------------------------------------------------------------ artifacts
    def to_arrays(self) -> dict[str, np.ndarray]:
        return q_model_arrays(self)

    def save(self, path: str | Path, meta: dict | None = None) -> None:
        m = {"settings": asdict(self.settings), **(meta or {})}
        artifacts.save_npz(path, KIND, self.to_arrays(), m)

    @staticmethod
    def load(path: str | Path) -> UCBPolicy:
        """Loads a policy artifact; a bad file raises ArtifactError naming it."""
        arrays, meta = artifacts.load_npz(path, KIND)
        try:
            settings = _settings_from_dict(meta["settings"])
            Z, y, input_scale = check_q_model_arrays(arrays)
            return UCBPolicy(
                Z,
                y,
                arrays["lengthscales"],
                float(arrays["signal_std"]),
                float(arrays["noise_std"]),
                input_scale,
                float(arrays["target_scale"]),
                settings,
                QuadraticMean.from_arrays(arrays),
            )
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, artifacts.ArtifactError):
                raise
            raise artifacts.ArtifactError(f"{path}: bad policy content ({err})") from None


def _settings_from_dict(d: dict) -> UCBSettings:
    s = dict(d)
    search = dict(s.pop("search"))
    rprop = RpropSettings(**search.pop("rprop"))
    search["grid_levels"] = tuple(search["grid_levels"])
    s["xi"] = tuple(s["xi"])
    return UCBSettings(search=SearchSettings(rprop=rprop, **search), **s)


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
    # m: the pitch noise also moves z by pivot_arm * theta_dot, i.e. the plank turns about a
    # point this far from the robot's grip (1 m = the partner's grip, whose hands hold their
    # height), and z's pull-back follows that line. 0 = independent axes.
    pivot_arm: float = 1.0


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
        noise[1] += s.pivot_arm * noise[2]
        ref = self.p0.copy()
        ref[1] += s.pivot_arm * np.sin(p[2] - self.p0[2])
        a = noise - np.asarray(s.pose_gain, dtype=float) * (p - ref)
        return Decision(np.clip(a, -self.xi, self.xi))


class ExcitedPolicy(Policy):
    """A policy's action plus the exploration's excitation (ExplorationSettings: the noise
    n_j = noise_fraction_j xi_j u_j, redrawn every hold_periods decisions, plus pivot_arm *
    n_theta on z), clipped to +-xi: Algorithm 1's later collections, so that the data keep
    identifying the model under feedback (learning.md says what was measured)."""

    def __init__(self, policy: Policy, settings: ExplorationSettings | None = None,
                 seed: int = 0) -> None:
        self.policy = policy
        self.settings = settings or ExplorationSettings()
        self.xi = np.asarray(self.settings.xi, dtype=float)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset(seed)
        self.rng = np.random.default_rng(0 if seed is None else seed)
        self.k = 0
        self.noise = np.zeros(ACTION_DIM)

    def decide(self, state: np.ndarray, previous: np.ndarray | None = None) -> Decision:
        d = self.policy.decide(state, previous)
        if not d.valid:
            return d
        s = self.settings
        if self.k % max(1, s.hold_periods) == 0:
            u = self.rng.uniform(-1.0, 1.0, ACTION_DIM)
            self.noise = np.asarray(s.noise_fraction, dtype=float) * self.xi * u
            self.noise[1] += s.pivot_arm * self.noise[2]
        self.k += 1
        a = np.clip(d.action + self.noise, -self.xi, self.xi)
        return Decision(a, d.q_mean, d.q_sigma, True)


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
        return Decision(a, float(v * self.q.target_scale), float("nan"))
