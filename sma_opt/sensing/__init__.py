"""Resistance as the position sensor: the dissertation's linear mappings and their calibration."""

from sma_opt.sensing.calibration import calibrate_linear
from sma_opt.sensing.mapping import LinearMapping, MappingError, NozzleMapping, OpposingMapping
from sma_opt.sensing.nozzle_frame import deltas_to_xy, xy_to_deltas

__all__ = ["LinearMapping", "MappingError", "NozzleMapping", "OpposingMapping", "calibrate_linear", "deltas_to_xy", "xy_to_deltas"]
