"""`drake-phri render-diagram`: draw the simulated station's Diagram as SVG (graphviz).

  drake-phri render-diagram                       # -> diagrams/sim_station.svg
  drake-phri render-diagram --max-depth 2 --output /tmp/station.svg
  drake-phri render-diagram --diagram closed_loop --scenario diagrams/sim_equal_partner.yaml
                                                  # -> diagrams/closed_loop.svg

Needs graphviz's `dot` on the PATH (apt-get install -y graphviz).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path


def render_svg(dot_source: str, output: str | Path) -> Path:
    """Runs `dot -Tsvg` on a graphviz source and writes the SVG atomically."""
    dot = shutil.which("dot")
    if dot is None:
        raise RuntimeError(
            "graphviz 'dot' not found on PATH; install it (apt-get install -y graphviz)"
        )
    result = subprocess.run(
        [dot, "-Tsvg"], input=dot_source.encode(), capture_output=True, check=False
    )
    if result.returncode != 0:
        raise RuntimeError(f"dot failed: {result.stderr.decode(errors='replace').strip()}")
    from drake_phri.learning.artifacts import atomic_write_bytes

    output = Path(output)
    atomic_write_bytes(output, result.stdout)
    return output


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="diagrams/sim_default.yaml", help="scenario YAML")
    parser.add_argument(
        "--diagram",
        choices=("station", "closed_loop"),
        default="station",
        help="the simulated station alone, or the closed loop around it",
    )
    parser.add_argument(
        "--controller",
        choices=("passive", "pd"),
        default="pd",
        help="the closed loop's controller (with --diagram closed_loop)",
    )
    parser.add_argument(
        "--output",
        default=None,
        help="SVG file to write (default: diagrams/sim_station.svg or diagrams/closed_loop.svg)",
    )
    parser.add_argument("--max-depth", type=int, default=1, help="nesting depth drawn")


def main(args: argparse.Namespace) -> int:
    from drake_phri.station.scenario import ScenarioError, load_scenario
    from drake_phri.station.sim_station import make_sim_station

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as err:
        print(f"drake-phri render-diagram: {err}", file=sys.stderr)
        return 2
    if args.diagram == "closed_loop":
        from drake_phri.experiments.closed_loop import build_closed_loop

        diagram = build_closed_loop(scenario, args.controller).diagram
        output = args.output or "diagrams/closed_loop.svg"
    else:
        diagram = make_sim_station(scenario)
        output = args.output or "diagrams/sim_station.svg"
    try:
        path = render_svg(diagram.GetGraphvizString(max_depth=args.max_depth), output)
    except RuntimeError as err:
        print(f"drake-phri render-diagram: {err}", file=sys.stderr)
        return 1
    print(f"wrote {path}")
    return 0
