"""PredictedBallBand through its ports: the band's ends and the predicted ball on the plank
as it is posed, clipped at the plank's ends, nothing without a prediction; its Meshcat
objects. (In a child process: it holds a Meshcat, which ends with the process.)"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

L, HEIGHT, RADIUS = 1.2, 0.03, 0.02
X_WP = RigidTransform(RollPitchYaw(0.0, -0.2, 0.05), [0.8, 0.19, 0.95])
CASES = {  # name: (d, std of d)
    "middle": (0.4, 0.05),
    "clipped": (0.95, 0.1),
    "none": (np.nan, 0.1),
}


def _child(out: Path) -> None:
    from drake_phri.experiments.viewer import start_meshcat
    from drake_phri.systems.predicted_ball_band import PredictedBallBand

    meshcat = start_meshcat()
    band = PredictedBallBand(meshcat, 1, L, HEIGHT, RADIUS)
    context = band.CreateDefaultContext()
    band.GetInputPort("body_poses").FixValue(context, [RigidTransform(), X_WP])
    results = {}
    for name, (d, sd) in CASES.items():
        mean, std = np.zeros(7), np.ones(7)
        mean[4], std[4] = d, sd
        band.GetInputPort("next_state_mean").FixValue(context, mean)
        band.GetInputPort("next_state_std").FixValue(context, std)
        results[f"{name}_ends"] = band.GetOutputPort("band_ends").Eval(context)
        results[f"{name}_ball"] = band.GetOutputPort("predicted_ball").Eval(context)
        band.ForcedPublish(context)
    results["paths"] = np.array([meshcat.HasPath(p) for p in band.paths()])
    np.savez(out / "band.npz", **results)


def _point(d: float) -> np.ndarray:
    return X_WP.multiply([d * L, 0.0, HEIGHT])


def test_the_band_spans_two_sigmas_of_d_on_the_posed_plank(tmp_path):
    done = subprocess.run([sys.executable, __file__, str(tmp_path)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    out = np.load(tmp_path / "band.npz")
    assert out["paths"].all()
    ends = out["middle_ends"]
    assert ends[:3] == pytest.approx(_point(0.3), abs=1e-12)
    assert ends[3:] == pytest.approx(_point(0.5), abs=1e-12)
    assert out["middle_ball"] == pytest.approx(_point(0.4), abs=1e-12)
    assert np.linalg.norm(ends[3:] - ends[:3]) == pytest.approx(0.2 * L)
    clipped = out["clipped_ends"]
    assert clipped[:3] == pytest.approx(_point(0.75), abs=1e-12)
    assert clipped[3:] == pytest.approx(_point(1.0), abs=1e-12)  # the partner's grip
    assert np.all(np.isnan(out["none_ends"])) and np.all(np.isnan(out["none_ball"]))


if __name__ == "__main__":
    _child(Path(sys.argv[1]))
