"""Evaluation backends: how inequalities are evaluated over time (grid, interval, taylor)."""
