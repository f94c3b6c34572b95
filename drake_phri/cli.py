"""`drake-phri` command line.

Each subcommand lives in its own module, which provides
`add_arguments(parser: argparse.ArgumentParser) -> None` and
`main(args: argparse.Namespace) -> int`. Only the chosen subcommand's module is
imported, so `drake-phri --help` stays fast and a broken subcommand cannot break the
others.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Before NumPy loads: NumPy and SciPy ship separate OpenBLAS thread pools, and switching
# between them costs ~10 ms per call; our matrices are small, so one thread is faster.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("drake_phri.experiments.simulate", "run the simulated closed loop"),
    "render-diagram": ("drake_phri.experiments.render", "render diagrams as SVG (graphviz)"),
    "train": ("drake_phri.experiments.train", "run Algorithm 1 (GP Q-learning)"),
    "evaluate": ("drake_phri.experiments.evaluate", "evaluate a policy against baselines"),
    "reproduce": ("drake_phri.experiments.reproduce", "reproduce the paper's experiments"),
    "emulate-robot": ("drake_phri.hardware.emulator", "simulated PR2 behind the LCM protocol"),
    "emulate-pr2": (
        "drake_phri.hardware.fake_pr2",
        "simulated PR2 behind its own ROS 1 topics (a dry run)",
    ),
    "run-hardware": ("drake_phri.hardware.runner", "run a policy against the LCM robot"),
    "log-to-bag": ("drake_phri.hardware.log_to_bag", "a run-hardware log as a ROS bag"),
    "validate-scenario": (
        "drake_phri.station.scenario_check",
        "check scenario files; the arm's static load against its effort limits",
    ),
}


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-phri",
        description="Sensorimotor RL for physical human-robot interaction on Drake.",
    )
    width = max(map(len, COMMANDS)) + 2
    lines = "\n".join(f"  {name:{width}s}{text}" for name, (_, text) in COMMANDS.items())
    parser.epilog = "commands:\n" + lines
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument("command", choices=sorted(COMMANDS), metavar="command")
    return parser


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("drake_phri")
    except PackageNotFoundError:
        return "unknown (not installed)"


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Every option's help ends with its default, "(default: ...)", unless the help already
    says it or there is none to show (a required option, a flag, a default of None: the
    help says what leaving it out does)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            "default" in text
            or action.required
            or action.default in (None, False, argparse.SUPPRESS)
            or not action.option_strings
        ):
            return text
        return f"{text} (default: %(default)s)"


def make_parser(name: str, module) -> argparse.ArgumentParser:
    """The parser of subcommand `name` (its module's add_arguments)."""
    parser = argparse.ArgumentParser(
        prog=f"drake-phri {name}", description=COMMANDS[name][1], formatter_class=HelpFormatter
    )
    module.add_arguments(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        _top_parser().parse_args(argv)  # prints help or a usage error, exits
        return 2
    name = argv[0]
    module_name, _ = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name == module_name:
            print(f"drake-phri {name}: not available in this version", file=sys.stderr)
            return 2
        raise
    args = make_parser(name, module).parse_args(argv[1:])
    return int(module.main(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
