"""The `drake-phri` command line: every option of every subcommand has help and shows its
default; scenario names resolve against the package's diagrams/ from any folder."""

import argparse
import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from drake_phri import cli
from drake_phri.station.scenario import (
    DIAGRAMS_DIR,
    ScenarioError,
    load_scenario,
    resolve_scenario_path,
)


def _parsers():
    for name, (module_name, _) in cli.COMMANDS.items():
        yield name, cli.make_parser(name, importlib.import_module(module_name))


def _options(parser: argparse.ArgumentParser):
    return [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]


def _problems(parser: argparse.ArgumentParser) -> tuple[list[str], list[str]]:
    """(options without help, options whose formatted help does not show their default)."""
    formatter = parser._get_formatter()
    missing, hidden = [], []
    for action in _options(parser):
        option = "/".join(action.option_strings) or action.dest
        if not (action.help or "").strip():
            missing.append(option)
            continue
        has_default = not (action.required or action.default in (None, False))
        shown = formatter._expand_help(action)
        if has_default and "default" not in shown:
            hidden.append(f"{option} (default {action.default!r}): {shown!r}")
    return missing, hidden


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_option_has_help_and_shows_its_default(name):
    parser = cli.make_parser(name, importlib.import_module(cli.COMMANDS[name][0]))
    missing, hidden = _problems(parser)
    assert not missing, f"drake-phri {name}: options without help: {missing}"
    assert not hidden, f"drake-phri {name}: defaults not shown: {hidden}"


def test_the_walk_covers_every_subcommand_and_catches_a_missing_help():
    """The check above is not vacuous: it sees every subcommand's options, reports an
    option without help, and the formatter appends a default the help does not state."""
    names = {name for name, parser in _parsers() if _options(parser)}
    assert names == set(cli.COMMANDS)
    parser = argparse.ArgumentParser(formatter_class=cli.HelpFormatter)
    parser.add_argument("--quiet", type=int, default=3)
    parser.add_argument("--n", type=int, default=3, help="how many")
    parser.add_argument("--k", type=int, default=3, help="how many (default: three)")
    assert _problems(parser) == (["--quiet"], [])
    text = " ".join(parser.format_help().split())
    assert "how many (default: 3)" in text and "(default: three) (default" not in text


def test_scenario_names_resolve_against_the_package_diagrams(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert not Path("diagrams/sim_default.yaml").exists()
    for name in ("diagrams/sim_default.yaml", "sim_default.yaml", "sim_default"):
        assert resolve_scenario_path(name) == DIAGRAMS_DIR / "sim_default.yaml"
        assert load_scenario(name).name == "sim_default"
    assert type(load_scenario("sim_equal_partner").human.role).__name__ == "EqualPartner"
    # A file in the current folder wins over the package's of the same name.
    (tmp_path / "sim_default.yaml").write_text("name: local\n")
    assert load_scenario("sim_default.yaml").name == "local"
    with pytest.raises(ScenarioError, match="scenario file not found: no_such"):
        load_scenario("no_such")
    with pytest.raises(ScenarioError, match="scenario file not found"):
        load_scenario("other/sim_default.yaml")  # only bare names go to diagrams/


def test_the_default_scenario_works_outside_the_repository(tmp_path):
    """`drake-phri simulate` with its default (relative) scenario, run from an empty folder;
    its --log lands in that folder."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-m", "drake_phri.cli", "simulate", "--duration", "0.25",
         "--log", "log.npz"],
        capture_output=True, text=True, timeout=180, cwd=tmp_path, env=env,
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "log.npz").is_file()
