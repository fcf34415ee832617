"""Adhesive bonds and pre-load for wire attachment (dissertation 1.3.2.3, eqs. 1.26-1.30). SI units."""

from __future__ import annotations

import math


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (value > 0 and math.isfinite(value)):
        raise ValueError(f"{name} must be positive and finite, got {value}")
    return value


def bond_area(diameter: float, bond_length: float) -> float:
    """Bonded surface of the wire, m^2: ``pi d L_adh`` (eq. 1.26)."""
    return math.pi * _positive("diameter", diameter) * _positive("bond_length", bond_length)


def max_wire_force(yield_stress: float, diameter: float) -> float:
    """Largest force the wire carries, N: ``sigma_y pi (d/2)^2`` (eq. 1.27)."""
    return _positive("yield_stress", yield_stress) * math.pi * (_positive("diameter", diameter) / 2.0) ** 2


def bond_force(shear_strength: float, diameter: float, bond_length: float) -> float:
    """Force at which the bond fails in shear, N: ``tau_F A_s`` (eq. 1.28)."""
    return _positive("shear_strength", shear_strength) * bond_area(diameter, bond_length)


def bond_length(yield_stress: float, diameter: float, shear_strength: float) -> float:
    """Shortest bond that holds the wire up to its yield force, m: ``sigma_y d / (4 tau_F)`` (eq. 1.29)."""
    return _positive("yield_stress", yield_stress) * _positive("diameter", diameter) / (4.0 * _positive("shear_strength", shear_strength))


def preload_force(pre_stress: float, wire_radius: float, strands: int = 6) -> float:
    """Compressive joint pre-load, N, that tensions ``strands`` wires to ``pre_stress`` (eq. 1.30: 6 for the nozzle)."""
    if strands < 1:
        raise ValueError(f"strands must be at least 1, got {strands}")
    return strands * _positive("pre_stress", pre_stress) * math.pi * _positive("wire_radius", wire_radius) ** 2
