"""The seed sweep (experiments/seed_sweep.py): the paired tests and verdicts on hand-made
numbers; on tiny sizes (2 seeds, 2 short trials, 2 iterations, 2 loky workers) the table,
verdict lines that follow the returned numbers, and a rerun that reuses every job."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from drake_phri.experiments import seed_sweep as ss
from drake_phri.experiments import sweep_verdicts as sv

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "diagrams" / "sim_equal_partner.yaml"
SMALL = """
samples_per_iteration: 30
episodes: 2
horizon: 3
forward_model: {max_fit_points: 60}
"""
SEEDS, TRIALS, ITERATIONS, DURATION = [0, 1], 2, 2, 6.0


# ---------------------------------------------------------------------- hand-made numbers
def test_paired_difference_and_its_standard_error():
    mean, se = sv.paired([3.0, 5.0, 4.0], [1.0, 2.0, 3.0])  # differences 2, 3, 1
    assert mean == pytest.approx(2.0) and se == pytest.approx(1.0 / math.sqrt(3))
    assert sv.beats([3.0, 5.0, 4.0], [1.0, 2.0, 3.0])
    assert not sv.beats([1.0, 2.0, 3.0], [3.0, 5.0, 4.0])  # learned is worse
    assert not sv.beats([1.1, 0.95], [1.0, 1.0])  # mean 0.025 < SE 0.075
    assert not sv.beats([1.0, 2.0], [1.0, 2.0])  # identical: no difference
    assert sv.paired([2.0], [1.0]) == (1.0, 0.0)  # one trial: compared with 0


def test_curve_falls_unless_an_iteration_is_clearly_worse():
    assert sv.curve_falls([[0.3, 0.4]])  # one iteration: nothing to compare
    first, second = [0.3, 0.4, 0.5], [0.2, 0.3, 0.4]
    assert sv.curve_falls([first, second, [0.21, 0.29, 0.41]])  # k = 2: within one SE
    assert not sv.curve_falls([first, second, [0.4, 0.5, 0.6]])  # k = 2 is worse


def _rec(ret, settled=True, overshoot=1.0, stop=False):
    return {"return": ret, "true_return": 2.0 * ret, "settled": settled,
            "overshoot": overshoot, "cost_per_period": ret / 10, "force_stop": stop}


def _scenario(equal: bool, pd_settles: bool = True) -> dict:
    """Two seeds x 3 trials: seed 0 learns (beats init and passive, the curve falls), seed
    1 overshoots 12 % in one trial, does not settle one, and gets worse."""
    seeds = {
        0: {"init": [_rec(2.0), _rec(2.2), _rec(2.1)],
            "iterations": [[_rec(1.5), _rec(1.6), _rec(1.55)],
                           [_rec(1.0), _rec(1.1), _rec(1.05)]],
            "model_lqr": [_rec(0.9), _rec(0.95), _rec(1.3)]},
        1: {"init": [_rec(1.0), _rec(1.1), _rec(1.2)],
            "iterations": [[_rec(1.0), _rec(1.1), _rec(1.2)],
                           [_rec(1.5), _rec(1.6, settled=False), _rec(1.4, overshoot=12.0)]],
            "model_lqr": None},  # e.g. the paper preset's zero-mean forward model
    }
    base = {"pd": [_rec(1.0), _rec(1.0, settled=pd_settles), _rec(1.2)],
            "passive": [_rec(3.0), _rec(3.0), _rec(3.0)]}
    sc = {"path": "x.yaml", "trials": 3, "iterations": 2, "equal_partner": equal,
          "seeds": seeds, "baselines": base}
    sc["rows"] = [sv.seed_row(s, r, base) for s, r in seeds.items()]
    sc["verdicts"] = sv.verdicts(sc)
    return sc


def test_rows_and_verdicts_follow_the_numbers():
    sc = _scenario(equal=True)
    r0, r1 = sc["rows"]
    assert (r0["learned_median"], r0["init_median"], r0["pd_median"]) == (1.05, 2.1, 1.0)
    assert r0["beats_init"] and r0["beats_passive"] and r0["curve_falls"]
    assert r1["settled"] == 2 and r1["max_overshoot"] == 12.0
    assert not r1["beats_init"] and r1["beats_passive"] and not r1["curve_falls"]
    assert r0["curve"] == pytest.approx([0.155, 0.105])
    # the paired change in % of the previous iteration: -0.05 at every trial of seed 0;
    # seed 1: +0.05, +0.05, +0.02 (mean 0.04, SE 0.01) on 0.11
    assert r0["curve_changes"] == [pytest.approx((-0.05 / 0.155 * 100, 0.0), abs=1e-9)]
    assert r1["curve_changes"] == [pytest.approx((0.04 / 0.11 * 100, 0.01 / 0.11 * 100))]
    assert r0["model_lqr_median"] == 0.95 and r1["model_lqr_median"] is None
    v = {x["key"]: x for x in sc["verdicts"]}
    assert sorted(v) == list("abcde")  # the equal partner: no (f)-(h)
    # (a) median of the 6 learned returns (1.0, 1.1, 1.05, 1.5, 1.6, 1.4) = 1.25 vs 1.0
    assert v["a"]["ratio"] == pytest.approx(1.25) and not v["a"]["holds"]
    assert "ratio 1.250" in v["a"]["text"] and v["a"]["text"].endswith("fails")
    assert v["b"]["count"] == 1 and not v["b"]["holds"]  # 1 of 2 < 1.8
    assert not v["c"]["holds"]  # 12 % > 10 %
    assert v["d"]["count"] == 1 and not v["d"]["holds"]
    assert v["e"]["count"] == 1 and v["e"]["text"].endswith("fails")  # 1 < 0.8 x 2
    text = sv.scenario_markdown("x", sc, None, 1.0)
    assert "| 0 | 1.050 | 2.100 | 0.950 | 1.000 | 3.000 | 3/3 | 1.0 | 0 | yes | yes | yes | " \
           "0.155 → 0.105 | -32.26 +- 0.00 |" in text
    assert "| 1 | 1.500 | 1.100 | n/a | 1.000 |" in text
    assert "- (a) median learned return 1.250 vs PD's 1.000" in text
    # twice each return: the learned median 2 x 1.25, PD 2 x 1.0, passive 2 x 3.0
    assert sv.true_return_medians(sc) == {"learned": 2.5, "pd": 2.0, "passive": 6.0}
    assert "learned 2.500 (all seeds), PD 2.000, passive 6.000." in text


def test_other_partners_get_the_settle_passive_and_pd_verdicts():
    v = {x["key"]: x for x in _scenario(equal=False)["verdicts"]}
    assert sorted(v) == list("abcdefgh")
    assert not v["f"]["holds"] and v["f"]["settled"] == 5 and v["f"]["trials"] == 6
    assert v["g"]["holds"]  # 1.25 < 3.0
    assert not v["h"]["holds"] and "PD settled every trial" in v["h"]["text"]
    # a PD that does not settle every trial: learned must be below it (1.25 > 1.0)
    h = {x["key"]: x for x in _scenario(equal=False, pd_settles=False)["verdicts"]}["h"]
    assert "PD settled 2 of 3" in h["text"] and not h["holds"]


def test_cache_keys_change_with_what_the_results_depend_on(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("gamma: 0.2\n")

    def keys(**kw):
        args = {"trials": 2, "iterations": 1, "config": str(cfg), "duration": 5.0, **kw}
        return [j["key"] for j in ss.plan([str(SCENARIO)], [0], out=tmp_path, **args)]

    base = keys()
    assert len(base) == 3 and len(set(base)) == 3  # seed 0, pd, passive
    assert keys() == base
    assert keys(trials=3) != base and keys(duration=6.0) != base
    train, *baselines = keys(iterations=2)
    assert train != base[0] and baselines == base[1:]  # the baselines do not train
    with pytest.raises(ss.SweepError, match="same name"):
        ss.plan([str(SCENARIO), str(SCENARIO)], [0], 2, 1, None, tmp_path, 5.0)


# ---------------------------------------------------------------------- a tiny sweep
@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    config = tmp / "small.yaml"
    config.write_text(SMALL)
    out = tmp / "out"
    result = ss.sweep([SCENARIO], SEEDS, TRIALS, ITERATIONS, config, jobs=2, backend="loky",
                      out=out, duration=DURATION)
    return result, out, config


def _row_cells(text: str, seed: int) -> list[str]:
    row = next(line for line in text.splitlines() if line.startswith(f"| {seed} |"))
    return [c.strip() for c in row.strip("|").split("|")]


@pytest.mark.slow
def test_tiny_sweep_table_and_computed_verdicts(swept):
    result, out, _ = swept
    assert result["jobs"] == {"total": len(SEEDS) + 2, "cached": 0}
    sc = result["scenarios"]["sim_equal_partner"]
    assert sc["equal_partner"] and sorted(sc["seeds"]) == SEEDS
    for res in sc["seeds"].values():
        assert len(res["init"]) == TRIALS and len(res["iterations"]) == ITERATIONS
        assert all(len(it) == TRIALS for it in res["iterations"])
    assert set(sc["baselines"]) == {"pd", "passive"}
    text = result["markdown"]
    assert sv.TABLE_HEAD in text
    for row in sc["rows"]:
        cells = _row_cells(text, row["seed"])
        assert len(cells) == sv.TABLE_HEAD.count("|") - 1
        res = sc["seeds"][row["seed"]]
        learned = [r["return"] for r in res["iterations"][-1]]
        assert float(cells[1]) == pytest.approx(np.median(learned), abs=6e-4)
        assert float(cells[2]) == pytest.approx(
            np.median([r["return"] for r in res["init"]]), abs=6e-4)
        assert float(cells[3]) == pytest.approx(
            np.median([r["return"] for r in res["model_lqr"]]), abs=6e-4)
        assert cells[6] == f"{sum(r['settled'] for r in res['iterations'][-1])}/{TRIALS}"
        assert all(c in ("yes", "no") for c in cells[9:12])
        assert len(cells[12].split(" → ")) == ITERATIONS
    # (a): the ratio line is the one the per-trial numbers give
    learned = [r["return"] for res in sc["seeds"].values() for r in res["iterations"][-1]]
    ratio = np.median(learned) / np.median([r["return"] for r in sc["baselines"]["pd"]])
    line = next(ln for ln in text.splitlines() if ln.startswith("- (a)"))
    assert float(re.search(r"ratio ([0-9.]+)", line).group(1)) == pytest.approx(ratio, abs=6e-4)
    assert line.endswith("holds" if ratio <= 1.05 else "fails")
    verdict_lines = [ln for ln in text.splitlines() if re.match(r"- \([a-h]\) ", ln)]
    assert len(verdict_lines) == 5 and all(ln.endswith(("holds", "fails"))
                                           for ln in verdict_lines)
    for seed in SEEDS:
        folder = out / "sim_equal_partner" / f"seed_{seed}"
        assert (folder / ss.RESULTS_FILE).is_file()
        assert (folder / f"iter_{ITERATIONS - 1:03d}" / "policy.npz").is_file()


@pytest.mark.slow
def test_rerun_reuses_every_job_and_writes_the_markdown(swept, capsys):
    result, out, config = swept
    metas = sorted(out.glob("sim_equal_partner/seed_*/metadata.json"))
    assert len(metas) == len(SEEDS)
    mtimes = [m.stat().st_mtime_ns for m in metas]
    md = out / "tables.md"
    argv = ["--scenarios", str(SCENARIO), "--seeds", *map(str, SEEDS), "--trials", str(TRIALS),
            "--iterations", str(ITERATIONS), "--config", str(config), "--out", str(out),
            "--duration", str(DURATION), "--markdown", str(md)]
    assert ss.main(argv) == 0
    printed = capsys.readouterr()
    assert f"{len(SEEDS) + 2} jobs, {len(SEEDS) + 2} cached, running 0" in printed.err
    assert [m.stat().st_mtime_ns for m in metas] == mtimes  # no training ran
    assert printed.out.strip() == result["markdown"].strip()
    assert md.read_text() == result["markdown"]
    assert not list(out.rglob("*.tmp"))
