"""Writes the notebooks of this folder with nbformat, and executes them with nbclient so
that they are stored with their outputs (figures included) and read on a code host.

    .venv/bin/python notebooks/build_notebooks.py             # build and execute all
    .venv/bin/python notebooks/build_notebooks.py --no-execute  # sources only
    make notebooks                                            # the same as the first

The cells are written here, so that a change is a reviewable diff; tests/test_notebooks.py
fails when a stored notebook's cells differ from this script's or it has no outputs, and
executes each one.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

SETUP = """\
import os
import sys
from pathlib import Path

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices: one thread is faster
# The repository root (the notebooks run from notebooks/ or from the root).
REPO = Path.cwd().parent if Path.cwd().name == "notebooks" else Path.cwd()
OUT = REPO / "out" / "notebooks"
OUT.mkdir(parents=True, exist_ok=True)

import numpy as np
import matplotlib.pyplot as plt
%matplotlib inline
"""


def nb(cells: list[tuple[str, str]]) -> nbformat.NotebookNode:
    book = new_notebook()
    book.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                   "language": "python"}
    book.metadata["language_info"] = {"name": "python"}
    for kind, text in cells:
        text = text.strip("\n")
        book.cells.append(new_markdown_cell(text) if kind == "md" else new_code_cell(text))
    return book


SIMULATE = [
    ("md", """
# 01 Simulate and visualize

The simulated station of drake_phri: a PR2-like 7-DOF arm holds one end of a plank, a
simulated human partner (role `equal`) holds the other end, and a ball rolls on the plank.
Here the robot runs the PD baseline through the closed loop
(goal -> SensorimotorState -> controller -> SafetyFilter -> station) for a goal step of
the ball position d from 0.3 to 0.7 (d = 0 at the robot's grip, 1 at the human's).
"""),
    ("code", SETUP),
    ("code", """
from drake_phri.experiments.closed_loop import build_closed_loop, simulate_closed_loop
from drake_phri.station.scenario import load_scenario
from drake_phri.systems.configs import role_name

scenario = load_scenario(REPO / "diagrams" / "sim_equal_partner.yaml")
scenario.goal_steps = [[0.0, 0.3], [2.0, 0.7]]  # step at t = 2 s
print(scenario.name, "| human:", role_name(scenario.human.role), "| control period:",
      scenario.control_period, "s")
"""),
    ("md", """
Build the closed loop with the PD baseline and simulate 10 s. The log holds one row per
control period: time, the state s = [x, z, theta, delta_d, d, d_dot, tau], the action
a = [x_dot, z_dot, theta_dot] decided from it, and the true ball state.
"""),
    ("code", """
loop = build_closed_loop(scenario, "pd")
simulator, log = simulate_closed_loop(loop, 10.0)
print({k: v.shape for k, v in log.items()})
"""),
    ("code", """
t, s = log["t"], log["s"]
goal = np.where(t < 2.0, 0.3, 0.7)
fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
ax[0].plot(t, log["true_ball_state"][:, 0], label="d (true)")
ax[0].plot(t, s[:, 4], ".", ms=3, label="d (vision)")
ax[0].step(t, goal, "k--", where="post", label="goal d*")
ax[0].set_ylabel("d"); ax[0].legend()
ax[1].plot(t[1:], s[1:, 6]); ax[1].set_ylabel("tau (N m)")
ax[2].step(t, log["a"], where="post"); ax[2].set_ylabel("action")
ax[2].legend(["x_dot", "z_dot", "theta_dot"]); ax[2].set_xlabel("t (s)")
plt.show()
"""),
    ("md", "Step-response metrics (drake_phri/experiments/metrics.py):"),
    ("code", """
from drake_phri.experiments.metrics import step_metrics
from drake_phri.learning.costs import QuadraticCost

print(step_metrics(log, goal=0.7, t_step=2.0, cost=QuadraticCost()))
"""),
    ("md", """
A Meshcat replay: record 3 s of the same loop into a standalone HTML file (open it in a
browser). The Meshcat server is closed when the object is dropped.
"""),
    ("code", """
from pydrake.systems.analysis import Simulator

from drake_phri.experiments.viewer import start_meshcat

meshcat = start_meshcat()  # on localhost (Drake's default listens on every interface)
replay_loop = build_closed_loop(scenario, "pd", meshcat=meshcat)
visualizer = replay_loop.station.GetSubsystemByName("meshcat_visualizer")
replay = Simulator(replay_loop.diagram)
visualizer.StartRecording()
replay.AdvanceTo(3.0)
visualizer.StopRecording()
visualizer.PublishRecording()
html = OUT / "01_replay.html"
html.write_text(meshcat.StaticHtml())
print(f"wrote {html} ({html.stat().st_size / 1e6:.1f} MB)")
del visualizer, replay, replay_loop, meshcat
"""),
]

FORWARD_MODEL = [
    ("md", """
# 02 The GP forward model

