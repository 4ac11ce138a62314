"""Experiments: writing results, plotting, and (later) sweeps over seeds."""
