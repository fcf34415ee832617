"""Figures (the only part of the library that imports matplotlib)."""

from sma_opt.plotting.simulation import plot_simulation

__all__ = ["plot_simulation"]
