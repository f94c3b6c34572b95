"""`drake-phri train`: Algorithm 1 (GP Q-learning) on the simulated station.

  drake-phri train --scenario diagrams/sim_equal_partner.yaml --iterations 5 --out runs/demo
  drake-phri train ... --config my_learning.yaml      # LearningConfig keys (+ `collection:`)
  drake-phri train ... --resume                        # continue after an interrupt
  drake-phri train ... --data runs/pr2.npz runs/ros.bag  # iteration 0 learns from run logs

Output folder (every file written atomically; .npz with allow_pickle=False + JSON):
  iter_NNN/collected.npz      the transitions collected in iteration NNN
  iter_NNN/forward_model.npz  the forward model after iteration NNN
  iter_NNN/q_function.npz     the Q-function after iteration NNN
  iter_NNN/policy.npz         the UCB policy after iteration NNN
  policy.npz                  always the latest policy
  policy_init.npz             the policy of the initialised-only Q (iteration 0, before
                              the simulated episodes), the reference the learning is
                              measured against
  metadata.json               config, seed, scenario, versions, per-iteration timings and
                              the learning curve; written last, so it names the iterations
                              whose files are complete.
--resume reloads the last complete iteration and continues; the seeds of every iteration
derive from the config's seed and the iteration number, so a resumed run ends with the
same artifacts as an uninterrupted one.

--data PATH...: the transitions of these robot run logs (run-hardware .npz, a ROS run's
.bag) are iteration 0's data, in place of its exploration run (train_data.py); metadata
records them (`data`), a resume does not load them again and refuses other data.

The training scenario needs a partner that shares the task: a scenario whose human.role is
`!EqualPartner` (e.g. diagrams/sim_equal_partner.yaml); the robot-alone default works too.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
import time
from pathlib import Path

from drake_phri.experiments.collection import CollectionSettings, SimulatedStation
from drake_phri.experiments.train_data import (
    LoggedData,
    LoggedDataStation,
    RunLogDataError,
    load_logged_data,
)
from drake_phri.learning import artifacts
from drake_phri.learning.algorithm import Learner, LearnerState
from drake_phri.learning.config import LearningConfig, config_from_dict, config_to_dict
from drake_phri.learning.data import Transitions
from drake_phri.learning.forward_model import ForwardModel
from drake_phri.learning.policy import UCBPolicy
from drake_phri.learning.q_function import GPQFunction
from drake_phri.station.scenario import Scenario, scenario_to_dict

META_KIND = "training_run"


class TrainingError(RuntimeError):
    """A training run cannot start or resume; the message says why."""


# The learning settings that copy a scenario fact (the learning layer has no scenario):
# (the setting's dotted key, the scenario's key). TrainingRun sets them; a config file
# may not.
_FROM_SCENARIO = (
    ("forward_model.control_period", "control_period"),
    ("ucb.control_period", "control_period"),
    ("ucb.xi", "command_limits.max_velocity"),
    ("exploration.xi", "command_limits.max_velocity"),
    ("ucb.search.pivot_arm", "plank.length"),
    ("exploration.pivot_arm", "plank.length"),
)


def from_scenario(config: LearningConfig, scenario: Scenario) -> LearningConfig:
    """A copy of `config` with its copies of scenario facts set from `scenario`: the
    control period of the forward model and of the UCB policy, the bounds xi of the UCB
    policy and of the exploration (command_limits.max_velocity), and the pivot arm of the
    search and of the exploration (plank.length where they pivot about the partner's
    grip, else 0)."""
    xi = tuple(float(v) for v in scenario.command_limits.max_velocity)
    length = float(scenario.plank.length)
    search = config.ucb.search
    exploration = config.exploration
    return dataclasses.replace(
        config,
        forward_model=dataclasses.replace(config.forward_model,
                                          control_period=scenario.control_period),
        ucb=dataclasses.replace(
            config.ucb, xi=xi, control_period=scenario.control_period,
            search=dataclasses.replace(search, pivot_arm=length if search.pivot else 0.0),
        ),
        exploration=dataclasses.replace(
            exploration, xi=xi, pivot_arm=length if exploration.pivot else 0.0
        ),
    )


def _has_key(data: dict, dotted: str) -> bool:
    *sections, key = dotted.split(".")
    for section in sections:
        data = data.get(section)
        if not isinstance(data, dict):
            return False
    return key in data


def load_training_config(path: str | Path | None) -> tuple[LearningConfig, CollectionSettings]:
    """LearningConfig (+ CollectionSettings under the key `collection`) from YAML."""
    if path is None:
        return config_from_dict({}), CollectionSettings()
    import yaml

    path = Path(path)
    if not path.is_file():
        raise TrainingError(f"config file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise TrainingError(f"{path}: not valid YAML ({err})") from None
    if not isinstance(data, dict):
        raise TrainingError(f"{path}: the top level must be a mapping of LearningConfig keys")
    collection = data.pop("collection", {}) or {}
    for key, owner in _FROM_SCENARIO:
        if _has_key(data, key):
            raise TrainingError(
                f"{path}: key '{key}': is the scenario's {owner} "
                f"(TrainingRun sets it); remove it from the learning config"
            )
    try:
        config = config_from_dict(data)
        fields = {f.name for f in dataclasses.fields(CollectionSettings)}
        unknown = sorted(set(collection) - fields)
        if unknown:
            raise ValueError(f"learning config: unknown key 'collection.{unknown[0]}'")
        coll = CollectionSettings(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in collection.items()}
        )
    except (ValueError, TypeError) as err:
        raise TrainingError(f"{path}: {err}") from None
    return config, coll


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in ("drake_phri", "drake", "numpy", "scipy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "unknown"
    return out


class TrainingRun:
    """One output folder of Algorithm 1 iterations (see the module docstring)."""

    def __init__(
        self,
        out: str | Path,
        scenario: Scenario,
        scenario_path: str,
        config: LearningConfig,
        collection: CollectionSettings | None = None,
        progress=None,
        data: LoggedData | None = None,
    ) -> None:
        # The scenario's period and xi (the learning layer has no scenario, so its config
        # carries copies, set here).
        config = from_scenario(config, scenario)
        self.out = Path(out)
        self.scenario = scenario
        self.scenario_path = str(scenario_path)
        self.config = config
        self.collection = collection or CollectionSettings()
        self.progress = progress
        if scenario.hardware:  # collect on the robot (or the emulator) behind scenario.lcm
            from drake_phri.hardware.hardware_collect import HardwareDataStation

            self.station = HardwareDataStation(scenario, log_dir=self.out / "hardware_logs")
        else:
            self.station = SimulatedStation(scenario, self.collection, progress)
        self.data = data
        if data is not None:  # iteration 0 learns from the run logs
            self.station = LoggedDataStation(self.station, data.transitions)
        self.learner = Learner(config, self.station, progress)
        self.identity = {
            "config": config_to_dict(config),
            "collection": _plain(dataclasses.asdict(self.collection)),
            "scenario": _plain(scenario_to_dict(scenario)),
        }
        self.meta_path = self.out / "metadata.json"

    # ------------------------------------------------------------------ state on disk
    def _iter_dir(self, k: int) -> Path:
        return self.out / f"iter_{k:03d}"

    def start_or_resume(self, resume: bool) -> LearnerState:
        if not self.meta_path.exists():
            if resume:
                print(f"train: nothing to resume in {self.out}; starting", file=sys.stderr)
            self.meta = {
                **self.identity,
                "seed": self.config.seed,
                "scenario_path": self.scenario_path,
                "versions": _versions(),
                "iterations_done": 0,
                "curve": [],
                "status": "running",
                **({"data": self.data.records} if self.data is not None else {}),
            }
            return LearnerState()
        if not resume:
            raise TrainingError(
                f"{self.out} already holds a training run; pass --resume or a new --out"
            )
        meta = artifacts.load_json(self.meta_path, META_KIND)
        for key, value in self.identity.items():
            if meta.get(key) != value:
                raise TrainingError(
                    f"{self.meta_path}: the run was made with a different '{key}'; "
                    "resume with the same --scenario and --config (this version's defaults "
                    f"may differ from the run's), or move {self.out} away to start anew"
                )
        self._check_resumed_data(meta)
        self.meta = meta
        return self.load_state(int(meta["iterations_done"]))

    def _check_resumed_data(self, meta: dict) -> None:
        """A resume loads no --data (iteration 0 has it); if given, it must be the run's."""
        if self.data is None:
            return
        made = [r.get("sha256") for r in meta.get("data") or []]
        if made != self.data.fingerprint():
            had = "other --data" if made else "no --data"
            raise TrainingError(
                f"{self.meta_path}: the run was made with {had}; resume with its --data "
                "(or none: iteration 0 already holds it), or move the run away to start anew"
            )

    def load_state(self, done: int) -> LearnerState:
        state = LearnerState(iteration=done, curve=list(self.meta["curve"]))
        if done == 0:
            return state
        state.data = [Transitions.load(self._iter_dir(k) / "collected.npz") for k in range(done)]
        last = self._iter_dir(done - 1)
        state.forward_model = ForwardModel.load(last / "forward_model.npz",
                                                self.scenario.control_period)
        state.q = GPQFunction.load(last / "q_function.npz")
        state.policy = UCBPolicy.load(last / "policy.npz")
        state.initial_policy = UCBPolicy.load(self.out / "policy_init.npz")
        return state

    def save_iteration(self, state: LearnerState) -> None:
        k = state.iteration - 1
        d = self._iter_dir(k)
        policy_meta = {
            "iteration": k,
            "seed": self.config.seed,
            "scenario_path": self.scenario_path,
            "cost_weights": list(self.config.cost_weights),
        }
        state.data[k].save(d / "collected.npz", {"iteration": k})
        state.forward_model.save(d / "forward_model.npz")
        state.q.save(d / "q_function.npz")
        state.policy.save(d / "policy.npz", policy_meta)
        if k == 0:
            state.initial_policy.save(
                self.out / "policy_init.npz", {**policy_meta, "initialised_only": True}
            )
        state.policy.save(self.out / "policy.npz", policy_meta)
        self.meta["iterations_done"] = state.iteration
        self.meta["curve"] = state.curve
        artifacts.save_json(self.meta_path, META_KIND, self.meta)

    # ------------------------------------------------------------------ running
    def run(self, iterations: int, state: LearnerState) -> LearnerState:
        todo = range(state.iteration, iterations)
        if self.progress is not None:
            todo = self.progress(todo, desc="iterations", initial=state.iteration, total=iterations)
        for _ in todo:
            t0 = time.perf_counter()
            entry = self.learner.run_iteration(state)
            entry["timings"]["total"] = time.perf_counter() - t0
            self.save_iteration(state)
        self.meta["status"] = "complete" if state.iteration >= iterations else "running"
        self.meta["iterations_requested"] = iterations
        artifacts.save_json(self.meta_path, META_KIND, self.meta)
        return state


