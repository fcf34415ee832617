"""What heat-sinking clamps cost a design: usable stroke and resistance per length against wire length and power.

The actuator case: a wire under a constant bias stress (a dead load), fully detwinned M+ when cold,
heated by a constant power per length until steady. Its usable stroke is the strain it recovers,
``eps_cold - eps_hot``; with isothermal clamps the ends stay cold and martensitic, so a short wire
recovers less. :func:`end_loss` computes one case with the 1-D clamped wire and the same case
for the lumped wire (adiabatic ends: the whole wire transforms), so a design problem can scale its
stroke by ``stroke_ratio``; :func:`design_chart` sweeps lengths and powers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sma_opt.parameters import ParameterSet
from sma_opt.thermal.clamped import ClampedWire
from sma_opt.thermal.grid import GridError, HalfWireGrid

#: Grid of the chart (first cell m, growth, largest cell m): the "fine" grid of reports/thermal/grid.md,
#: whose usable stroke is within 0.006 of the finest grid's (the default grid's within 0.013).
CHART_GRID = (2.5e-5, 1.1, 2e-3)

#: Heating time (s) to the steady state: many thermal time constants rho c R / (2 h) (about 1 s for
#: the shipped 100 um set) and the transformation's own time scale.
STEADY_HEATING_S = 30.0


@dataclass(frozen=True)
class EndLoss:
    """One design-chart point (SI; ``resistance_*`` in ohm per metre of nominal length)."""

    length_m: float
    power_W_per_m: float
    stress_Pa: float
    stroke: float
    lumped_stroke: float
    stroke_ratio: float
    austenite_fraction_hot: float
    resistance_cold_ohm_per_m: float
    resistance_hot_ohm_per_m: float
    lumped_resistance_hot_ohm_per_m: float

    def to_dict(self) -> dict:
        return asdict(self)


def end_loss(params: ParameterSet, length_m: float, power_W_per_m: float, stress_Pa: float = 150e6,
             end: str | float = "isothermal", grid: HalfWireGrid | None = None) -> EndLoss:
    """Usable stroke and resistance per length of a clamped wire against the lumped wire.

    Parameters
    ----------
    params : ParameterSet
        Wire parameters (SI, with thermal_conductivity); wire_length is replaced by ``length_m``.
    length_m : float
        Wire length between the clamps (m).
    power_W_per_m : float
        Joule heating per unit length (W/m; 1 W/m = 0.001 W/mm).
    stress_Pa : float
        Bias stress carried throughout (Pa, >= 0).
    """
    if not stress_Pa >= 0:
        raise GridError(f"stress_Pa must be >= 0, got {stress_Pa}")
    if not power_W_per_m >= 0:
        raise GridError(f"power_W_per_m must be >= 0 (W/m), got {power_W_per_m}")
    grid = grid or HalfWireGrid.stretched(length_m, *CHART_GRID)
    cold_state = None
    results = {}
    for label, ends, g in (("clamped", end, grid), ("lumped", "adiabatic", HalfWireGrid.uniform(length_m, 1))):
        wire = ClampedWire(params, g, ends)
        cold_state = wire.uniform_state(1.0, 0.0, params["ambient_temperature"])
        hot_state = wire.steady_state(stress_Pa, power_W_per_m, start=cold_state, duration_s=STEADY_HEATING_S)
        results[label] = {
            "stroke": float(wire.mean_strain(cold_state, stress_Pa) - wire.mean_strain(hot_state, stress_Pa)),
            "austenite": float(wire.austenite_fraction(hot_state)),
            "r_cold": float(wire.resistance(cold_state, stress_Pa)) / length_m,
            "r_hot": float(wire.resistance(hot_state, stress_Pa)) / length_m,
        }
    clamped, lumped = results["clamped"], results["lumped"]
    ratio = clamped["stroke"] / lumped["stroke"] if abs(lumped["stroke"]) > 1e-12 else 0.0
    return EndLoss(float(length_m), float(power_W_per_m), float(stress_Pa), clamped["stroke"], lumped["stroke"], ratio,
                   clamped["austenite"], clamped["r_cold"], clamped["r_hot"], lumped["r_hot"])


def design_chart(params: ParameterSet, lengths_m, powers_W_per_m, stress_Pa: float = 150e6,
                 end: str | float = "isothermal", progress: bool = False) -> list[EndLoss]:
    """:func:`end_loss` for every length and power (lengths outer)."""
    cases = [(float(L), float(p)) for L in np.atleast_1d(lengths_m) for p in np.atleast_1d(powers_W_per_m)]
    if progress:
        from tqdm import tqdm

        cases = tqdm(cases, desc="design chart", unit="case")
    return [end_loss(params, L, p, stress_Pa, end) for L, p in cases]
