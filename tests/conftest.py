"""Test-wide settings: a stray remote package reference must fail fast."""

import os

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")
os.environ.setdefault("MPLBACKEND", "Agg")
# Must be set before NumPy loads OpenBLAS (see the Makefile).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
