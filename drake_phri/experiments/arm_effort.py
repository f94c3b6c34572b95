"""ArmEffortRecorder: the arm's motor torques at every plant step of a simulated closed
loop, and the per-joint fraction of time at the effort limit (simulate's --log, evaluate's
"arm_saturation")."""

from __future__ import annotations

import numpy as np


class ArmEffortRecorder:
    """A Simulator monitor that records the arm's motor torques at every plant step.

    Row j is the plant step from t_j = j time_step: "arm_effort_requested" (7, N m) the
    torque the arm's controller asked of the plant in it (the joint controller's output,
    less the partner's support share where a partner carries one:
    sim_station.add_partner_support_offset), "arm_effort" (7, N m) the actuation the plant
    applied (its net actuation, clamped at the URDF effort limits). arrays() adds
    "arm_effort_limit" (7) and "arm_saturation" (7): per joint the fraction of the steps,
    i.e. of the simulated time, with the applied torque at its limit
    (arm_load.saturation_fraction). Joint order: models.ARM_JOINTS. Recording reads
    outputs only; the simulation is the same with or without it.
    """

    def __init__(self, loop, time_step: float) -> None:
        from drake_phri.station import models
        from drake_phri.station.arm_load import arm_effort_limits
        from drake_phri.station.sim_station import ARM_TORQUE_WITH_SUPPORT, JOINT_CONTROLLER

        self._station = loop.station
        self._plant = loop.station.GetSubsystemByName("plant")
        # the system whose output is the plant's actuation input
        name = (ARM_TORQUE_WITH_SUPPORT if self._station.HasSubsystemNamed(
            ARM_TORQUE_WITH_SUPPORT) else JOINT_CONTROLLER)
        self._controller = loop.station.GetSubsystemByName(name)
        arm = self._plant.GetModelInstanceByName(models.ARM_MODEL)
        self._applied = self._plant.get_net_actuation_output_port(arm)
        self._requested = self._controller.get_output_port(0)
        self.limits = arm_effort_limits(self._plant, arm)
        self._h = float(time_step)
        self._last_step = -1
        self.t: list[float] = []
        self.requested: list[np.ndarray] = []
        self.applied: list[np.ndarray] = []

    def attach(self, simulator) -> None:
        """Installs the recorder as `simulator`'s monitor (before Initialize)."""
        simulator.set_monitor(self)

    def __call__(self, root_context):
        from pydrake.systems.framework import EventStatus

        t = root_context.get_time()
        k = int(round(t / self._h))
        # At t = k h the plant's step from k h is still to come (events at t are handled
        # at the start of the next Simulator step): what its actuation input reads now is
        # what that step uses, and its sampled net actuation is what step k - 1 applied.
        if k > self._last_step and abs(t - k * self._h) <= 1e-6 * self._h:
            controller_context = self._controller.GetMyContextFromRoot(root_context)
            plant_context = self._plant.GetMyContextFromRoot(root_context)
            if k >= 1:
                self.applied.append(np.array(self._applied.Eval(plant_context)))
            self.t.append(k * self._h)
            self.requested.append(np.array(self._requested.Eval(controller_context)))
            self._last_step = k
        return EventStatus.Succeeded()

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded steps (those the plant took) and the per-joint saturation."""
        from drake_phri.station.arm_load import saturation_fraction

        n = len(self.applied)
        applied = np.array(self.applied).reshape(n, len(self.limits))
        return {
            "arm_effort_t": np.array(self.t[:n]),
            "arm_effort_requested": np.array(self.requested[:n]).reshape(n, len(self.limits)),
            "arm_effort": applied,
            "arm_effort_limit": self.limits.copy(),
            "arm_saturation": saturation_fraction(applied, self.limits),
        }
