"""Parameter sets: immutable, with SI units and sources (see :mod:`.parameter_set`)."""

from sma_opt.parameters.parameter_set import Parameter, ParameterSet, ParameterView, available_sets, load_parameters
from sma_opt.parameters.schema import SPECS, WIRE_KEYS, ParameterSpec

__all__ = ["Parameter", "ParameterSet", "ParameterView", "ParameterSpec", "SPECS", "WIRE_KEYS", "available_sets", "load_parameters"]
