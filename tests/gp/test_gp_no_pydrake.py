"""drake_phri.gp must stay importable and usable without pydrake."""

import subprocess
import sys

CODE = """
import sys
import numpy as np
import drake_phri.gp as g
gp = g.GaussianProcess(n_restarts=0).fit(np.arange(5.0)[:, None], np.sin(np.arange(5.0)))
gp.predict_uncertain(np.zeros(1), np.eye(1))
bad = sorted(m for m in sys.modules if m == "pydrake" or m.startswith("pydrake."))
print("PYDRAKE:" + ",".join(bad))
"""


def test_gp_never_imports_pydrake():
    out = subprocess.run(
        [sys.executable, "-c", CODE], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    assert "PYDRAKE:\n" in out or out.strip().endswith("PYDRAKE:"), out
