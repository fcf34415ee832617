"""The 1-D clamped wire of Appendix B (conduction into the clamps) and its grids."""

from sma_opt.thermal.clamped import END_CONDITIONS, ClampedWire, boundary_layer_length, isotherm_distance
from sma_opt.thermal.grid import GridError, HalfWireGrid

__all__ = ["ClampedWire", "HalfWireGrid", "GridError", "END_CONDITIONS", "boundary_layer_length", "isotherm_distance"]