def _plain(v):
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="diagrams/sim_default.yaml", help="scenario YAML")
    parser.add_argument("--iterations", type=int, default=5, help="Algorithm 1 iterations")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--config", default=None, help="LearningConfig YAML (default: defaults)")
    parser.add_argument("--seed", type=int, default=None, help="overrides the config's seed")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out")
    parser.add_argument(
        "--data", nargs="+", default=None, metavar="LOG",
        help="robot run logs (run-hardware .npz, a ROS run's .bag with its run log) whose "
        "transitions are iteration 0's data, in place of its exploration run",
    )  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def main(args: argparse.Namespace) -> int:
    from drake_phri.station.scenario import ScenarioError, load_scenario

    try:
        if args.iterations < 1:
            raise TrainingError(f"--iterations must be >= 1, got {args.iterations}")
        scenario = load_scenario(args.scenario)
        config, collection = load_training_config(args.config)
        data = None
        if args.data:
            data = load_logged_data(args.data, scenario.control_period)
        if args.seed is not None:
            config = dataclasses.replace(config, seed=args.seed)
        progress = None
        if not args.no_progress:
            from tqdm import tqdm

            progress = tqdm
        run = TrainingRun(args.out, scenario, args.scenario, config, collection, progress, data)
        state = run.start_or_resume(args.resume)
    except (TrainingError, ScenarioError, artifacts.ArtifactError, RunLogDataError) as err:
        print(f"drake-phri train: {err}", file=sys.stderr)
        return 2
    if state.iteration >= args.iterations:
        print(f"train: {args.out} already has {state.iteration} iterations")
        return 0
    state = run.run(args.iterations, state)
    last = state.curve[-1]
    print(
        f"train: {state.iteration} iterations in {args.out}; last collected mean cost "
        f"{last['collected_mean_cost']:.4f}, Q points {last['q_points']}; "
        f"policy {Path(args.out) / 'policy.npz'}"
    )
    return 0
