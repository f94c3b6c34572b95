"""Test-wide settings: a stray remote package reference must fail fast."""

import os

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "lcm:meshcat")
os.environ.setdefault("MPLBACKEND", "Agg")
