"""The paper's learning method in pure NumPy/SciPy (no pydrake)."""
