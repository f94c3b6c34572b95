"""Shared helpers for the simulated-station tests: run a station, sample its outputs."""

from __future__ import annotations

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import Simulator

from drake_phri.station import models
from drake_phri.station.scenario import Scenario
from drake_phri.station.sim_station import make_sim_station


def run_station(
    scenario: Scenario, command, duration: float, sample_period: float = 0.05
) -> dict[str, np.ndarray]:
    """Simulates the station under a constant command; samples every sample_period.

    Returns t, ee_pose (rows [x, z, theta]), plank_yrpy (rows [y, roll, yaw] of the
    plank's robot grip, from the plant's body poses), wrist_wrench, true_ball_state,
    clamped (the arm controller's clamped command at the end).
    """
    station = make_sim_station(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("ee_velocity_command").FixValue(context, np.asarray(command, float))
    plant = station.GetSubsystemByName("plant")
    plank = int(plant.GetBodyByName(models.PLANK_BODY).index())
    out = {k: [] for k in ("t", "ee_pose", "plank_yrpy", "wrist_wrench", "true_ball_state")}
    for t in np.arange(0.0, duration + 1e-9, sample_period):
        simulator.AdvanceTo(t)
        X = station.GetOutputPort("sim_body_poses").Eval(context)[plank]
        rpy = RollPitchYaw(X.rotation()).vector()
        out["t"].append(t)
        out["ee_pose"].append(station.GetOutputPort("ee_pose").Eval(context).copy())
        out["plank_yrpy"].append([X.translation()[1], rpy[0], rpy[2]])
        out["wrist_wrench"].append(station.GetOutputPort("wrist_wrench").Eval(context).copy())
        out["true_ball_state"].append(
            station.GetOutputPort("true_ball_state").Eval(context).copy()
        )
    result = {k: np.array(v) for k, v in out.items()}
    controller = station.GetSubsystemByName("arm_controller")
    result["clamped"] = np.array(
        controller.GetOutputPort("clamped_command").Eval(controller.GetMyContextFromRoot(context))
    )
    return result


def window_velocities(t: np.ndarray, x: np.ndarray, start: float, window: float) -> np.ndarray:
    """Mean velocities (x[j + k] - x[j]) / window over consecutive windows from `start`."""
    dt = t[1] - t[0]
    k = int(round(window / dt))
    j0 = int(round(start / dt))
    return np.array([(x[j + k] - x[j]) / window for j in range(j0, len(t) - k, k)])
