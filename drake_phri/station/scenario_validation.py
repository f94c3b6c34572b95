"""The checks of a scenario's values that the YAML types cannot make (validate_scenario):
ranges, the protocol's limits, the plant's solver, the partner's and the vision's kinds,
and the arm's static load (check_static_load). Each failure is one ScenarioError naming
the key as section.key."""

from __future__ import annotations

import ipaddress
import math
import re
from collections.abc import Callable

from drake_phri.station.scenario_schema import (
    PROTOCOL_MAX_VELOCITY,
    PROTOCOL_MAX_WRIST_FORCE,
    Ros1Transport,
    Scenario,
    ScenarioError,
    Transport,
    schema_fields,
)
from drake_phri.systems.configs import (
    EqualPartner,
    FollowerPartner,
    LeaderPartner,
    PartnerRole,
)

Fail = Callable[[str, str], None]


class StaticLoadWarning(UserWarning):
    """The arm must hold more than a joint's effort limit at rest (check_static_load)."""


def _decimal(text: str) -> int:
    """The value of a plain decimal integer (ASCII digits only, at most 12), else -1."""
    return int(text) if re.fullmatch(r"[0-9]{1,12}", text) else -1


_LCM_URL_HELP = "udpm://GROUP:PORT?ttl=N (GROUP a multicast IPv4 address) or memq://"


def check_lcm_url(url: str) -> str | None:
    """Why `url` is not an LCM URL drake_phri accepts, or None: memq:// (in-process, an
    optional name after it), or udpm://GROUP:PORT with GROUP an IPv4 multicast address
    (224.0.0.0/4), PORT in 1..65535 and the options ttl (0..255) and recv_buf_size
    (bytes > 0). Group and port must be given: LCM's defaults are the group every other
    LCM user shares (docs/hardware_protocol.md, Exposure)."""
    if not isinstance(url, str):
        return f"needs {_LCM_URL_HELP}, got {url!r}"
    if url.startswith("memq://"):
        if re.fullmatch(r"[A-Za-z0-9_]*", url[len("memq://"):]):
            return None
        return f"memq:// takes only a name of letters, digits and _, got '{url}'"
    if not url.startswith("udpm://"):
        return f"needs {_LCM_URL_HELP}, got '{url}'"
    rest = url[len("udpm://"):]
    address, _, query = rest.partition("?")
    group, colon, port = address.partition(":")
    try:
        ip = ipaddress.IPv4Address(group)
    except ValueError:
        return f"'{group}' in '{url}' is not an IPv4 address: needs {_LCM_URL_HELP}"
    if not ip.is_multicast:
        return f"{group} in '{url}' is not a multicast address (224.0.0.0 to 239.255.255.255)"
    if not colon:
        return f"'{url}' names no port: needs {_LCM_URL_HELP}"
    if not 1 <= _decimal(port) <= 65535:
        return f"port '{port}' in '{url}' must be an integer in 1..65535"
    if query:
        seen = set()
        for option in query.split("&"):
            name, _, value = option.partition("=")
            if name in seen:
                return f"option '{name}' repeated in '{url}'"
            seen.add(name)
            if name == "ttl":
                if not 0 <= _decimal(value) <= 255:
                    return f"ttl '{value}' in '{url}' must be an integer in 0..255"
            elif name == "recv_buf_size":
                if not _decimal(value) > 0:
                    return f"recv_buf_size '{value}' in '{url}' must be an integer > 0"
            else:
                return f"unknown option '{name}' in '{url}' (udpm takes ttl, recv_buf_size)"
    return None


def _non_finite(value, key: str):
    """The first (key path, value) with a NaN or infinite float in a scenario value."""
    fields = schema_fields(type(value))
    if fields is not None:
        for name in fields:
            found = _non_finite(getattr(value, name), f"{key}.{name}" if key else name)
            if found:
                return found
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            found = _non_finite(item, f"{key}[{i}]")
            if found:
                return found
    elif isinstance(value, float) and not math.isfinite(value):
        return key, value
    return None


def validate_scenario(scenario: Scenario, source: str = "scenario") -> None:
    """Checks values the YAML types cannot; raises ScenarioError naming the key."""

    def fail(key: str, why: str) -> None:
        raise ScenarioError(f"{source}: key '{key}': {why}")

    bad = _non_finite(scenario, "")
    if bad is not None:  # every number of a scenario is finite (no .inf bounds, no NaN)
        fail(bad[0], f"must be a finite number, got {bad[1]}")
    _check_timing(scenario, fail)
    _check_protocol_limits(scenario, fail)
    _check_arm_and_ball(scenario, fail)
    for key in _POSITIVE:
        if not _get(scenario, key) > 0:
            fail(key, f"must be > 0, got {_get(scenario, key)}")
    for key in _NON_NEGATIVE:
        if not _get(scenario, key) >= 0:
            fail(key, f"must be >= 0, got {_get(scenario, key)}")
    _check_partner(scenario, fail)
    _check_vision(scenario, fail)
    _check_goal_steps(scenario.goal_steps, fail)
    check_static_load(scenario, source)


