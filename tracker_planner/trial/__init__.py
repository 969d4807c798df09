"""Simulated trials: bag writing and reading, metrics from recorded data, the trial plot."""
