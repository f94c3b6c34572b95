"""docs/hardware_protocol.md's message tables match the codec (lcm_messages) and the LCM
types: field names, LCM types and array lengths, entry names and order, ranges, encoded
sizes, fingerprints, channel defaults. The page is what a robot-side bridge is written
from, so it must not drift from the code silently."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from drake import lcmt_force_torque, lcmt_robot_state

from drake_phri.hardware import lcm_messages as m
from drake_phri.station.scenario import LcmConfig

DOC = Path(__file__).resolve().parents[2] / "docs" / "hardware_protocol.md"

# section heading name -> (channel key of LcmConfig, LCM type, entry names, entry bounds)
MESSAGES = {
    "Command": ("command_channel", lcmt_robot_state, m.TWIST_NAMES, None),
    "Status": ("status_channel", lcmt_robot_state, m.POSE_NAMES, m.POSE_BOUNDS),
    "Wrench": ("wrench_channel", lcmt_force_torque, None, None),
    "Ball": (
        "ball_channel",
        lcmt_robot_state,
        m.BALL_NAMES,
        (m.BALL_D_BOUNDS, (-m.MAX_BALL_SPEED, m.MAX_BALL_SPEED), None),
    ),
}
ENCODERS = {
    "Command": lambda: m.encode_twist_command(0, [0, 0, 0]),
    "Status": lambda: m.encode_robot_status(0, [0, 0, 0]),
    "Wrench": lambda: m.encode_wrist_wrench(0, [0] * 6),
    "Ball": lambda: m.encode_ball_measurement(0, [0, 0, 0]),
}


def _sections(text: str) -> dict[str, tuple[str, str, str]]:
    """'### Name: `CHANNEL` (type)' -> (channel, type, the section's text)."""
    pattern = re.compile(r"^### (\w+): `(\w+)` \((\w+)\)$", re.M)
    heads = list(pattern.finditer(text))
    out = {}
    for i, head in enumerate(heads):
        end = heads[i + 1].start() if i + 1 < len(heads) else text.index("\n## ", head.end())
        out[head.group(1)] = (head.group(2), head.group(3), text[head.end() : end])
    return out


def _tables(section: str) -> list[list[list[str]]]:
    """Markdown tables of a section: rows of cells, header row first, rule row dropped."""
    tables, current = [], []
    for line in section.splitlines() + [""]:
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= {"-", ":"} for c in cells):
                current.append(cells)
        elif current:
            tables.append(current)
            current = []
    return tables


def _table(section: str, first_header: str) -> list[list[str]]:
    found = [t for t in _tables(section) if t[0][0] == first_header]
    assert len(found) == 1, f"expected one table headed '{first_header}'"
    return found[0][1:]


def _code(cell: str) -> str:
    match = re.fullmatch(r"`([^`]+)`", cell)
    assert match, f"expected a `name`, got {cell!r}"
    return match.group(1)


def _number(text: str) -> float:
    text = text.strip().replace("pi", str(math.pi))
    if "/" in text:
        num, den = text.split("/")
        return float(num) / float(den)
    return float(text)


def _range(cell: str) -> tuple[float, float] | None:
    match = re.search(r"\[([^,\]]+), ([^\]]+)\]", cell)
    if match is None or "xi" in cell:
        return None
    return _number(match.group(1)), _number(match.group(2))


def _lcm_fields(lcm_type, count: int | None) -> list[tuple[str, str]]:
    """(name, 'type' or 'type[n]') of each field, from the LCM type itself."""
    fields = []
    for name, typename, dims in zip(
        lcm_type.__slots__, lcm_type.__typenames__, lcm_type.__dimensions__, strict=True
    ):
        fields.append((name, typename if dims is None else f"{typename}[{count}]"))
    return fields


def check_fields(sections, name: str) -> None:
    _, lcm_type, names, _ = MESSAGES[name]
    rows = _table(sections[name][2], "field")
    documented = [(_code(row[0]), row[1]) for row in rows]
    assert documented == _lcm_fields(lcm_type, len(names) if names else None)
    if names is not None:
        values = {_code(row[0]): row[2] for row in rows}
        assert values["num_joints"] == str(len(names))
        listed = re.fullmatch(r"`\[(.*)\]`", values["joint_name"])
        assert listed, values["joint_name"]
        assert [n.strip().strip('"') for n in listed.group(1).split(",")] == list(names)
    else:  # lcmt_force_torque: the ranges are in the field table
        for row in rows[1:]:
            bound = m.MAX_FORCE if _code(row[0]).startswith("f") else m.MAX_TORQUE
            assert _range(row[2]) == (-bound, bound), row


