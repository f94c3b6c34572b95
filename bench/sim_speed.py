"""Simulation speed: the simulated station vs a bare plant, 20 s simulated, same run.

Rows (each the median wall time of --repeats runs; diagram build time not counted):
  bare plant        the station's MultibodyPlant alone (arm, plank, ball, coupler, SAP,
                    same time step), arm held by constant counterbalance torques: no
                    controllers, no Python systems (the peer)
  station, no fixture   make_sim_station, fixture off, constant command
  station (default)     make_sim_station(sim_default.yaml): fixture on, constant command
  station, dt 0.002     the default station at a 2 ms plant step
  full closed loop      build_closed_loop(sim_equal_partner.yaml, "pd"): station + human
                        partner + vision + SensorimotorState + PD + SafetyFilter + logger,
                        goal step 0.3 -> 0.7 (the diagram that training and trials run)
Prints the real-time factor (simulated s / wall s), the wall-time ratio to the bare
plant, and the same from this process's CPU time (less sensitive to other processes
sharing the cores). Targets: the default station >= 10x real time; the full closed loop
>= 20x real time and its wall time within 3x of the bare plant's in the same run.
--breakdown adds one more closed-loop run with a timer around each Python callback
that runs per plant step (the time inside them, so the wall time of that run is not
comparable); --floor the same loop with the work of those callbacks taken out (what
the C++ systems, the Simulator and the calls themselves cost); --floor --reads adds
the floors whose callbacks still read their inputs and write their outputs, without and
with the IK's plant query (what any Python implementation of these ports costs before
its arithmetic).

Usage: .venv/bin/python bench/sim_speed.py [--duration 20] [--repeats 3] [--breakdown]
       [--floor [--reads]]
"""

from __future__ import annotations

import argparse
import collections
import copy
import functools
import os
import statistics
import time

import numpy as np

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")

from pydrake.systems.analysis import Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402

from drake_phri.experiments.closed_loop import build_closed_loop, make_simulator  # noqa: E402
from drake_phri.station.scenario import Scenario, load_scenario  # noqa: E402
from drake_phri.station.sim_plant import add_plant_and_models  # noqa: E402
from drake_phri.station.sim_station import make_sim_station  # noqa: E402
from drake_phri.systems import ports  # noqa: E402

# x +0.08 m, z -0.04 m, theta +0.2 rad over 20 s: stays in the arm's workspace.
COMMAND = np.array([0.004, -0.002, 0.01])
TARGET_RTF = 10.0  # the default station
LOOP_TARGET_RTF = 20.0  # the full closed loop
LOOP_TARGET_PEER_RATIO = 3.0  # the full closed loop's wall time / the bare plant's


def bare_plant(scenario: Scenario):
    builder = DiagramBuilder()
    sim = add_plant_and_models(builder, scenario)
    diagram = builder.Build()

    def prepare(context):
        plant_context = sim.plant.GetMyMutableContextFromRoot(context)
        sim.plant.get_actuation_input_port(sim.arm).FixValue(plant_context, np.zeros(7))
        tau_g = sim.plant.CalcGravityGeneralizedForces(plant_context)
        tau = np.zeros_like(tau_g)
        tau[:7] = -tau_g[:7]  # the arm joints come first in the velocity vector
        sim.plant.get_applied_generalized_force_input_port().FixValue(plant_context, tau)

    return diagram, prepare


def station(scenario: Scenario):
    diagram = make_sim_station(scenario)

    def prepare(context):
        diagram.GetInputPort(ports.EE_VELOCITY_COMMAND).FixValue(context, COMMAND)

    return diagram, prepare


def closed_loop(scenario: Scenario):
    loop = build_closed_loop(scenario, "pd", goal_steps=[[0.0, 0.3], [5.0, 0.7]])
    return loop, None


def time_run(build, scenario: Scenario, duration: float) -> tuple[float, float]:
    """(wall s, CPU s of this process) to simulate `duration` s."""
    system, prepare = build(scenario)
    if prepare is None:  # a ClosedLoop: its own simulator set-up
        simulator = make_simulator(system)
    else:
        simulator = Simulator(system)
        prepare(simulator.get_mutable_context())
    simulator.Initialize()
    wall, cpu = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - wall, time.process_time() - cpu


