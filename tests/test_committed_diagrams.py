"""The committed diagram SVGs show the Diagrams the code builds: the same systems (names
and classes) and ports. Regenerate them with `make diagrams` when this fails."""

import re
import shutil
from pathlib import Path

import pytest

from drake_phri import cli

ROOT = Path(__file__).resolve().parents[1]
# (committed file, render-diagram arguments): the Makefile's `diagrams` target
DIAGRAMS = [
    ("diagrams/sim_station.svg", ["--scenario", "diagrams/sim_default.yaml"]),
    ("diagrams/closed_loop.svg", ["--diagram", "closed_loop", "--controller", "pd",
                                  "--scenario", "diagrams/sim_equal_partner.yaml"]),
]


def svg_labels(text: str) -> set[str]:
    """Every text label of a graphviz SVG (system names, classes, port names)."""
    return {re.sub(r"<[^>]*>", "", t) for t in re.findall(r"<text[^>]*>[^<]*</text>", text)}


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz 'dot' not installed")
@pytest.mark.parametrize("committed,args", DIAGRAMS, ids=[d[0] for d in DIAGRAMS])
def test_committed_svg_matches_the_built_diagram(committed, args, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    fresh = tmp_path / "fresh.svg"
    assert cli.main(["render-diagram", *args, "--output", str(fresh)]) == 0
    want, have = svg_labels(fresh.read_text()), svg_labels((ROOT / committed).read_text())
    assert any(label.startswith("name=") for label in want)
    missing, stale = sorted(want - have), sorted(have - want)
    assert not missing and not stale, (
        f"{committed} is stale (run `make diagrams`): missing {missing}, no longer built {stale}"
    )


def test_labels_of_a_stale_svg_differ():
    """The comparison sees a renamed system (the check can fail)."""
    text = (ROOT / DIAGRAMS[0][0]).read_text()
    renamed = text.replace("name=plant<", "name=old_plant<")
    assert svg_labels(renamed) != svg_labels(text)
