"""Closed-loop runs, the paper's experiments, metrics, figures and the report."""