def check_entries(sections, name: str) -> None:
    _, _, names, bounds = MESSAGES[name]
    rows = _table(sections[name][2], "entry")
    assert [_code(row[0]) for row in rows] == list(names)
    for i, row in enumerate(rows):
        want = bounds[i] if bounds is not None else None
        got = _range(row[2])
        if want is None:
            assert got is None, row
        else:
            assert got == pytest.approx(want, abs=1e-4), row
    if name == "Ball":
        assert rows[2][2] == "0 or 1"


def check_size(sections, name: str) -> None:
    match = re.search(r"Encoded size: (\d+) bytes", sections[name][2])
    assert match, name
    assert int(match.group(1)) == len(ENCODERS[name]())


def check_page(text: str) -> None:
    """Every check of this file on the page's text."""
    sections = _sections(text)
    assert set(sections) == set(MESSAGES)
    defaults = LcmConfig()
    for name, (channel_key, lcm_type, names, _) in MESSAGES.items():
        channel, type_name, _ = sections[name]
        assert channel == getattr(defaults, channel_key), name
        assert type_name == lcm_type.__name__, name
        check_fields(sections, name)
        if names is not None:
            check_entries(sections, name)
        check_size(sections, name)
    for lcm_type in (lcmt_robot_state, lcmt_force_torque):
        fingerprint = lcm_type._get_packed_fingerprint().hex()
        assert f"`{fingerprint}` ({lcm_type.__name__})" in text
    rows = _table(text[text.index("## Channels") :], "channel (default)")
    for row in rows:
        channel, key = re.fullmatch(r"`(\w+)` \(`(\w+)`\)", row[0]).groups()
        assert getattr(defaults, key) == channel
        section = next(s for s in sections.values() if s[0] == channel)
        assert _code(row[2]) == section[1]
    assert len(rows) == len(MESSAGES)


@pytest.fixture(scope="module")
def sections():
    return _sections(DOC.read_text())


@pytest.mark.parametrize("name", sorted(MESSAGES))
def test_the_field_table_matches_the_lcm_type_and_the_codec(sections, name):
    check_fields(sections, name)


@pytest.mark.parametrize("name", ["Command", "Status", "Ball"])
def test_the_entry_table_matches_the_codec_names_order_and_ranges(sections, name):
    check_entries(sections, name)


@pytest.mark.parametrize("name", sorted(MESSAGES))
def test_the_encoded_size_is_the_codec_s(sections, name):
    check_size(sections, name)


def test_the_whole_page_channels_types_and_fingerprints():
    check_page(DOC.read_text())


DRIFTS = {
    "entry renamed": ('`["x", "z", "theta"]`', '`["x", "z", "pitch"]`'),
    "entries reordered": ('| `d` | 1 |', '| `dd` | 1 |'),
    "range changed": ("| `d_dot` | 1/s | [-10, 10] |", "| `d_dot` | 1/s | [-5, 5] |"),
    "type changed": ("| `num_joints` | int16_t | 3 |", "| `num_joints` | int32_t | 3 |"),
    "length changed": ("| `joint_position` | float[3] |", "| `joint_position` | float[4] |"),
    "wrench bound": ("| `tz` | double | torque about the sensor's z, N m, in [-100, 100] |",
                     "| `tz` | double | torque about the sensor's z, N m, in [-10, 10] |"),
    "size": ("Encoded size: 64 bytes.", "Encoded size: 60 bytes."),
    "channel": ("`PHRI_ROBOT_STATUS` (`status_channel`)", "`PHRI_STATUS` (`status_channel`)"),
}


@pytest.mark.parametrize("what", sorted(DRIFTS))
def test_a_page_that_drifts_from_the_codec_fails_the_checks(what):
    old, new = DRIFTS[what]
    text = DOC.read_text()
    assert old in text, what
    with pytest.raises((AssertionError, StopIteration)):
        check_page(text.replace(old, new, 1))
