"""Every bad scenario value through the real CLI entry point (drake_phri.cli.main, the
`drake-phri` script): exit 2 and one line naming the file, section.key and the reason,
for run-hardware, emulate-robot and simulate, and no LCM bus opened (nothing sent)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
from pydrake.common.yaml import yaml_dump, yaml_load_data

from drake_phri import cli
from drake_phri.hardware import emulator, runner

HARDWARE = Path(__file__).resolve().parents[2] / "diagrams" / "hardware_pr2.yaml"
ALL = ("run-hardware", "emulate-robot", "simulate")
HARDWARE_ONLY = ("run-hardware", "emulate-robot")  # the lcm: checks of the hardware loader

# (section.key to set, its value, the message after "key '...': " (a regex), commands)
CASES = [
    ("command_limits.max_velocity", [0.1, 0.1, 0.5],
     r"key 'command_limits.max_velocity\[2\]': theta_dot bound must be in \(0, 0.25\] rad/s "
     r"\(the protocol's limit\), got 0.5", ALL),
    ("command_limits.max_velocity", [0.3, 0.1, 0.2],
     r"key 'command_limits.max_velocity\[0\]': x_dot bound .* got 0.3", ALL),
    ("command_limits.max_velocity", [0.1, float("inf"), 0.2],
     r"key 'command_limits.max_velocity\[1\]': must be a finite number, got inf", ALL),
    ("command_limits.max_velocity", [0.1, -0.1, 0.2],
     r"key 'command_limits.max_velocity\[1\]': z_dot bound must be in \(0, 0.25\]", ALL),
    ("command_limits.max_velocity", [0.1, 0.1],
     r"key 'command_limits.max_velocity': needs 3 values", ALL),
    ("command_limits.max_velocity", "fast",
     r"key 'command_limits.max_velocity': must be a list, got str 'fast'", ALL),
    ("safety.max_wrist_force", 1e9,
     r"key 'safety.max_wrist_force': must be in \(0, 150\] N \(the protocol's limit\), "
     r"got 1e\+09", ALL),
    ("safety.max_wrist_force", float("nan"),
     r"key 'safety.max_wrist_force': must be a finite number, got nan", ALL),
    ("safety.max_wrist_force", 0.0, r"key 'safety.max_wrist_force': must be in \(0, 150\]", ALL),
    ("safety.max_wrist_force", "sixty",
     r"key 'safety.max_wrist_force': must be a number, got str 'sixty'", ALL),
    ("lcm.url", "udpm://not-an-address",
     r"key 'lcm.url': 'not-an-address' in 'udpm://not-an-address' is not an IPv4 address", ALL),
    ("lcm.url", "udpm://10.0.0.7:20185?ttl=0",
     r"key 'lcm.url': 10.0.0.7 in '.*' is not a multicast address", ALL),
    ("lcm.url", "udpm://239.241.129.92?ttl=0", r"key 'lcm.url': '.*' names no port", ALL),
    ("lcm.url", "udpm://239.241.129.92:70000?ttl=0",
     r"key 'lcm.url': port '70000' in '.*' must be an integer in 1..65535", ALL),
    ("lcm.url", "udpm://239.241.129.92:20185?ttl=-1",
     r"key 'lcm.url': ttl '-1' in '.*' must be an integer in 0..255", ALL),
    ("lcm.url", "udpm://239.241.129.92:20185?ttl=256",
     r"key 'lcm.url': ttl '256' .* must be an integer in 0..255", ALL),
    ("lcm.url", "udpm://239.241.129.92:20185?ttl=0&tll=1",
     r"key 'lcm.url': unknown option 'tll'", ALL),
    ("lcm.url", "tcpq://localhost:7700", r"key 'lcm.url': needs udpm://GROUP:PORT", ALL),
    ("lcm.command_rate", 50.0, r"key 'lcm.command_rate': must be >= 100 Hz", HARDWARE_ONLY),
    ("lcm.command_rate", 1e6, r"key 'lcm.command_rate': must be in \(0, 1000\] Hz", ALL),
    ("lcm.silence_timeout", float("inf"),
     r"key 'lcm.silence_timeout': must be a finite number, got inf", ALL),
    ("control_period", float("inf"), r"key 'control_period': must be a finite number", ALL),
    ("control_period", 30.0, r"key 'control_period': must be in \(0, 1\] s, got 30", ALL),
    ("plant_config.time_step", 0.0,
     r"key 'plant_config.time_step': must be in \(0, control_period\]", ALL),
    ("plant_config.time_step", 0.5, r"key 'plant_config.time_step': must be in", ALL),
    ("plant_config.time_step", float("inf"),
     r"key 'plant_config.time_step': must be a finite number, got inf", ALL),
    ("plant_config.discrete_contact_approximation", "tamsi",
     r"key 'plant_config.discrete_contact_approximation': must be sap \(the ball's rolling "
     r"coupler constraint .* got 'tamsi'", ALL),
    ("time_step", 0.01, r"key 'time_step': is now plant_config.time_step", ALL),
    ("human.role", "equal", r"key 'human.role': must be a tagged mapping, one of !NoPartner, "
     r".*\(e.g. `role: !EqualPartner \{\}`\), got str 'equal'", ALL),
    ("vision.velocity_estimator", "kalman", r"key 'vision.velocity_estimator': was removed: "
     r"d_dot is the raw finite difference", ALL),
    ("goal_steps", [[float("nan"), 0.5]],
     r"key 'goal_steps\[0\]\[0\]': must be a finite number, got nan", ALL),
    ("goal_steps", [[0.0, 1.5]], r"key 'goal_steps\[0\]': needs \[t, d_star\] with d_star", ALL),
    ("goal_steps", [[0.0, 0.5], [0.0, 0.3]], r"key 'goal_steps\[1\]': times must increase", ALL),
    ("plank.lenght", 1.2, r"key 'plank.lenght': is not a scenario key \(the keys of plank: "
     r"length, width", ALL),
    ("plank", 3, r"key 'plank': must be a mapping of PlankConfig keys, got int 3", ALL),
    ("human.stiffness", -600.0, r"key 'human.stiffness': must be >= 0, got -600", ALL),
    ("vision.latency", 0.5, r"key 'vision.latency': must be in \(0, vision.period\)", ALL),
    ("human.seed", 1.5, r"key 'human.seed': must be an integer, got float 1.5", ALL),
    ("random_seed", 0, r"key 'random_seed': is not a scenario key", ALL),
]


def _set(data: dict, key: str, value) -> None:
    *sections, name = key.split(".")
    for section in sections:
        data = data.setdefault(section, {})
    data[name] = value


def _bad_file(tmp_path: Path, key: str, value) -> Path:
    data = yaml_load_data(HARDWARE.read_text())  # keeps a tag (!EqualPartner) as "_tag"
    _set(data, key, value)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml_dump(data))
    return path


@pytest.fixture
def no_bus(monkeypatch):
    """Fails the test if run-hardware or emulate-robot opens an LCM bus."""
    opened = []

    def refuse(url="", *args):
        opened.append(url)
        raise AssertionError(f"an LCM bus was opened ({url}) for a bad input")

    monkeypatch.setattr(runner, "DrakeLcm", refuse)
    monkeypatch.setattr(emulator, "DrakeLcm", refuse)
    return opened


def _argv(command: str, path: Path) -> list[str]:
    if command == "run-hardware":
        return [command, "--controller", "ball_pd", "--scenario", str(path), "--duration", "1"]
    if command == "emulate-robot":
        return [command, "--scenario", str(path), "--duration", "1"]
    return [command, "--scenario", str(path), "--duration", "0.5"]


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("key,value,message,command", [
    pytest.param(k, v, m, c, id=f"{c}-{k}-{i}")
    for i, (k, v, m, commands) in enumerate(CASES) for c in commands
])
def test_a_bad_scenario_value_exits_2_with_one_line_naming_file_key_and_reason(
    tmp_path, capsys, no_bus, key, value, message, command
):
    path = _bad_file(tmp_path, key, value)
    capsys.readouterr()
    assert cli.main(_argv(command, path)) == 2
    captured = capsys.readouterr()
    line = _one_line(captured.err)
    prefix = f"drake-phri {command}: {path}: "
    assert line.startswith(prefix), line
    assert re.match(message, line[len(prefix):]), line
    assert captured.out == ""
    assert no_bus == []


def test_the_shipped_hardware_scenario_passes_the_same_checks(tmp_path):
    """The base of the table is a good file: each case fails for its one change only."""
    from drake_phri.hardware.hardware_station import load_hardware_scenario

    path = tmp_path / "good.yaml"
    path.write_text(yaml_dump(yaml_load_data(HARDWARE.read_text())))
    assert load_hardware_scenario(path).lcm.url == "udpm://239.241.129.92:20185?ttl=0"


@pytest.mark.parametrize("command", HARDWARE_ONLY)
@pytest.mark.parametrize("url,reason", [
    ("udpm://not-an-address", "is not an IPv4 address"),
    ("udpm://239.241.129.92:20185?ttl=x", "ttl 'x'"),
    ("", "needs udpm://GROUP:PORT"),
])
def test_a_bad_lcm_url_option_exits_2_naming_the_option(capsys, no_bus, command, url, reason):
    argv = _argv(command, HARDWARE) + ["--lcm-url", url]
    assert cli.main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(f"drake-phri {command}: --lcm-url: ") and reason in line, line
    assert no_bus == []


@pytest.mark.parametrize("command", HARDWARE_ONLY)
def test_the_reported_url_exits_2_as_a_process(tmp_path, command):
    """The issue's case as a real process: `udpm://not-an-address` made run-hardware exit
    4 (after waiting for a robot) and emulate-robot print an LCM error and exit 0."""
    path = _bad_file(tmp_path, "lcm.url", "udpm://not-an-address")
    done = subprocess.run(
        [sys.executable, "-m", "drake_phri.cli", *_argv(command, path)],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )
    assert done.returncode == 2, done.stderr
    line = _one_line(done.stderr)
    assert f"{path}: key 'lcm.url': 'not-an-address'" in line
