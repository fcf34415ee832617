"""sma-opt: design, identification and model-predictive control of SMA wire actuators.

The top-level names are imported lazily, so ``import sma_opt`` is quick and
pulls in neither CasADi nor matplotlib::

    import sma_opt
    params = sma_opt.load_parameters("furst2012_opposing")
    wire = sma_opt.WireModel(params)                      # exact rates
    smooth = sma_opt.WireModel(params, sma_opt.RateSmoothing())  # for MPC
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "load_parameters": "sma_opt.parameters",
    "available_sets": "sma_opt.parameters",
    "ParameterSet": "sma_opt.parameters",
    "WireModel": "sma_opt.model.wire",
    "RateSmoothing": "sma_opt.model.rates",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sma_opt' has no attribute '{name}'")
