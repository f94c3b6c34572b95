"""RunResult: how a run-hardware loop on the robot ended, and the line that says so."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from drake_phri.station.scenario import Scenario


@dataclass
class RunResult:
    """How a run on the robot ended."""

    outcome: str  # done | robot_silent | no_robot | force_stop | interrupted | terminated | error
    t_end: float  # s, controller clock
    decisions: int  # rows logged
    log_path: Path
    silent_at: float = float("nan")  # s, when the silence was noticed
    silence: float = float("nan")  # s without a valid status at that time
    error: str = ""  # outcome "error": what was raised
    waiting: bool = False  # it ended while waiting for the first status: nothing was sent

    def describe(self, scenario: Scenario) -> str:
        """One line: the outcome, when, what was sent on the way out, where the log is."""
        if self.waiting and self.outcome in ("interrupted", "terminated"):
            signal_name = "Ctrl-C" if self.outcome == "interrupted" else "SIGTERM"
            return (
                f"{self.outcome} ({signal_name}) while waiting for the first robot status; "
                f"nothing was sent; log {self.log_path}"
            )
        lcm = scenario.lcm
        at = f"t = {self.t_end:.2f} s"
        logged = f"{self.decisions} decisions logged to {self.log_path}"
        stopped = f"zero twists sent; {logged}"
        lines = {
            "no_robot": (
                f"no valid robot status on {lcm.status_channel} and {lcm.wrench_channel} "
                f"within {lcm.first_status_timeout:g} s (lcm.first_status_timeout); is the "
                f"robot (or emulate-robot) running on {lcm.url}?"
            ),
            "robot_silent": (
                f"robot status went stale at t = {self.silent_at:.2f} s: no valid message on "
                f"{lcm.status_channel}/{lcm.wrench_channel} for {self.silence:.2f} s "
                f"(lcm.silence_timeout = {lcm.silence_timeout:g} s); {stopped}"
            ),
            "interrupted": f"interrupted at {at}; {stopped}",
            "terminated": f"terminated (SIGTERM) at {at}; {stopped}",
            "force_stop": (
                f"the wrist force exceeded safety.max_wrist_force "
                f"({scenario.safety.max_wrist_force:g} N): FORCE_STOP latched, zero commands "
                f"from then on, ran to {at}; {logged}"
            ),
            "error": f"error at {at} ({self.error}); {stopped}",
        }
        return lines.get(self.outcome, f"done, {logged}")
