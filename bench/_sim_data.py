"""Shared by the learning benches: transitions from the simulated station (cached)."""

from __future__ import annotations

from pathlib import Path

from drake_phri.learning.data import Transitions

CACHE = Path(__file__).resolve().parents[1] / "out" / "bench_cache"  # out/ is git-ignored


def sim_transitions(n_runs: int, steps: int = 150, seed: int = 0) -> list[Transitions]:
    """n_runs collection runs of the exploratory policy on diagrams/sim_equal_partner.yaml,
    cached under out/bench_cache; a cached run is collected again when it cannot be read
    (e.g. an older artifact version) or was made from another scenario (its defaults
    included)."""
    from drake_phri.experiments.collection import SimulatedStation
    from drake_phri.learning import artifacts
    from drake_phri.learning.algorithm import iteration_seed
    from drake_phri.learning.data import KIND
    from drake_phri.learning.policy import ExplorationPolicy
    from drake_phri.station.scenario import load_scenario, scenario_to_dict

    root = Path(__file__).resolve().parents[1]
    scenario = load_scenario(root / "diagrams/sim_equal_partner.yaml")
    meta = {"scenario": scenario_to_dict(scenario)}
    station = None
    out = []
    for k in range(n_runs):
        path = CACHE / f"explore_{seed}_{steps}_{k}.npz"
        try:
            fresh = artifacts.load_npz(path, KIND)[1] == meta
        except (OSError, artifacts.ArtifactError):
            fresh = False
        if not fresh:
            if station is None:
                station = SimulatedStation(scenario)
            policy = ExplorationPolicy(seed=iteration_seed(seed, k, "exploration"))
            data = station.collect(
                policy, steps, seed=iteration_seed(seed, k, "collect"), episode=k
            )
            data.save(path, meta)
        out.append(Transitions.load(path))
    return out
