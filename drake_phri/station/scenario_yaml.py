"""A scenario file's text, checked before yaml_load_typed reads it: one YAML mapping
without repeated keys, every key a key of the schema and every value of its type.

yaml_load_typed would report most of these too, but without the key's place in the
tree (or, for a repeated key, not at all); here each is one ScenarioError naming the
file and the key as section.key (list entries as [i]).
"""

from __future__ import annotations

import typing
from pathlib import Path

from drake_phri.station.scenario_schema import Scenario, ScenarioError, schema_fields, union_kinds

# Keys the schema has renamed or moved: an old file names them.
MOVED_KEYS = {
    "time_step": "plant_config.time_step",
    "human.kp": "human.role.kp (role: !EqualPartner {kp: ...} or !LeaderPartner)",
    "human.kd": "human.role.kd (role: !EqualPartner {kd: ...} or !LeaderPartner)",
    "human.follow_time_constant": "human.role.follow_time_constant (role: !FollowerPartner)",
}
# Keys the schema no longer has: an old file names them, and why they went.
REMOVED_KEYS = {
    name: "was removed: d_dot is the raw finite difference of the vision's samples; the "
          "Kalman filter and the smoothing measured no better (docs/baselines.md, \"The "
          "vision's velocity estimate\")"
    for name in ("vision.velocity_estimator", "vision.velocity_smoothing",
                 "vision.kalman_acceleration_std", "vision.kalman_initial_velocity_std")
}

TAG = "_tag"  # a tagged mapping's tag ("!EqualPartner"), as pydrake's yaml_load_data keeps it


def check_yaml_file(path: Path) -> dict | None:
    """The file's YAML mapping (None for an empty file; a tagged mapping keeps its tag
    under TAG); ScenarioError naming the file (and line) unless it is UTF-8 text holding
    one YAML mapping without repeated keys (PyYAML lets a repeated key silently win)."""
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            if key in seen:
                line = key_node.start_mark.line + 1
                raise ScenarioError(
                    f"{path}: line {line}: key '{key}' repeated (first at line {seen[key]})"
                )
            seen[key] = key_node.start_mark.line + 1
        return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)

    def tagged(loader, suffix, node):
        if not isinstance(node, yaml.MappingNode):
            line = node.start_mark.line + 1
            raise ScenarioError(f"{path}: line {line}: the tag !{suffix} must tag a mapping "
                                f"(write !{suffix} {{}} for one with every default)")
        return {**mapping(loader, node, deep=True), TAG: "!" + suffix}

    _Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    _Loader.add_multi_constructor("!", tagged)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}: not a text (UTF-8) YAML file") from None
    try:
        data = yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        what = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ScenarioError(f"{path}: YAML syntax error at {where}{what}") from None
    if data is not None and not isinstance(data, dict):
        raise ScenarioError(f"{path}: must hold a mapping of scenario keys, got "
                            f"{type(data).__name__}")
    return data


def _describe(value) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, (dict, list)):
        return f"a {'mapping' if isinstance(value, dict) else 'list'}"
    return f"{type(value).__name__} {value!r}"


def _is_number(value) -> bool:
    """An int or float (not a bool), or a string yaml_load_typed reads as a float (PyYAML,
    YAML 1.1, reads 1e9 without a dot as a string; Drake's parser reads it as 1e9)."""
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, float)):
        return True
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return False
        return True
    return False


_TYPE_WORDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}


def check_scenario_types(data: dict, source: str = "scenario", schema=None, key: str = "") -> None:
    """ScenarioError naming the key (section.key, list entries as [i]) of the first entry
    of a parsed scenario file that is not a key of the schema or not of its type: a
    mapping for a section, a tagged mapping of one of its kinds for a union, a list for
    a list, a number, an integer, a string, a bool."""
    schema = Scenario if schema is None else schema

    def fail(where: str, why: str) -> None:
        raise ScenarioError(f"{source}: key '{where}': {why}")

    if not isinstance(data, dict):
        fail(key, f"must be a mapping of {schema.__name__} keys, got {_describe(data)}")
    types = schema_fields(schema)
    for name, value in data.items():
        where = f"{key}.{name}" if key else str(name)
        if name not in types:
            if where in MOVED_KEYS:
                fail(where, f"is now {MOVED_KEYS[where]}")
            if where in REMOVED_KEYS:
                fail(where, REMOVED_KEYS[where])
            keys = ", ".join(types) or "none"
            fail(where, f"is not a scenario key (the keys of {key or 'a scenario'}: {keys})")
        _check_type(value, types[name], where, source, fail)


def _check_union(value, kinds: tuple[type, ...], where: str, source: str, fail) -> None:
    """A union's value: a mapping tagged with one of its kinds (untagged: the first)."""
    names = [kind.__name__ for kind in kinds]
    if not isinstance(value, dict):
        # An old file's string choice ('equal', 'follower'): name the kind it meant.
        text = str(value).replace("_", "").lower()
        guess = next((n for n in names if text and n.lower().startswith(text)), names[0])
        fail(where, f"must be a tagged mapping, one of {', '.join('!' + n for n in names)} "
                    f"(e.g. `{where.rsplit('.', 1)[-1]}: !{guess} {{}}`), got {_describe(value)}")
    tag = value.get(TAG, "!" + names[0])
    if tag[1:] not in names:
        fail(where, f"{tag} is not one of {', '.join('!' + n for n in names)}")
    kind = kinds[names.index(tag[1:])]
    check_scenario_types({k: v for k, v in value.items() if k != TAG}, source, kind, where)


def _check_type(value, typ, where: str, source: str, fail) -> None:
    if union_kinds(typ):
        _check_union(value, union_kinds(typ), where, source, fail)
        return
    if isinstance(value, dict) and TAG in value:
        fail(where, f"takes no tag, got {value[TAG]}")
    if schema_fields(typ) is not None:
        check_scenario_types(value, source, typ, where)
        return
    if typing.get_origin(typ) is list:
        if not isinstance(value, list):
            fail(where, f"must be a list, got {_describe(value)}")
        (item,) = typing.get_args(typ)
        for i, entry in enumerate(value):
            _check_type(entry, item, f"{where}[{i}]", source, fail)
        return
    if typ is float:
        ok = _is_number(value)
    elif typ is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif typ in (bool, str):
        ok = isinstance(value, typ)
    else:  # (no other field types today; yaml_load_typed checks whatever they are)
        return
    if not ok:
        fail(where, f"must be {_TYPE_WORDS[typ]}, got {_describe(value)}")