The robot learns p(s' | s, a) from its own sensorimotor data: 6 independent GPs (SE-ARD)
predict the change of [x, z, theta, d, d_dot, tau] over one control period from [s, a].
Here: collect exploratory data on the simulated station, fit the model, and check its
one-step predictions on a held-out run (SMSE, NLPD, calibration), then the ARD relevance.
"""),
    ("code", SETUP),
    ("code", """
from drake_phri.experiments.collection import SimulatedStation
from drake_phri.learning.policy import ExplorationPolicy
from drake_phri.station.scenario import load_scenario

scenario = load_scenario(REPO / "diagrams" / "sim_equal_partner.yaml")
station = SimulatedStation(scenario)
train = station.collect(ExplorationPolicy(seed=1), 60, seed=1)     # 15 s of data
held_out = station.collect(ExplorationPolicy(seed=2), 30, seed=2)  # another run
print(len(train), "training and", len(held_out), "held-out transitions")
"""),
    ("code", """
from drake_phri.learning.forward_model import ForwardModel, ForwardModelConfig

fm = ForwardModel(ForwardModelConfig(n_restarts=0, max_iter=100), seed=0).fit(train)
mean, cov = fm.predict(held_out.states[0], held_out.actions[0])
print("next-state mean", mean.round(3))
print("next-state std ", np.sqrt(np.diag(cov)).round(4))
"""),
    ("md", """
One-step predictions on the held-out run. SMSE = MSE / var(truth) (1 = no better than the
mean), NLPD in nats per point, calibration = fraction of errors within 1 and 2 sigma (a
calibrated Gaussian gives 0.683 and 0.954).
"""),
    ("code", """
from drake_phri.experiments.forward_model_eval import evaluate_forward_model

ev = evaluate_forward_model(fm, held_out)
print(f"{'change of':10s} {'SMSE':>7s} {'NLPD':>7s} {'1 sigma':>8s} {'2 sigma':>8s}")
for name, m in ev.metrics.items():
    print(f"{name:10s} {m['smse']:7.3f} {m['nlpd']:7.2f} {m['within_1_sigma']:8.2f} "
          f"{m['within_2_sigma']:8.2f}")
"""),
    ("code", """
from IPython.display import Image, display
from drake_phri.experiments import figures

t = np.arange(len(held_out)) * scenario.control_period
display(Image(filename=str(figures.forward_model_prediction(
    OUT / "02_prediction.png", t, ev.names, ev.truth, ev.mean, ev.std))))
"""),
    ("md", "ARD relevance: inverse lengthscales (standardised inputs), outputs x inputs."),
    ("code", """
from drake_phri.learning.vectors import ACTION_NAMES, STATE_NAMES

rel = np.array([gp.relevance() for gp in fm.gps])
display(Image(filename=str(figures.ard_heatmap(
    OUT / "02_ard.png", rel, ev.names, list(STATE_NAMES) + list(ACTION_NAMES)))))
"""),
]

Q_LEARNING = [
    ("md", """
# 03 GP Q-learning (Algorithm 1)

Each iteration: run the current policy on the station for T control periods, refit the
forward model on all data, run E simulated episodes of H steps on it (epsilon-greedy,
updating the GP Q-function with Q(s, a) <- E[c(s')] + gamma min_a' E[Q(s', a')]), and take
the new policy a = argmin_a Q_UCB(s, a). Tiny sizes here (T = 30, E = 3, H = 3, two
iterations); `drake-phri train` and `drake-phri reproduce` run the real sizes.
"""),
    ("code", SETUP),
    ("code", """
from drake_phri.experiments.collection import SimulatedStation
from drake_phri.learning.algorithm import Learner, LearnerState
from drake_phri.learning.config import config_from_dict
from drake_phri.station.scenario import load_scenario

scenario = load_scenario(REPO / "diagrams" / "sim_equal_partner.yaml")
config = config_from_dict({"seed": 0, "samples_per_iteration": 30, "episodes": 3,
                           "horizon": 3, "forward_model": {"max_fit_points": 80}})
learner = Learner(config, SimulatedStation(scenario))
state = LearnerState()
for _ in range(2):
    entry = learner.run_iteration(state)
    print(f"iteration {entry['iteration']}: {entry['total_data']} transitions, "
          f"collected mean cost {entry['collected_mean_cost']:.3f}, "
          f"Q points {entry['q_points']}, "
          f"time {sum(entry['timings'].values()):.1f} s")
"""),
    ("md", """
A decision of the trained UCB policy: the action, and the mean and std of Q at it. The
UCB weight delta = -0.5 penalises uncertainty (Q_UCB = m + 0.5 sigma is minimised).
"""),
    ("code", """
s = state.data[-1].states[5]
d = state.policy.decide(s)
print("state ", s.round(3))
print("action", d.action.round(4), f"Q mean {d.q_mean:.4f}, sigma {d.q_sigma:.4f}")
"""),
    ("md", """
The initialised-only Q (before any simulated episode) against the trained Q on one goal
step (0.3 -> 0.7 at t = 1 s), with the PD baseline for reference.
"""),
    ("code", """
from drake_phri.experiments.evaluate import StepTrial, run_step_trial
from drake_phri.learning.costs import QuadraticCost

trial = StepTrial(0, 0.3, 0.7, human_seed=11, vision_seed=12)
fig, ax = plt.subplots(figsize=(8, 3.5))
for name, ctrl in [("initialised-only Q", state.initial_policy),
                   ("trained Q", state.policy), ("PD", "pd")]:
    m, log = run_step_trial(scenario, ctrl, trial, QuadraticCost(), duration=6.0,
                            step_time=1.0)
    ax.plot(log["t"], log["true_ball_state"][:, 0], label=f"{name}: return {m.trial_return:.2f}")
ax.axhline(0.7, color="k", ls="--", lw=0.8)
ax.set_xlabel("t (s)"); ax.set_ylabel("d"); ax.legend()
plt.show()
"""),
]

HARDWARE = [
    ("md", """
# 04 The hardware runner against the robot emulator

`drake-phri run-hardware` runs a controller against whatever robot answers on the LCM bus
(docs/hardware_protocol.md). `drake-phri emulate-robot` stands in for the real PR2: the
simulated station behind the same LCM messages. Both run here as separate processes on a
UDP multicast URL with ttl=0 (loopback only), the runner for a few seconds with the PD
baseline; then its decision log is plotted.
"""),
    ("code", SETUP),
    ("code", """
import subprocess
import time

scenario_path = REPO / "diagrams" / "hardware_pr2.yaml"
# a port of its own per kernel process (the hardware tests use 20185 ... 52199)
url = f"udpm://239.241.129.92:{52200 + os.getpid() % 1000}?ttl=0"
log_path = OUT / "04_hardware_log.npz"
env = dict(os.environ, PYTHONUNBUFFERED="1")
cli = [sys.executable, "-m", "drake_phri.cli"]
emulator = subprocess.Popen(cli + ["emulate-robot", "--scenario", str(scenario_path),
                                   "--lcm-url", url],
                            cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
try:
    runner = subprocess.run(cli + ["run-hardware", "--controller", "ball_pd",
                                   "--scenario", str(scenario_path), "--lcm-url", url,
                                   "--duration", "5", "--log", str(log_path)],
                            cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
finally:
    emulator.terminate()
    emulator_out, _ = emulator.communicate(timeout=30)
print("runner exit status", runner.returncode)
print(runner.stdout[-1500:], runner.stderr[-1500:])
print(emulator_out[-800:])
assert runner.returncode == 0
"""),
    ("code", """
from drake_phri.hardware.decision_log import load_hardware_log

arrays, meta = load_hardware_log(log_path)
print({k: v.shape for k, v in arrays.items()})
print("events:", meta.get("events", [])[:5])
"""),
    ("code", """
t = arrays["t"]
fig, ax = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
ax[0].plot(t, arrays["states"][:, 4], ".-", label="d (vision)")
ax[0].plot(t, arrays["states"][:, 4] - arrays["states"][:, 3], "k--", label="goal d*")
ax[0].set_ylabel("d"); ax[0].legend()
ax[1].plot(t, arrays["states"][:, 6]); ax[1].set_ylabel("tau (N m)")
ax[2].step(t, arrays["commands"], where="post"); ax[2].set_ylabel("command sent")
ax[2].legend(["x_dot", "z_dot", "theta_dot"]); ax[2].set_xlabel("t (s)")
plt.show()
"""),
]

NOTEBOOKS = {
    "01_simulate_and_visualize.ipynb": SIMULATE,
    "02_forward_model.ipynb": FORWARD_MODEL,
    "03_gp_q_learning.ipynb": Q_LEARNING,
    "04_hardware_runner.ipynb": HARDWARE,
}


CELL_TIMEOUT = 240  # s per cell


def execute(book: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """Runs every cell in a python3 kernel started from this folder (the interpreter's
    environment: the venv's python3 first on PATH); raises on a failing cell."""
    import os
    import sys

    from nbclient import NotebookClient

    env_path = str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", "")
    os.environ["PATH"] = env_path
    os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")
    client = NotebookClient(book, timeout=CELL_TIMEOUT, kernel_name="python3",
                            resources={"metadata": {"path": str(HERE)}})
    client.execute()
    return book


def write_atomic(book: nbformat.NotebookNode, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    nbformat.write(book, tmp)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-execute", action="store_true", help="write the sources only")
    parser.add_argument("names", nargs="*", help="notebooks to write (default: all)")
    args = parser.parse_args(argv)
    names = args.names or list(NOTEBOOKS)
    unknown = [n for n in names if n not in NOTEBOOKS]
    if unknown:
        parser.error(f"unknown notebook(s) {', '.join(unknown)}; one of {', '.join(NOTEBOOKS)}")
    for name in names:
        book = nb(NOTEBOOKS[name])
        nbformat.validate(book)
        if not args.no_execute:
            print(f"executing {name} ...", flush=True)
            execute(book)
        write_atomic(book, HERE / name)
        print(f"wrote {HERE / name}")


if __name__ == "__main__":
    main()
