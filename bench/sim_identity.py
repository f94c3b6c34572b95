"""The simulated trajectories before and after a speed change: write a reference, compare.

Runs the closed loop (build_closed_loop on diagrams/sim_equal_partner.yaml, as training
and trials do) for --duration s with the PD and with the passive controller and keeps
  - the closed-loop log (ClosedLoop.log: t, s, a, true_ball_state, human_force,
    safety_status, ee_pose, wrist_wrench, ball_measurement, one row per decision),
  - the plant's full state [q, v] and the human's wrench at every plant step
    (read between steps of the simulator),
  - the whole diagram's final state (every discrete and continuous state).
`--write PATH` stores them (np.savez); `--compare PATH` reruns and prints, per array,
the largest absolute difference against the stored one, and exits 1 when any exceeds
--tolerance (default 1e-9) or a shape differs.

`--forward-model PATH` wires a fitted forward model (and its monitor) into the loops and
leaves its own log arrays and states out of the comparison: compared against a
reference written without it, it shows the model changes nothing else.

Usage: .venv/bin/python bench/sim_identity.py --write out/sim_reference.npz
       .venv/bin/python bench/sim_identity.py --compare out/sim_reference.npz
       .venv/bin/python bench/sim_identity.py --compare out/sim_reference.npz \
           --forward-model runs/demo/iter_002/forward_model.npz
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")

from drake_phri.experiments.closed_loop import (  # noqa: E402
    FORWARD_MODEL_LOG_FIELDS,
    build_closed_loop,
    make_simulator,
)
from drake_phri.station.scenario import load_scenario  # noqa: E402
from drake_phri.systems import ports  # noqa: E402

CONTROLLERS = ("pd", "passive")
# The systems a forward model adds (station/forward_model_side.py): not compared.
FORWARD_MODEL_SYSTEMS = ("forward_model", "model_monitor", "hold_predicted_mean",
                         "hold_predicted_std")


def _discrete_state(loop, context) -> np.ndarray:
    """Every discrete state of the diagram in its order, the forward model's left out."""
    parts = []
    for system in loop.diagram.GetSystems():
        if system.get_name() in FORWARD_MODEL_SYSTEMS:
            continue
        sub = system.GetMyContextFromRoot(context)
        parts += [np.asarray(sub.get_discrete_state(i).value(), dtype=float)
                  for i in range(sub.num_discrete_state_groups())]
    return np.concatenate(parts)


def run(scenario_path: str, controller: str, duration: float,
        forward_model_path: str | None = None) -> dict[str, np.ndarray]:
    """The arrays of one closed-loop run, keys prefixed by the controller's name."""
    scenario = load_scenario(scenario_path)
    model = None
    if forward_model_path is not None:
        from drake_phri.learning.forward_model import ForwardModel

        model = ForwardModel.load(forward_model_path, scenario.control_period)
    loop = build_closed_loop(scenario, controller, forward_model=model)
    simulator = make_simulator(loop)
    simulator.Initialize()
    context = simulator.get_context()
    station_context = loop.station.GetMyContextFromRoot(context)
    plant_state = loop.station.GetOutputPort(ports.SIM_PLANT_STATE)
    human_wrench = loop.station.GetOutputPort(ports.SIM_HUMAN_WRENCH)
    step = scenario.plant_config.time_step
    states, wrenches = [], []
    for k in range(1, int(round(duration / step)) + 1):
        simulator.AdvanceTo(k * step)
        states.append(np.array(plant_state.Eval(station_context)))
        wrenches.append(np.array(human_wrench.Eval(station_context)))
    simulator.AdvancePendingEvents()
    log = loop.log(context, events_done=True)
    out = {f"{controller}/log/{name}": np.asarray(v, dtype=float) for name, v in log.items()
           if name not in FORWARD_MODEL_LOG_FIELDS}
    out[f"{controller}/plant_state"] = np.array(states)
    out[f"{controller}/human_wrench"] = np.array(wrenches)
    out[f"{controller}/final_discrete_state"] = _discrete_state(loop, context)
    out[f"{controller}/final_continuous_state"] = np.asarray(
        context.get_continuous_state_vector().CopyToVector(), dtype=float
    )
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="diagrams/sim_equal_partner.yaml")
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--tolerance", type=float, default=1e-9)
    parser.add_argument("--forward-model", default=None, metavar="PATH")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", metavar="PATH")
    group.add_argument("--compare", metavar="PATH")
    args = parser.parse_args()

    arrays: dict[str, np.ndarray] = {}
    for controller in CONTROLLERS:
        arrays.update(run(args.scenario, controller, args.duration, args.forward_model))
    if args.write:
        os.makedirs(os.path.dirname(os.path.abspath(args.write)), exist_ok=True)
        np.savez(args.write, **arrays)
        print(f"wrote {len(arrays)} arrays to {args.write}")
        return 0

    reference = np.load(args.compare)
    worst, failed = 0.0, False
    print(f"{'array':40s} {'shape':>12s} {'max |diff|':>12s}  bit-identical")
    for name in sorted(set(reference.files) | set(arrays)):
        if name not in reference.files or name not in arrays:
            print(f"{name:40s} missing on one side")
            failed = True
            continue
        a, b = arrays[name], reference[name]
        if a.shape != b.shape:
            print(f"{name:40s} shape {a.shape} vs reference {b.shape}")
            failed = True
            continue
        same_nan = np.array_equal(np.isnan(a), np.isnan(b))
        finite = ~np.isnan(a) & ~np.isnan(b)
        diff = float(np.max(np.abs(a[finite] - b[finite]), initial=0.0))
        identical = same_nan and np.array_equal(a[finite], b[finite])
        worst = max(worst, diff)
        failed |= not same_nan or diff > args.tolerance
        print(f"{name:40s} {str(a.shape):>12s} {diff:12.3e}  {'yes' if identical else 'NO'}")
    verdict = "FAIL" if failed else "ok"
    print(f"largest difference {worst:.3e} (tolerance {args.tolerance:g}): {verdict}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
