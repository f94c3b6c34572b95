"""The seed sweep on a real local Dask cluster and a real local Ray instance (2 workers
each) gives the same results as joblib's loky processes for the same seeds; bad backends
and addresses are refused with a clear message (cluster.py)."""

import json

import pytest
from test_seed_sweep import SCENARIO, SMALL

from drake_phri.experiments import seed_sweep as ss
from drake_phri.experiments.cluster import ClusterError, check_backend, joblib_backend

SEEDS, TRIALS, ITERATIONS, DURATION = [0], 1, 1, 4.0


def _sweep(tmp_path, backend):
    config = tmp_path / "small.yaml"
    config.write_text(SMALL)
    out = tmp_path / (backend or "default")
    result = ss.sweep([SCENARIO], SEEDS, TRIALS, ITERATIONS, config, jobs=2, backend=backend,
                      out=out, duration=DURATION)
    assert result["jobs"] == {"total": len(SEEDS) + 2, "cached": 0}
    sc = result["scenarios"]["sim_equal_partner"]
    return json.dumps({"seeds": sc["seeds"], "baselines": sc["baselines"]}, sort_keys=True)


@pytest.fixture(scope="module")
def loky_results(tmp_path_factory):
    return _sweep(tmp_path_factory.mktemp("loky"), "loky")


@pytest.mark.slow
def test_dask_local_cluster_gives_the_loky_results(loky_results, tmp_path):
    pytest.importorskip("distributed")
    assert _sweep(tmp_path, "dask") == loky_results


@pytest.mark.slow
def test_ray_local_instance_gives_the_loky_results(loky_results, tmp_path):
    ray = pytest.importorskip("ray")
    assert _sweep(tmp_path, "ray") == loky_results
    assert not ray.is_initialized()  # the instance started for the sweep was shut down


def test_bad_backends_and_addresses_are_refused(capsys):
    with pytest.raises(ClusterError, match="not one of"):
        check_backend("spark", None)
    with pytest.raises(ClusterError, match="--address needs"):
        check_backend(None, "tcp://127.0.0.1:8786")
    with pytest.raises(ClusterError, match="--address needs"):
        with joblib_backend("loky", "tcp://127.0.0.1:8786"):
            pass
    argv = ["--seeds", "0", "--address", "tcp://127.0.0.1:8786"]
    assert ss.main(argv) == 2
    assert "--address needs --backend dask or --backend ray" in capsys.readouterr().err
    assert ss.main(["--seeds", "0", "--backend", "spark"]) == 2
    assert "'spark' is not one of" in capsys.readouterr().err
