"""The one place where the wire law is chosen: single crystal or polycrystal, by the parameter set.

A parameter set with ``grain_count`` describes a polycrystalline wire
(:class:`~sma_opt.model.polycrystal.PolycrystalWire`); without it, the single crystal
(:class:`~sma_opt.model.wire.WireModel`). Both answer the same state-vector interface, which
is all the systems, the fit models, the observer and the MPC use:

``state_names``, ``n_states``, ``temperature_of(w)``, ``mean_fractions(w)``,
``transformation_strain_of(w)``, ``compliance_of(w)``, ``strain_of(w, stress)``,
``resistance_of(w, stress)``, ``rhs(w, stress, power)``, ``phase_rates_of(w, stress, T)``,
``expand_state(x+, x-, T)``.
"""

from __future__ import annotations

from sma_opt.model.polycrystal import PolycrystalWire, is_polycrystal
from sma_opt.model.rates import RateSmoothing
from sma_opt.model.wire import WireModel
from sma_opt.parameters import ParameterSet, ParameterView

WireLaw = WireModel | PolycrystalWire


def wire_law(params: ParameterSet | ParameterView, smoothing: RateSmoothing | None = None) -> WireLaw:
    """The wire model the parameter set asks for (see the module docstring)."""
    if is_polycrystal(params):
        return PolycrystalWire(params, smoothing)
    return WireModel(params, smoothing)
