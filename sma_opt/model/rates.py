"""Transformation stresses and transition probabilities (dissertation 2.1.1.2).

The Mueller-Achenbach-Seelecke model treats each lattice element as sitting in
one of three parabolic Gibbs-energy wells (M-, A, M+) and hopping over the
barriers between them with Boltzmann probability. For a well of modulus E
whose minimum lies a stress distance ``d`` from its barrier, the escape rate is
the Boltzmann weight at the barrier over the probability mass in the well:

* martensite wells (one-sided, eq. 2.3)::

      p^{+-A} = (1/tau) exp(-a^2) / erfc(a),     a = q_M (sigma_M -+ sigma)

* austenite well (two-sided, corrected eq. 2.4)::

      p^{A+-} = (1/tau) exp(-a^2 | -b^2) / (erf(a) + erf(b)),
      a = q_A (sigma_A - sigma),   b = q_A (sigma_A + sigma)

with ``q = sqrt(V / (2 E k_B T))``. The printed eq. 2.4 uses sigma_M and E_M
in the numerator and a sum of erfc in the denominator; both are wrong (see
docs/corrections.md). The constant normalisations of the wells are absorbed in
``tau`` exactly as the print does.

Numerics: every rate is computed as a log-rate from :mod:`.special` and
exponentiated at the end, so nothing under- or overflows and nothing cancels.
Two smooth modifications keep the model finite and differentiable everywhere:

* Austenite-well continuation. Below the temperature where ``sigma_A(T)``
  reaches zero the austenite well has no width and ``erf(a) + erf(b) <= 0``.
  The well half-width ``sigma_A`` used in the austenite rates is replaced by
  the smooth floor ``sigma_A_eff = delta + delta * softplus((sigma_A - delta) / delta)``
  with ``delta = AUSTENITE_WELL_FLOOR`` (0.2 MPa): identical to sigma_A to
  relative 1e-9 in every rate once sigma_A > 6 MPa (tested), and a thin well of
  half-width delta below, from which austenite escapes quickly (at about
  7/tau stress-free, in equal parts to M+ and M-; at most ~sqrt(pi) u / tau
  under stress, the same bound as everywhere else).
* Floor. ``RATE_FLOOR`` = 1e-310 1/s is added to every rate so that rates stay
  strictly positive where ``exp`` underflows (a rate below 1e-300 1/s is zero
  for every purpose; the floor changes rates above 1e-300 by under 1e-10).

Optional smoothing (:class:`RateSmoothing`) adds a smooth ceiling on the rates
for optimisation and MPC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from sma_opt.model.special import log_erfc_ratio, log_gaussian_interval_mass, soft_floor, softplus
from sma_opt.parameters import ParameterSet

#: Boltzmann constant, J/K (exact SI value; Table 6 prints the older 1.38044e-23).
BOLTZMANN = 1.380649e-23

#: Smooth floor (K) on the temperature entering the rates, so that no trial state gives NaN.
TEMPERATURE_FLOOR = 20.0

#: Width (Pa) of the smooth floor on the austenite-well half-width sigma_A.
AUSTENITE_WELL_FLOOR = 0.2e6

#: Added to every rate (1/s) so that rates stay strictly positive where exp()
#: underflows. Changes rates above 1e-300 1/s by under 1e-10 relative.
RATE_FLOOR = 1e-310


@dataclass(frozen=True)
class RateSmoothing:
    """Smooth ceiling on the transition rates, for optimisation and MPC.

    Each rate ``p`` becomes ``p / (1 + (p / max_rate)**sharpness)**(1/sharpness)``:
    unchanged where ``p << max_rate``, saturating at ``max_rate`` above. Rates
    of the exact model reach 1e5 1/s far from the transformation stresses,
    which makes the ODE stiff; transformation still completes within a few
    ``1/max_rate`` seconds, far faster than the thermal time constant
    ``rho c R / (2 h)`` (80-300 ms for the 50 um sets).

    Attributes
    ----------
    max_rate : float
        Ceiling, 1/s (default 500 1/s: 2 ms, below one 400 Hz control step).
    sharpness : float
        Exponent of the soft minimum (larger: closer to a hard ``min``).
    """

    max_rate: float = 500.0
    sharpness: float = 2.0

    def __post_init__(self) -> None:
        if not (self.max_rate > 0 and math.isfinite(self.max_rate)):
            raise ValueError(f"RateSmoothing.max_rate must be a positive finite rate in 1/s, got {self.max_rate!r}")
        if not (0.5 <= self.sharpness <= 20):
            raise ValueError(f"RateSmoothing.sharpness must lie in [0.5, 20], got {self.sharpness!r}")

    def apply_log(self, log_rate):
        """Log of the smoothed rate, from the log of the exact rate."""
        excess = log_rate - math.log(self.max_rate)
        return log_rate - softplus(self.sharpness * excess) / self.sharpness


@dataclass(frozen=True)
class RateConstants:
    """The constants the transition probabilities depend on, in SI units."""

    activation_volume: float  # m^3
    attempt_time: float  # s
    modulus_austenite: float  # Pa
    modulus_martensite: float  # Pa
    transformation_stress_low: float  # Pa
    stress_temperature_slope: float  # Pa/K
    low_temperature: float  # K
    hysteresis_width: float  # Pa

    @classmethod
    def from_parameters(cls, params: ParameterSet) -> RateConstants:
        """Pick the rate constants out of a parameter set (raises for missing keys)."""
        return cls(**{name: params[name] for name in cls.__dataclass_fields__})

    def zero_stress_temperatures(self) -> tuple[float, float]:
        """Temperatures (K) where sigma_A and sigma_M cross zero.

        Above the second, stress-free martensite is unstable (it reverts to
        austenite on heating); below the first, stress-free austenite is
        unstable (it splits into M+ and M-).
        """
        t_sigma_a = self.low_temperature - self.transformation_stress_low / self.stress_temperature_slope
        t_sigma_m = t_sigma_a + self.hysteresis_width / self.stress_temperature_slope
        return t_sigma_a, t_sigma_m


def transformation_stresses(temperature, constants: RateConstants):
    """``sigma_A(T)`` (eq. 2.6) and ``sigma_M(T) = sigma_A - Delta_sigma`` (eq. 2.5), in Pa."""
    sigma_a = constants.transformation_stress_low + constants.stress_temperature_slope * (
        temperature - constants.low_temperature
    )
    return sigma_a, sigma_a - constants.hysteresis_width


def log_transition_rates(stress, temperature, constants: RateConstants):
    """Natural logs of ``(p+A, p-A, pA+, pA-)`` in log(1/s), exact but for the continuation.

    Parameters
    ----------
    stress : casadi expression
        Wire stress sigma, Pa (tension positive).
    temperature : casadi expression
        Wire temperature T, K (> 0).
    """
    c = constants
    # Integrators probe wild trial states; a smooth floor far below any physical
    # temperature (20 K; exact to 1e-17 K above 60 K) keeps sqrt(1/T) finite there.
    temperature = soft_floor(temperature, TEMPERATURE_FLOOR, 1.0)
    q_m = ca.sqrt(c.activation_volume / (2.0 * c.modulus_martensite * BOLTZMANN * temperature))
    q_a = q_m * ca.sqrt(c.modulus_martensite / c.modulus_austenite)  # ca: constants may be symbolic when fitting
    sigma_a, sigma_m = transformation_stresses(temperature, c)
    log_tau = ca.log(c.attempt_time)

    # Martensite wells, eq. 2.3.
    log_p_plus_a = log_erfc_ratio(q_m * (sigma_m - stress)) - log_tau
    log_p_minus_a = log_erfc_ratio(q_m * (sigma_m + stress)) - log_tau

    # Austenite well, corrected eq. 2.4, with the smooth continuation of its width.
    delta = AUSTENITE_WELL_FLOOR
    sigma_a_eff = soft_floor(sigma_a, delta, 1.0 / delta)
    width = 2.0 * q_a * sigma_a_eff  # a + b > 0
    a = q_a * (sigma_a_eff - stress)
    b = q_a * (sigma_a_eff + stress)
    # Inside the well (a, b >= 0): erf(a) + erf(b) is a sum of non-negatives.
    # (Clamps keep the branches not taken finite, with margins so that no clamp
    # is active, with its ambiguous derivative, where its branch is taken.)
    a_in, b_in = ca.fmax(a, -0.5), ca.fmax(b, -0.5)
    log_inside = ca.log(ca.fmax(ca.erf(a_in) + ca.erf(b_in), 1e-300))
    inside_plus = -(a_in**2) - log_inside
    inside_minus = -(b_in**2) - log_inside
    # Outside (|sigma| > sigma_A): the near barrier is u = q_A(|sigma| - sigma_A) past.
    u = q_a * ca.fabs(stress) - 0.5 * width
    log_mass = log_gaussian_interval_mass(u, width)
    near = -log_mass
    far = -width * (2.0 * ca.fmax(u, -0.25) + width) - log_mass
    tension = stress > 0
    inside = ca.logic_and(a >= 0, b >= 0)
    log_p_a_plus = ca.if_else(inside, inside_plus, ca.if_else(tension, near, far)) - log_tau
    log_p_a_minus = ca.if_else(inside, inside_minus, ca.if_else(tension, far, near)) - log_tau
    return log_p_plus_a, log_p_minus_a, log_p_a_plus, log_p_a_minus


def transition_rates(stress, temperature, constants: RateConstants, smoothing: RateSmoothing | None = None):
    """Transition probabilities ``(p+A, p-A, pA+, pA-)`` in 1/s, strictly positive.

    With ``smoothing`` given, each rate passes through its smooth ceiling.
    """
    rates = []
    for log_rate in log_transition_rates(stress, temperature, constants):
        if smoothing is not None:
            log_rate = smoothing.apply_log(log_rate)
        rates.append(ca.exp(log_rate) + RATE_FLOOR)
    return tuple(rates)
