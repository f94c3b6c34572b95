"""systems/ports.py is docs/architecture.md's station ports table, and the simulated
station exports every sim-only name it holds."""

import re
from pathlib import Path

from drake_phri.station.scenario import load_scenario
from drake_phri.station.sim_station import make_sim_station
from drake_phri.systems import ports

REPO = Path(__file__).resolve().parents[2]


def test_the_ports_are_the_station_ports_table():
    text = (REPO / "docs" / "architecture.md").read_text()
    table = text[text.index("## Station ports") :].split("\n\n")[0]
    rows = re.findall(r"^\| `(\w+)` \| (in|out) \| \d+ \|", table, re.M)
    assert rows == [(name, "in") for name in ports.STATION_INPUTS] + [
        (name, "out") for name in ports.STATION_OUTPUTS
    ]


def test_the_sim_station_exports_every_sim_only_name():
    # a partner: the station has its sim_goal input
    station = make_sim_station(load_scenario(REPO / "diagrams" / "sim_equal_partner.yaml"))
    sim_only = [v for k, v in vars(ports).items() if k.startswith(("SIM_", "TRUE_"))]
    assert len(sim_only) == 7
    for name in sim_only:
        assert name.startswith(("sim_", "true_")), name
        assert station.HasOutputPort(name) or station.HasInputPort(name), name
    assert station.HasInputPort(ports.SIM_GOAL)
    for name in ports.STATION_INPUTS:
        assert station.HasInputPort(name), name
    for name in ports.STATION_OUTPUTS:
        assert station.HasOutputPort(name), name
