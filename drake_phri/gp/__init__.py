"""Gaussian processes in pure NumPy/SciPy (no pydrake)."""