# The MultibodyPlantConfig choices Drake accepts (AddMultibodyPlant refuses others; SAP
# is the one discrete approximation the station can use).
_CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")
_CONTACT_SURFACES = ("triangle", "polygon")


def _check_timing(scenario: Scenario, fail: Fail) -> None:
    """The control period and the plant's discrete step and solver."""
    if not 0.0 < scenario.control_period <= 1.0:
        fail("control_period", f"must be in (0, 1] s, got {scenario.control_period}")
    plant = scenario.plant_config
    if not 0.0 < plant.time_step <= scenario.control_period:
        fail("plant_config.time_step",
             f"must be in (0, control_period] s (a discrete plant), got {plant.time_step}")
    if plant.discrete_contact_approximation != "sap":
        fail("plant_config.discrete_contact_approximation",
             "must be sap (the ball's rolling coupler constraint and the fixture's pin need "
             f"the SAP solver), got '{plant.discrete_contact_approximation}'")
    if plant.contact_model not in _CONTACT_MODELS:
        fail("plant_config.contact_model",
             f"'{plant.contact_model}' is not one of {', '.join(_CONTACT_MODELS)}")
    if plant.contact_surface_representation not in _CONTACT_SURFACES:
        fail("plant_config.contact_surface_representation",
             f"'{plant.contact_surface_representation}' is not one of "
             f"{', '.join(_CONTACT_SURFACES)}")
    if not 0.0 < scenario.arm.max_tracking_error < math.inf:
        fail("arm.max_tracking_error", f"must be finite and > 0 rad, got "
             f"{scenario.arm.max_tracking_error}")
    if not 0.0 < scenario.arm.diff_ik_period <= scenario.control_period:
        period = scenario.arm.diff_ik_period
        fail("arm.diff_ik_period", f"must be in (0, control_period], got {period}")


def _check_protocol_limits(scenario: Scenario, fail: Fail) -> None:
    """xi and the wrist-force stop within the protocol's limits; the LCM bus and rates."""
    xi = scenario.command_limits.max_velocity
    if len(xi) != 3:
        fail("command_limits.max_velocity",
             f"needs 3 values [x_dot, z_dot, theta_dot], got {len(xi)}")
    for i, (name, unit) in enumerate((("x_dot", "m/s"), ("z_dot", "m/s"), ("theta_dot", "rad/s"))):
        limit = PROTOCOL_MAX_VELOCITY[i]
        if not 0.0 < xi[i] <= limit:
            fail(f"command_limits.max_velocity[{i}]",
                 f"{name} bound must be in (0, {limit:g}] {unit} (the protocol's limit), "
                 f"got {xi[i]:g}")
    force = scenario.safety.max_wrist_force
    if not 0.0 < force <= PROTOCOL_MAX_WRIST_FORCE:
        fail("safety.max_wrist_force",
             f"must be in (0, {PROTOCOL_MAX_WRIST_FORCE:g}] N (the protocol's limit), "
             f"got {force:g}")
    why = check_lcm_url(scenario.lcm.url)
    if why:
        fail("lcm.url", why)
    for key in ("command_rate", "status_rate"):
        rate = getattr(scenario.lcm, key)
        if not 0.0 < rate <= 1000.0:
            fail(f"lcm.{key}", f"must be in (0, 1000] Hz, got {rate:g}")
    _check_transport(scenario, fail)


def _check_transport(scenario: Scenario, fail: Fail) -> None:
    transport = scenario.transport
    _check_kind(transport, Transport, "transport", fail)
    if not isinstance(transport, Ros1Transport):
        return
    if not scenario.hardware:
        fail("transport", "!Ros1Transport is the robot's transport: it needs hardware: true")
    url = scenario.lcm.url
    if not (url.startswith("udpm://") and "ttl=0" in url.split("?", 1)[-1].split("&")):
        fail("lcm.url", "with !Ros1Transport must be a udpm://GROUP:PORT?ttl=0 URL: the "
             f"bridge is another process on this machine's loopback, got {url!r}")
    if transport.master_uri and not transport.master_uri.startswith("http://"):
        fail("transport.master_uri",
             f"must be an http://HOST:PORT/ URL (or empty), got {transport.master_uri!r}")
    if not transport.start_timeout > 0:
        fail("transport.start_timeout", f"must be > 0 s, got {transport.start_timeout}")