def breakdown(scenario: Scenario, duration: float) -> None:
    """One closed-loop run with a timer around every Python callback that runs per
    plant step (and the IK solve inside the arm controller); prints each one's total
    and per call. Calls nest: the arm controller's update includes the safety filter's
    command, which it reads, and that the F/T sensor's reading."""
    from drake_phri.station import cartesian_velocity_controller as cvc
    from drake_phri.station import diff_ik
    from drake_phri.station import wrist_wrench_sensor as wws
    from drake_phri.systems import human_partner as hp
    from drake_phri.systems import safety_filter as sf

    total: collections.Counter = collections.Counter()
    calls: collections.Counter = collections.Counter()
    patched = []

    def timed(owner, name: str, label: str) -> None:
        original = getattr(owner, name)
        patched.append((owner, name, original))

        @functools.wraps(original)
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                total[label] += time.perf_counter() - start
                calls[label] += 1

        setattr(owner, name, wrapper)

    # (owner, method, label, nested inside another row)
    rows = [
        (cvc.CartesianVelocityController, "_update", "arm controller: update (diff IK)", False),
        (diff_ik.DifferentialIk, "solve", "  in it: the IK solve", True),
        (diff_ik, "DoDifferentialInverseKinematics", "    in that: Drake's QP", True),
        (sf.SafetyFilter, "_calc_evaluation", "  in it: safety filter command", True),
        (wws.WristWrenchSensor, "_calc", "    in that: F/T sensor", True),
        (hp.HumanPartner, "_update", "human partner: update", False),
        (hp.HumanPartner, "_calc_spatial_force", "human partner: force", False),
        (sf.SafetyFilter, "_update", "safety filter: update", False),
    ]
    for owner, name, label, _ in rows:
        timed(owner, name, label)
    try:
        loop = build_closed_loop(scenario, "pd", goal_steps=[[0.0, 0.3], [5.0, 0.7]])
        simulator = make_simulator(loop)
        simulator.Initialize()
        wall = time.perf_counter()
        simulator.AdvanceTo(duration)
        wall = time.perf_counter() - wall
    finally:
        for owner, name, original in reversed(patched):
            setattr(owner, name, original)
    print(f"\nbreakdown of one full closed-loop run ({wall:.2f} wall s with the timers):")
    print(f"{'callback':38s}{'s':>8s}{'calls':>8s}{'us/call':>10s}{'share':>8s}")
    outer = 0.0
    for _, _, label, nested in rows:
        outer += 0.0 if nested else total[label]
        print(
            f"{label:38s}{total[label]:8.3f}{calls[label]:8d}"
            f"{total[label] / max(calls[label], 1) * 1e6:10.1f}{total[label] / wall:8.0%}"
        )
    rest = wall - outer
    label = "the rest (C++, Python call overhead)"
    print(f"{label:38s}{rest:8.3f}{'':18s}{rest / wall:8.0%}")
    print("(calls 0: not in the loop; Drake's QP runs only where a joint bound binds)")


FLOOR_KINDS = ("none", "reads", "kinematics")


