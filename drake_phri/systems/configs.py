"""Settings of the simulated partner and the ball vision (plain dataclasses, no pydrake).

They are sections of the scenario (station/scenario_schema.py: `human:` and `vision:`)
and the constructor arguments of HumanPartner and BallVisionEstimator; they live here so
that the systems do not import the station (the package's dependency direction).

A choice among kinds (the partner's role) is a union of small dataclasses, each
holding the parameters only its kind uses, as Drake's examples/hardware_sim types its
drivers; in YAML the kind is a tag: `role: !EqualPartner {}`, `role: !LeaderPartner
{kp: 0.3}`. An untagged mapping is the first kind (NoPartner).
"""

# No `from __future__ import annotations`: yaml_load_typed reads the field types.
from dataclasses import dataclass, field


@dataclass
class NoPartner:
    """No simulated partner: the fixture (scenario.fixture) may hold the far end."""


@dataclass
class EqualPartner:
    """Shares the ball task: half the leader's gains (alone, beside a PassiveRobot, it
    brings the ball within +-0.05 of the goal in about 7 s)."""

    kp: float = 0.175  # rad of tilt of its end per unit of d - d*
    kd: float = 0.175  # rad per unit of d_dot (s)


@dataclass
class LeaderPartner:
    """Can do the ball task alone (with the PassiveRobot, 0.3 -> 0.7 within +-0.05 in
    about 3 s)."""

    kp: float = 0.35  # rad of tilt of its end per unit of d - d*
    kd: float = 0.35  # rad per unit of d_dot (s)


@dataclass
class FollowerPartner:
    """Only holds the plank (no ball control); its horizontal reference yields to the
    plank's grip point."""

    follow_time_constant: float = 0.5  # s


@dataclass
class PassivePartner:
    """Only holds the plank, at its start pose (no ball control)."""


PartnerRole = NoPartner | EqualPartner | LeaderPartner | FollowerPartner | PassivePartner

_ROLE_NAMES = {NoPartner: "none", EqualPartner: "equal", LeaderPartner: "leader",
               FollowerPartner: "follower", PassivePartner: "passive"}


def role_name(role: PartnerRole) -> str:
    """The role's short name for reports and messages: none, equal, leader, follower or
    passive."""
    return _ROLE_NAMES[type(role)]


@dataclass
class HumanPartnerConfig:
    """The simulated human partner holding the plank's far end with both hands."""

    role: PartnerRole = field(default_factory=NoPartner)
    stiffness: float = 600.0  # N/m, two-handed grip, per translational axis
    damping: float = 40.0  # N s/m
    rotational_stiffness: float = 20.0  # N m/rad
    # N m s/rad; applied explicitly (held over a plant step): above about
    # 0.5 it destabilises the plank's low-inertia roll at plant_config.time_step 0.01
    rotational_damping: float = 0.5
    delay: float = 0.2  # s, latency of the human's ball-vision loop
    noise_std: float = 0.01  # scaled d units, noise of what the human sees
    max_tilt: float = 0.15  # rad, the human's own tilt limit
    # [t_start, t_end] intervals (s) during which the human does not see the ball.
    look_away: list[list[float]] = field(default_factory=list)
    seed: int = 0
    velocity_noise_std: float = 0.03  # 1/s, noise of the d_dot the human sees
    update_period: float = 0.01  # s, the human's internal loop (delay line, reaching)
    reach_time: float = 0.4  # s, 95 % time of the critically damped (smooth) reaching
    # Share of the plank + ball weight the hands carry as a feed-forward force; the arm's
    # joint controller is relieved of the same share (sim_station's partner support
    # offset), so the two carry the plank between them as two people would. At 0 the arm
    # holds the whole plank out from its wrist, whose flex joint then sat at its 10 N m
    # limit 36 % of the time under PD (docs/architecture.md, "The arm's effort limits").
    weight_support: float = 0.5


@dataclass
class VisionConfig:
    """The ball-vision estimator: samples d at 1/period Hz."""

    # s, the camera's own sample period, not the control period (the scenario's
    # control_period): it may differ. Equal in every shipped scenario, so that each
    # decision sees a fresh image `latency` old.
    period: float = 0.25
    noise_std: float = 0.01  # scaled d units
    dropout_probability: float = 0.0  # per sample
    seed: int = 0
    # s, age of the newest image at a control tick: besides t = 0 the camera samples at
    # t = k period - latency, so a decision at k period sees an image `latency` old.
    latency: float = 0.02
    # s, a dropout holds the last estimate at most this long, then reports NaN (no
    # estimate; the controllers then stop), like the hardware's lcm.ball_timeout
    hold_time: float = 0.75
    # d_dot is the raw finite difference of the last two valid samples: a Kalman filter
    # and an exponential smoothing of it measured no better (docs/baselines.md, "The
    # vision's velocity estimate").