def _check_arm_and_ball(scenario: Scenario, fail: Fail) -> None:
    if scenario.arm.initial_q and len(scenario.arm.initial_q) != 7:
        fail("arm.initial_q", f"needs 7 joint angles, got {len(scenario.arm.initial_q)}")
    if not 0.0 <= scenario.arm.torso_lift <= 0.33:
        fail("arm.torso_lift", f"must be in [0, 0.33] m, got {scenario.arm.torso_lift}")
    if not 0.0 <= scenario.ball.initial_d <= 1.0:
        fail("ball.initial_d", f"must be in [0, 1], got {scenario.ball.initial_d}")
    if not abs(scenario.ball.initial_d_dot) <= 10.0:
        fail("ball.initial_d_dot", f"must be in [-10, 10] 1/s, got {scenario.ball.initial_d_dot}")


def _check_kind(value, union, key: str, fail: Fail) -> None:
    """A union field holds one of its kinds (a scenario built in Python may hold anything)."""
    if not isinstance(value, union):
        kinds = ", ".join(kind.__name__ for kind in union.__args__)
        fail(key, f"must be one of {kinds} (systems/configs.py), got {value!r}")


def _check_partner(scenario: Scenario, fail: Fail) -> None:
    human = scenario.human
    _check_kind(human.role, PartnerRole, "human.role", fail)
    if isinstance(human.role, (EqualPartner, LeaderPartner)):
        for name in ("kp", "kd"):
            if not getattr(human.role, name) >= 0:
                fail(f"human.role.{name}", f"must be >= 0, got {getattr(human.role, name)}")
    if isinstance(human.role, FollowerPartner) and not human.role.follow_time_constant > 0:
        fail("human.role.follow_time_constant",
             f"must be > 0, got {human.role.follow_time_constant}")
    if not 0.0 <= human.weight_support <= 1.0:
        fail("human.weight_support", f"must be in [0, 1], got {human.weight_support}")
    for i, interval in enumerate(human.look_away):
        if len(interval) != 2 or interval[1] < interval[0]:
            fail(f"human.look_away[{i}]", f"needs [t_start, t_end], got {interval}")


def _check_vision(scenario: Scenario, fail: Fail) -> None:
    vision = scenario.vision
    if not 0.0 <= vision.dropout_probability <= 1.0:
        fail("vision.dropout_probability", "must be in [0, 1]")
    if not 0.0 < vision.latency < vision.period:
        fail("vision.latency", f"must be in (0, vision.period), got {vision.latency}")


def _check_goal_steps(goal_steps: list[list[float]], fail: Fail) -> None:
    if not goal_steps:
        fail("goal_steps", "needs at least one [t, d_star] entry")
    for i, step in enumerate(goal_steps):
        if len(step) != 2 or not 0.0 <= step[1] <= 1.0:
            fail(f"goal_steps[{i}]", f"needs [t, d_star] with d_star in [0, 1], got {step}")
        if step[0] < 0.0:
            fail(f"goal_steps[{i}]", f"the time t must be >= 0 s, got {step[0]}")
        if i and not step[0] > goal_steps[i - 1][0]:
            fail(f"goal_steps[{i}]",
                 f"times must increase, got {step[0]} after {goal_steps[i - 1][0]}")


def check_static_load(scenario: Scenario, source: str = "scenario") -> None:
    """A simulated scenario's plank must leave the ball room to roll (ScenarioError naming
    plank.length), and a StaticLoadWarning per arm joint whose static load (the plank and
    the ball held at rest at the start pose, station/arm_load.py) exceeds its effort
    limit: that joint would run at its limit from the start. Builds the plant (pydrake),
    once per plank, ball, arm and partner setting."""
    if scenario.hardware:
        return
    import warnings

    from drake_phri.station.arm_load import static_load_warnings
    from drake_phri.station.models import ball_travel_limits

    try:
        ball_travel_limits(scenario.plank, scenario.ball)
    except ValueError as err:
        raise ScenarioError(f"{source}: key 'plank.length': {err}") from None
    for line in static_load_warnings(scenario, source):
        warnings.warn(line, StaticLoadWarning, stacklevel=3)


# Keys (section.key) whose value must be > 0, and >= 0.
_POSITIVE = (
    "plank.length", "plank.width", "plank.thickness", "plank.mass",
    "ball.radius", "ball.mass", "arm.kp",
    "plant_config.penetration_allowance", "plant_config.stiction_tolerance",
    "vision.period", "human.update_period", "human.reach_time",
)
_NON_NEGATIVE = (
    "plank.rim_height", "arm.kd", "plant_config.sap_near_rigid_threshold",
    "fixture.stiffness", "fixture.damping", "fixture.rotational_stiffness",
    "fixture.rotational_damping",
    "human.stiffness", "human.damping", "human.rotational_stiffness",
    "human.rotational_damping", "human.delay", "human.noise_std", "human.velocity_noise_std",
    "human.max_tilt", "human.seed",
    "vision.noise_std", "vision.seed", "vision.hold_time",
)


def _get(scenario: Scenario, key: str):
    value = scenario
    for name in key.split("."):
        value = getattr(value, name)
    return value
