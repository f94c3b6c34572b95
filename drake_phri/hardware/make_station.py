"""make_station(scenario): the simulated or the hardware station, with the same ports.

Both export the station ports of docs/architecture.md (`ee_velocity_command` in; `ee_pose`,
`wrist_wrench`, `ball_measurement` out); the simulated one adds sim-only ports with a
`true_` or `sim_` prefix (see drake_phri/station/sim_station.py). It lives here, above
both stations, so that drake_phri/station/ never imports drake_phri/hardware/.
"""

from __future__ import annotations

from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram

from drake_phri.station.scenario import Scenario


def make_station(scenario: Scenario, meshcat: Meshcat | None = None, lcm=None) -> Diagram:
    """Builds the station that scenario.hardware picks.

    meshcat: shows the simulated station (ignored by the hardware station).
    lcm: the DrakeLcm the hardware station talks on (None: from scenario.lcm.url).
    """
    if scenario.hardware:
        # Imported here, so each side needs only its own modules.
        from drake_phri.hardware.hardware_station import make_hardware_station

        return make_hardware_station(scenario, lcm=lcm)
    from drake_phri.station.sim_station import make_sim_station

    return make_sim_station(scenario, meshcat=meshcat)
