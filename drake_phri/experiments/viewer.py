"""Meshcat servers of drake_phri's commands: on localhost unless asked otherwise.

Drake's Meshcat listens on every interface by default (MeshcatParams.host = "*"), while
it prints a localhost URL: anyone on the network could then watch or drive the viewer.
`start_meshcat` binds localhost; `--meshcat-host 0.0.0.0` (simulate) opens it on purpose.

The human partner's figure (systems/partner_figure.py), drawn beside the station's
MeshcatVisualizer, live and in a recording: `attach_partner_figure` (simulate uses it).
The forward model's predicted ball and its 2-sigma band (systems/predicted_ball_band.py)
is in the closed loop's diagram when it has a model
(station/forward_model_side.add_predicted_ball_band).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from drake_phri.systems import ports

if TYPE_CHECKING:
    from pydrake.geometry import Meshcat
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import Context, Diagram, EventStatus

    from drake_phri.experiments.closed_loop import ClosedLoop
    from drake_phri.systems.partner_figure import PartnerFigure

DEFAULT_HOST = "localhost"


def start_meshcat(host: str = DEFAULT_HOST, port: int | None = None) -> Meshcat:
    """A pydrake Meshcat listening on `host` (a name or address; "*" = every interface)
    and `port` (None = the first free one from 7000)."""
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams()
    params.host = host
    if port is not None:
        params.port = int(port)
    return Meshcat(params)


# sim_station.add_visualization's publish period: the Simulator stops at these times.
VISUALIZER_PERIOD = 1 / 32  # s


def make_partner_figure(
    station: Diagram, meshcat: Meshcat, publish_period: float = VISUALIZER_PERIOD
) -> PartnerFigure | None:
    """A PartnerFigure (systems/partner_figure.py) drawing the sim station's human partner
    at its grip (the HumanPartner "human_partner": its plank body and grip frame), or None
    when the station has no partner (scenario.human.role NoPartner, or the hardware station)."""
    from drake_phri.systems.partner_figure import PartnerFigure

    if not station.HasSubsystemNamed("human_partner"):
        return None
    human = station.GetSubsystemByName("human_partner")
    return PartnerFigure(
        meshcat, human.body_index, human.X_BG, human.X_WG_start, publish_period=publish_period
    )


class PartnerFigureMonitor:
    """A Simulator monitor that draws a PartnerFigure beside a built closed loop.

    build_closed_loop builds its diagram itself, so the figure is not one of its
    systems: it keeps its own context. At every multiple of the figure's publish period
    (the station's MeshcatVisualizer publishes then too, so the Simulator stops there)
    the monitor sets the figure's `body_poses` input to the station's `sim_body_poses`,
    sets the figure's context time to the simulation's and forces its publish: the
    figure is drawn from the same state as the visualizer's frame, and recorded at the
    same time. It reads outputs only. `then` (optional) is another monitor, called
    first (e.g. arm_effort.ArmEffortRecorder); its status is returned.
    """

    def __init__(
        self,
        figure: PartnerFigure,
        station: Diagram,
        then: Callable[[Context], EventStatus] | None = None,
    ) -> None:
        self.figure = figure
        self._station = station
        self._poses = station.GetOutputPort(ports.SIM_BODY_POSES)
        self._context = figure.CreateDefaultContext()
        self._input = figure.GetInputPort("body_poses")
        self._then = then
        self._last = -1
        self.draws = 0

    def __call__(self, root_context: Context) -> EventStatus:
        from pydrake.systems.framework import EventStatus

        status = self._then(root_context) if self._then is not None else EventStatus.Succeeded()
        t = root_context.get_time()
        period = self.figure.publish_period
        k = int(round(t / period))
        if k > self._last and abs(t - k * period) <= 1e-9 * max(1.0, t):
            station_context = self._station.GetMyContextFromRoot(root_context)
            self._input.FixValue(self._context, self._poses.Eval(station_context))
            self._context.SetTime(t)
            self.figure.ForcedPublish(self._context)
            self._last = k
            self.draws += 1
        return status


def attach_partner_figure(
    simulator: Simulator,
    loop: ClosedLoop,
    meshcat: Meshcat,
    then: Callable[[Context], EventStatus] | None = None,
) -> PartnerFigureMonitor | None:
    """Draws the closed loop's human partner in `meshcat` while `simulator` runs (a
    PartnerFigureMonitor installed as its monitor, before Initialize) and points
    Meshcat's camera at the scene (frame_scene). Returns the monitor, or None when the
    loop's station has no partner (the simulator's monitor is then `then`, if given)."""
    figure = make_partner_figure(loop.station, meshcat)
    if figure is None:
        if then is not None:
            simulator.set_monitor(then)
        return None
    monitor = PartnerFigureMonitor(figure, loop.station, then=then)
    simulator.set_monitor(monitor)
    frame_scene(meshcat, figure.feet[0])
    return monitor


def frame_scene(meshcat: Meshcat, partner_x: float) -> None:
    """Meshcat's camera on the robot (at the origin), the plank and the partner (feet at
    x = partner_x): from the robot's right (world -y), a little above the plank."""
    import numpy as np

    target = np.array([0.5 * partner_x, 0.19, 0.85])
    meshcat.SetCameraPose(target + [-0.15, -2.5, 0.5], target)

