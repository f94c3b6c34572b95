"""Scenario: what a station (simulated or hardware) and its surroundings are made of.

A scenario is a tree of dataclasses (station/scenario_schema.py) loaded from YAML with
`pydrake.common.yaml.yaml_load_typed`, in the style of Drake's examples/hardware_sim.
Every field has a default, so a YAML file only lists what it changes. A choice among
kinds is a tagged mapping (`role: !EqualPartner {}`, systems/configs.py). An unknown or
mistyped key, or a bad value, is one ScenarioError that names the file and the key:
the file's text is checked first (station/scenario_yaml.py), then its values
(station/scenario_validation.py).

Units: SI (m, kg, s, rad, N). Ball positions d are scaled to [0, 1] along the plank
(0 at the robot's grip, 1 at the human's grip), as in docs/architecture.md.
"""

from __future__ import annotations

import typing
from pathlib import Path

# The schema and the checks, importable from here (the modules the commands import).
from drake_phri.station.scenario_schema import (  # noqa: F401
    PROTOCOL_MAX_VELOCITY,
    PROTOCOL_MAX_WRIST_FORCE,
    ArmConfig,
    BallConfig,
    CommandLimits,
    FixtureConfig,
    HumanPartnerConfig,
    LcmConfig,
    LcmTransport,
    PlankConfig,
    Ros1Transport,
    SafetyConfig,
    Scenario,
    ScenarioError,
    VisionConfig,
    schema_fields,
    union_kinds,
)
from drake_phri.station.scenario_validation import (  # noqa: F401
    StaticLoadWarning,
    check_lcm_url,
    validate_scenario,
)
from drake_phri.station.scenario_yaml import TAG, check_scenario_types, check_yaml_file

# The scenario files shipped with the package: diagrams/ at the repository root (the
# package is installed editable from its checkout; models/ is found the same way).
DIAGRAMS_DIR = Path(__file__).resolve().parents[2] / "diagrams"


def resolve_scenario_path(path: str | Path) -> Path:
    """The scenario file `path` names: the path itself if it exists; else, for a relative
    path, the same path under the repository root (so the default
    'diagrams/sim_default.yaml' works from any folder), or a bare name ('sim_default' or
    'sim_default.yaml') in the package's diagrams/. Returns `path` unchanged when none
    exists (load_scenario then reports it not found)."""
    path = Path(path)
    if path.is_file() or path.is_absolute():
        return path
    candidates = [DIAGRAMS_DIR.parent / path]
    if path.parent == Path("."):
        name = path.name if path.suffix in (".yaml", ".yml") else path.name + ".yaml"
        candidates.append(DIAGRAMS_DIR / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    return path


def load_scenario(path: str | Path) -> Scenario:
    """Loads a Scenario from a YAML file (a path, or a name resolved by
    resolve_scenario_path); unknown keys and bad values are one ScenarioError naming the
    file and the key."""
    from pydrake.common.yaml import yaml_load_typed

    path = resolve_scenario_path(path)
    if not path.is_file():
        where = f" (nor {DIAGRAMS_DIR}/{path.name})" if not path.is_absolute() else ""
        raise ScenarioError(f"scenario file not found: {path}{where}")
    data = check_yaml_file(path)
    if data is not None:
        check_scenario_types(data, source=str(path))
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path), defaults=Scenario())
    except (RuntimeError, ValueError, TypeError, AssertionError) as err:
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ScenarioError(f"{path}: {first_line}") from err
    validate_scenario(scenario, source=str(path))
    return scenario


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Writes a scenario as YAML (all fields), atomically (artifacts.atomic_write_bytes)."""
    from pydrake.common.yaml import yaml_dump_typed

    from drake_phri.learning.artifacts import atomic_write_bytes

    atomic_write_bytes(path, yaml_dump_typed(scenario).encode("utf-8"))


def scenario_to_dict(scenario: Scenario) -> dict:
    """A plain-dict copy (for JSON metadata): every field, a union's value as a mapping
    with its kind under TAG ({"_tag": "!EqualPartner", "kp": 0.175, "kd": 0.175})."""
    return _plain(scenario, Scenario)


def _plain(value, schema) -> typing.Any:
    if union_kinds(schema):
        return {TAG: "!" + type(value).__name__, **_plain(value, type(value))}
    if typing.get_origin(schema) is list:
        (item,) = typing.get_args(schema)
        return [_plain(x, item) for x in value]
    fields = schema_fields(schema)
    if fields is None:
        return value
    return {name: _plain(getattr(value, name), typ) for name, typ in fields.items()}
