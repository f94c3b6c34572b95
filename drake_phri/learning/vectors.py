"""Names and indices of the state and action vectors (docs/architecture.md).

s = [x, z, theta, delta_d, d, d_dot, tau] (7): end-effector x, z (m), pitch theta (rad),
delta_d = d - d*, ball position d and velocity d_dot (scaled plank units, 1/s), and tau
= sum of absolute wrist torques (N m).
a = [x_dot, z_dot, theta_dot] (3): end-effector velocity (m/s, m/s, rad/s).
"""

from __future__ import annotations

import numpy as np

STATE_NAMES: tuple[str, ...] = ("x", "z", "theta", "delta_d", "d", "d_dot", "tau")
ACTION_NAMES: tuple[str, ...] = ("x_dot", "z_dot", "theta_dot")
STATE_DIM = 7
ACTION_DIM = 3
INPUT_DIM = STATE_DIM + ACTION_DIM  # [s, a]

X, Z, THETA, DELTA_D, D, D_DOT, TAU = range(STATE_DIM)
# The state entries the forward model predicts the change of; delta_d follows d.
MODELLED: tuple[int, ...] = (X, Z, THETA, D, D_DOT, TAU)
# The state entries the cost weighs: [delta_d, d_dot, tau].
COST_INDICES: tuple[int, ...] = (DELTA_D, D_DOT, TAU)
# The end-effector pose [x, z, theta] (the cost's optional pose term).
POSE_INDICES: tuple[int, ...] = (X, Z, THETA)

# s, the default control period (4 Hz decisions): the one literal. The scenario's
# control_period defaults to it and is the period's home; TrainingRun sets the forward
# model's forward_model.control_period from the scenario (this is its default where
# there is no scenario).
DEFAULT_CONTROL_PERIOD: float = 0.25

# Default bounds xi on the action (m/s, m/s, rad/s): the one literal. The scenario's
# command_limits.max_velocity defaults to it and is the bounds' home; TrainingRun sets the
# learning settings' ucb.xi and exploration.xi from the scenario (these are their defaults
# where there is no scenario).
DEFAULT_XI: tuple[float, float, float] = (0.1, 0.1, 0.2)

# m, the default plank length, robot grip (d = 0) to the partner's grip (d = 1): the one
# literal. The scenario's plank.length defaults to it and is the length's home;
# TrainingRun sets the pivot arm of the search and of the exploration from the scenario.
DEFAULT_PLANK_LENGTH: float = 1.0

# The ball rolls freely only between the plank's end stops: states with d within this
# margin of 0 or 1 (scaled units) are left out of the fits that assume free rolling (the
# forward model's physics mean, Q's quadratic mean); the GPs still see them. About one
# control period of the ball's travel (0.4 /s x 0.25 s) beyond the stops' 0.04: at 0.05 a
# period that began and ended clear of the stops could still hit one between, and the
# passive partner's explorations, whose ball sits near a stop most of the time, fitted the
# roll gain c T at 0.83-1.68 (1.66-1.98 at 0.1; 5/7 g T = 1.75; docs/learning.md).
END_MARGIN = 0.1


def rolling_freely(d) -> np.ndarray:  # noqa: F821 (numpy is the caller's)
    """True where d (scaled) is at least END_MARGIN away from both ends."""
    import numpy as np

    d = np.asarray(d, dtype=float)
    return (d > END_MARGIN) & (d < 1.0 - END_MARGIN)
