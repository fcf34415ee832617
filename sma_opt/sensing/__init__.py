"""Resistance as the position sensor: the dissertation's linear mappings and their calibration."""

from sma_opt.sensing.calibration import calibrate_linear
from sma_opt.sensing.mapping import LinearMapping, MappingError, OpposingMapping

__all__ = ["LinearMapping", "MappingError", "OpposingMapping", "calibrate_linear"]
