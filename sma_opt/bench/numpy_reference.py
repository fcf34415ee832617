"""A plain numpy/scipy.special evaluation of the wire right-hand side: the benchmark baseline.

Written the way a careful user would write it without CasADi: vectorised numpy
with ``scipy.special.erfcx`` for the Gaussian tails, and central finite
differences for the Jacobian. It implements the same rates as
:mod:`sma_opt.model.rates` (same corrected eq. 2.4, same continuation of the
austenite well, no smoothing) but shares no code with it, so the benchmark's
agreement figure is also a cross-check of the CasADi expressions.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

from sma_opt.model.rates import AUSTENITE_WELL_FLOOR, BOLTZMANN
from sma_opt.parameters import ParameterSet


def _softplus(z: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, z)


def rates_numpy(stress: np.ndarray, temperature: np.ndarray, p: ParameterSet) -> tuple[np.ndarray, ...]:
    """``(p+A, p-A, pA+, pA-)`` in 1/s for arrays of stress (Pa) and temperature (K)."""
    stress = np.asarray(stress, dtype=float)
    temperature = np.asarray(temperature, dtype=float)
    kt = BOLTZMANN * temperature
    q_m = np.sqrt(p["activation_volume"] / (2 * p["modulus_martensite"] * kt))
    q_a = np.sqrt(p["activation_volume"] / (2 * p["modulus_austenite"] * kt))
    sigma_a = p["transformation_stress_low"] + p["stress_temperature_slope"] * (temperature - p["low_temperature"])
    sigma_m = sigma_a - p["hysteresis_width"]
    tau = p["attempt_time"]

    def martensite(a: np.ndarray) -> np.ndarray:
        with np.errstate(all="ignore"):  # the branch np.where discards may be 0/0
            return np.where(a >= 0, 1.0 / special.erfcx(np.abs(a)), np.exp(-a * a) / special.erfc(a)) / tau

    sigma_a_eff = AUSTENITE_WELL_FLOOR * (1.0 + _softplus(sigma_a / AUSTENITE_WELL_FLOOR - 1.0))
    a = q_a * (sigma_a_eff - stress)
    b = q_a * (sigma_a_eff + stress)
    width = a + b
    with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
        inside_den = special.erf(a) + special.erf(b)
        inside_plus = np.exp(-a * a) / inside_den
        inside_minus = np.exp(-b * b) / inside_den
        u = np.maximum(np.maximum(-a, -b), 0.0)  # distance past the near barrier
        mass = special.erfcx(u) - np.exp(-width * (2 * u + width)) * special.erfcx(u + width)
        near = 1.0 / mass
        far = np.exp(-width * (2 * u + width)) / mass
    inside = (a >= 0) & (b >= 0)
    tension = stress > 0
    p_a_plus = np.where(inside, inside_plus, np.where(tension, near, far)) / tau
    p_a_minus = np.where(inside, inside_minus, np.where(tension, far, near)) / tau
    return martensite(q_m * (sigma_m - stress)), martensite(q_m * (sigma_m + stress)), p_a_plus, p_a_minus


def rhs_numpy(state: np.ndarray, inputs: np.ndarray, p: ParameterSet) -> np.ndarray:
    """Right-hand side for arrays ``state (3, N)`` = [x+, x-, T] and ``inputs (2, N)`` = [stress Pa, power W]."""
    x_plus, x_minus, temperature = state
    stress, power = inputs
    p_plus_a, p_minus_a, p_a_plus, p_a_minus = rates_numpy(stress, temperature, p)
    x_a = 1.0 - x_plus - x_minus
    dx_plus = -x_plus * p_plus_a + x_a * p_a_plus
    dx_minus = -x_minus * p_minus_a + x_a * p_a_minus
    volume = math.pi * p["wire_radius"] ** 2 * p["wire_length"]
    heat = (
        -2 * p["convection_coefficient"] * (temperature - p["ambient_temperature"]) / p["wire_radius"]
        + power / volume
        + p["density"] * p["latent_heat"] * (dx_plus + dx_minus)
    )
    return np.vstack([dx_plus, dx_minus, heat / (p["density"] * p["specific_heat"])])


def jacobian_numpy(state: np.ndarray, inputs: np.ndarray, p: ParameterSet) -> np.ndarray:
    """``d rhs / d state`` by central differences, shape (3, 3, N)."""
    scales = np.array([1e-6, 1e-6, 1e-4])  # phase fractions, K
    out = np.empty((3, 3, state.shape[1]))
    for j, step in enumerate(scales):
        up, down = state.copy(), state.copy()
        up[j] += step
        down[j] -= step
        out[:, j, :] = (rhs_numpy(up, inputs, p) - rhs_numpy(down, inputs, p)) / (2 * step)
    return out
