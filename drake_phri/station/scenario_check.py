"""`drake-phri validate-scenario`: load scenario files and report what the arm must hold.

  drake-phri validate-scenario sim_equal_partner my_long_plank.yaml

Each file is loaded as every command loads it (load_scenario: types, ranges, the
validate_scenario checks). For a simulated scenario it prints, per arm joint, the static
load (arm_load.static_load: the plank and the ball held at rest at the start pose, the
worst over the ball's travel, N m) against the joint's effort limit, and a warning line
(stderr) for each joint whose static load exceeds its limit. Exit 0 when every file is
valid (1 with --strict when a warning was printed), 2 when one is not.
"""

from __future__ import annotations

import argparse
import sys
import warnings


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenarios", nargs="+", metavar="SCENARIO",
        help="scenario YAML: a path, or a name in the package's diagrams/ (sim_equal_partner)",
    )
    parser.add_argument(
        "--strict", action="store_true", help="exit 1 when a static-load warning is printed"
    )


def load_table(scenario) -> str:
    """Per arm joint: static load (N m), effort limit (N m) and their ratio (%)."""
    from drake_phri.station import models
    from drake_phri.station.arm_load import static_load

    tau, limits = static_load(scenario)
    lines = [f"  {'joint':24s}{'static N m':>12s}{'limit N m':>11s}{'share':>8s}"]
    for name, t, limit in zip(models.ARM_JOINTS, tau, limits, strict=True):
        lines.append(f"  {name:24s}{abs(t):12.2f}{limit:11.1f}{abs(t) / limit:8.0%}")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    from drake_phri.station.scenario import ScenarioError, StaticLoadWarning, load_scenario

    status = 0
    warned = False
    for path in args.scenarios:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", StaticLoadWarning)
            try:
                scenario = load_scenario(path)
            except ScenarioError as err:
                print(f"drake-phri validate-scenario: {err}", file=sys.stderr)
                status = 2
                continue
        print(f"{path}: valid ({'hardware' if scenario.hardware else 'simulated'})")
        if not scenario.hardware:
            print("static load at the start pose (ball anywhere on the plank):")
            print(load_table(scenario))
        for w in caught:
            if issubclass(w.category, StaticLoadWarning):
                print(f"warning: {w.message}", file=sys.stderr)
                warned = True
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if status == 0 and warned and args.strict:
        return 1
    return status