def floor(scenario: Scenario, duration: float, repeats: int, keep: str = "none") -> float:
    """CPU s of the full closed loop with the work of every per-plant-step Python
    callback taken out (the arm controller and the partner hold still, the partner's
    force is zero, the safety filter passes a zero command, the F/T sensor reads zero).
    keep="none": the callbacks do nothing, so this is what the diagram's C++ systems, the
    Simulator and the calls cost on their own. keep="reads": each callback still reads
    every input port it reads in the loop and makes one write of its state or output (a
    lower bound for any Python implementation of these ports, before any arithmetic).
    keep="kinematics": as "reads", and the arm controller also sets its plant's positions
    and computes the tool's Jacobian and pose (the IK's one unavoidable plant query). The
    physics differs (nothing moves but the ball), so each is a floor, not a configuration."""
    if keep not in FLOOR_KINDS:
        raise ValueError(f"floor: keep must be one of {FLOOR_KINDS}, got {keep!r}")
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.tree import JacobianWrtVariable

    from drake_phri.station import cartesian_velocity_controller as cvc
    from drake_phri.station import wrist_wrench_sensor as wws
    from drake_phri.systems import human_partner as hp
    from drake_phri.systems import safety_filter as sf

    zero3, zero6 = np.zeros(3), np.zeros(6)
    reads = keep != "none"

    def arm_update(self, context, state):
        if not reads:
            return
        self._command.Eval(context)
        self._measured.Eval(context)
        xd = context.get_discrete_state().get_value(self._xd)
        if keep == "kinematics":
            self._plant.SetPositions(self._context, xd[: self._n])
            self._plant.CalcJacobianSpatialVelocity(
                self._context, JacobianWrtVariable.kV, self._frame, zero3, self._world, self._world
            )
            self._frame.CalcPoseInWorld(self._context)
        state.get_mutable_value(self._xd)[:] = xd

    def partner_update(self, context, state):
        if not reads:
            return
        self._ball.Eval(context)
        if self._goal.HasValue(context):
            self._goal.Eval(context)
        state.get_mutable_value(self._hand)[:] = context.get_discrete_state().get_value(
            self._hand
        )

    def partner_force(self, context, output):
        if reads:
            self._body_poses.Eval(context)[self._body]
            self._body_velocities.Eval(context)[self._body]
        self._force.F_Bq_W = SpatialForce.Zero()
        output.set_value([self._force])

    def safety_update(self, context, state):
        if reads:
            self._evaluation.Eval(context)
            state.get_mutable_vector(self._state).SetAtIndex(0, 0.0)

    def safety_evaluation(self, context, value):
        if reads:
            self._wrench.Eval(context)
            self._action.Eval(context)
            self._age.HasValue(context)
        value.set_value((zero3, sf.SafetyStatus.OK))

    def wrench(self, context, out):
        if reads:
            self.get_input_port(0).Eval(context)[self._index]
        out.SetFromVector(zero6)

    noops = [
        (cvc.CartesianVelocityController, "_update", arm_update),
        (hp.HumanPartner, "_update", partner_update),
        (hp.HumanPartner, "_calc_spatial_force", partner_force),
        (sf.SafetyFilter, "_update", safety_update),
        (sf.SafetyFilter, "_calc_evaluation", safety_evaluation),
        (wws.WristWrenchSensor, "_calc", wrench),
    ]
    originals = [(owner, name, getattr(owner, name)) for owner, name, _ in noops]
    for owner, name, noop in noops:
        setattr(owner, name, noop)
    try:
        return min(time_run(closed_loop, scenario, duration)[1] for _ in range(repeats))
    finally:
        for owner, name, original in originals:
            setattr(owner, name, original)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="diagrams/sim_default.yaml")
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--loop-scenario", default="diagrams/sim_equal_partner.yaml")
    parser.add_argument("--breakdown", action="store_true", help="time each Python callback")
    parser.add_argument(
        "--floor", action="store_true", help="the loop with its per-step Python work taken out"
    )
    parser.add_argument(
        "--reads",
        action="store_true",
        help="with --floor: the floors that keep the callbacks' reads (and the IK's plant query)",
    )
    args = parser.parse_args()

    default = load_scenario(args.scenario)
    no_fixture = copy.deepcopy(default)
    no_fixture.fixture.enabled = False
    fine_step = copy.deepcopy(default)
    fine_step.plant_config.time_step = 0.002
    rows = [
        ("bare plant (peer)", bare_plant, default),
        ("station, no fixture", station, no_fixture),
        ("station (default)", station, default),
        ("station, dt 0.002", station, fine_step),
        ("full closed loop", closed_loop, load_scenario(args.loop_scenario)),
    ]
    print(
        f"simulated {args.duration:g} s, plant step {default.plant_config.time_step:g} s, "
        f"diff IK {default.arm.diff_ik_period:g} s, median of {args.repeats}, "
        f"command {COMMAND.tolist()}"
    )
    header = ["configuration", "wall s", "x real time", "wall/peer", "CPU s", "x (CPU)"]
    print(f"{header[0]:22s}" + "".join(f"{h:>12s}" for h in header[1:]))
    peer = None
    results = {}
    for name, build, scenario in rows:
        runs = [time_run(build, scenario, args.duration) for _ in range(args.repeats)]
        wall = statistics.median(r[0] for r in runs)
        cpu = statistics.median(r[1] for r in runs)
        peer = peer or wall
        results[name] = wall
        results[name + " cpu"] = cpu
        cells = [wall, args.duration / wall, wall / peer, cpu, args.duration / cpu]
        print(f"{name:22s}" + "".join(f"{c:12.2f}" for c in cells))
    rtf = args.duration / results["station (default)"]
    verdict = "met" if rtf >= TARGET_RTF else "NOT met"
    print(f"target: station (default) >= {TARGET_RTF:g}x real time (wall): {verdict} ({rtf:.1f}x)")
    rtf = args.duration / results["full closed loop"]
    verdict = "met" if rtf >= LOOP_TARGET_RTF else "NOT met"
    print(
        f"target: full closed loop >= {LOOP_TARGET_RTF:g}x real time (wall): {verdict} "
        f"({rtf:.1f}x)"
    )
    ratio = results["full closed loop"] / peer
    verdict = "met" if ratio <= LOOP_TARGET_PEER_RATIO else "NOT met"
    print(
        f"target: full closed loop wall <= {LOOP_TARGET_PEER_RATIO:g}x the bare plant's "
        f"(same run): {verdict} ({ratio:.2f}x)"
    )
    print(f"load average during the run: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if args.floor:
        labels = {
            "none": "floor (per-step Python work taken out)",
            "reads": "floor keeping the callbacks' reads and writes",
            "kinematics": "  and the IK's Jacobian and pose",
        }
        for keep in FLOOR_KINDS if args.reads else ("none",):
            cpu = floor(load_scenario(args.loop_scenario), args.duration, args.repeats, keep)
            print(
                f"{labels[keep]}: {cpu:.2f} CPU s, "
                f"{cpu / results['bare plant (peer) cpu']:.2f}x the bare plant's CPU s"
            )
    if args.breakdown:
        breakdown(load_scenario(args.loop_scenario), args.duration)


if __name__ == "__main__":
    main()
