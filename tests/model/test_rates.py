"""Transition probabilities against a 60-digit mpmath oracle of the corrected eqs. 2.3-2.4."""

from __future__ import annotations

import casadi as ca
import mpmath as mp
import numpy as np
import pytest

from sma_opt.model.rates import BOLTZMANN, RateConstants, RateSmoothing, transformation_stresses, transition_rates

mp.mp.dps = 60

STRESS_GRID = np.linspace(-1000e6, 1500e6, 101)  # Pa
TEMPERATURE_GRID = np.linspace(250.0, 550.0, 61)  # K
#: Where sigma_A(T) is below this, the rates follow the documented continuation, not eq. 2.4.
PHYSICAL_SIGMA_A = 6e6  # Pa


def exact_rates(stress: float, temperature: float, c: RateConstants) -> tuple[list[mp.mpf], float]:
    """Corrected eqs. 2.3-2.4 in 60-digit arithmetic, straight from their definition.

    erf(a) + erf(b) is rewritten as erfc(-a) - erfc(b) (a < 0) or erfc(-b) - erfc(a)
    (b < 0): identities, not approximations, so mpmath's arbitrary exponent range
    keeps every digit.
    """
    sigma, temp = mp.mpf(stress), mp.mpf(temperature)
    kt = mp.mpf(BOLTZMANN) * temp
    q_m = mp.sqrt(mp.mpf(c.activation_volume) / (2 * mp.mpf(c.modulus_martensite) * kt))
    q_a = mp.sqrt(mp.mpf(c.activation_volume) / (2 * mp.mpf(c.modulus_austenite) * kt))
    sigma_a = mp.mpf(c.transformation_stress_low) + mp.mpf(c.stress_temperature_slope) * (temp - mp.mpf(c.low_temperature))
    sigma_m = sigma_a - mp.mpf(c.hysteresis_width)
    tau = mp.mpf(c.attempt_time)

    def martensite(a):
        return mp.exp(-a * a) / mp.erfc(a) / tau

    a, b = q_a * (sigma_a - sigma), q_a * (sigma_a + sigma)
    if a < 0:
        normaliser = mp.erfc(-a) - mp.erfc(b)
    elif b < 0:
        normaliser = mp.erfc(-b) - mp.erfc(a)
    else:
        normaliser = mp.erf(a) + mp.erf(b)
    rates = [
        martensite(q_m * (sigma_m - sigma)),
        martensite(q_m * (sigma_m + sigma)),
        mp.exp(-a * a) / normaliser / tau,
        mp.exp(-b * b) / normaliser / tau,
    ]
    return rates, float(sigma_a)


def _rate_functions(constants: RateConstants, smoothing: RateSmoothing | None = None):
    stress, temperature = ca.SX.sym("stress"), ca.SX.sym("temperature")
    rates = ca.vertcat(*transition_rates(stress, temperature, constants, smoothing))
    value = ca.Function("rates", [stress, temperature], [rates])
    jacobian = ca.Function("rates_jacobian", [stress, temperature], [ca.jacobian(rates, ca.vertcat(stress, temperature))])
    return value, jacobian


def _grid_values(function) -> np.ndarray:
    sigma, temp = np.meshgrid(STRESS_GRID, TEMPERATURE_GRID, indexing="ij")
    mapped = function.map(sigma.size)
    return np.array(mapped(sigma.ravel(), temp.ravel()))


def test_rates_match_oracle_to_1e_9(shipped_params):
    constants = RateConstants.from_parameters(shipped_params)
    value, _ = _rate_functions(constants)
    ours = _grid_values(value)  # (4, N)
    sigma, temp = np.meshgrid(STRESS_GRID, TEMPERATURE_GRID, indexing="ij")
    worst, compared = 0.0, 0
    for k, (s, t) in enumerate(zip(sigma.ravel(), temp.ravel())):
        exact, sigma_a = exact_rates(s, t, constants)
        if sigma_a < PHYSICAL_SIGMA_A:
            continue
        for i in range(4):
            if exact[i] > 1e-300:
                worst = max(worst, abs(ours[i, k] / float(exact[i]) - 1.0))
                compared += 1
    assert compared > 10_000
    assert worst < 1e-9


@pytest.mark.parametrize("smoothing", [None, RateSmoothing()], ids=["exact", "smoothed"])
def test_rates_and_gradients_finite_and_positive_everywhere(shipped_params, smoothing):
    constants = RateConstants.from_parameters(shipped_params)
    value, jacobian = _rate_functions(constants, smoothing)
    rates = _grid_values(value)
    jac = _grid_values(jacobian)
    assert np.all(np.isfinite(rates)) and np.all(rates > 0)
    assert np.all(np.isfinite(jac))
    if smoothing is not None:
        assert np.all(rates <= smoothing.max_rate * (1 + 1e-12))


def test_gradient_matches_oracle(shipped_params):
    constants = RateConstants.from_parameters(shipped_params)
    _, jacobian = _rate_functions(constants)
    t_zero_a, t_zero_m = constants.zero_stress_temperatures()
    checked = 0
    for temperature in [t_zero_m - 20, t_zero_m + 5, t_zero_m + 60]:
        sigma_a, sigma_m = (float(v) for v in transformation_stresses(temperature, constants))
        if sigma_a < PHYSICAL_SIGMA_A:
            continue
        for stress in [-sigma_a - 3e6, -0.5 * sigma_a, 0.0, sigma_m + 2e6, 0.5 * (sigma_a + sigma_m), sigma_a + 4e6]:
            ours = np.array(jacobian(stress, temperature))
            for i in range(4):
                rate_i = lambda s, t, i=i: exact_rates(s, t, constants)[0][i]
                d_sigma = mp.diff(lambda s: rate_i(s, temperature), mp.mpf(stress), h=mp.mpf(1e-3))
                d_temp = mp.diff(lambda t: rate_i(stress, t), mp.mpf(temperature), h=mp.mpf(1e-9))
                for got, exact in ((ours[i, 0], d_sigma), (ours[i, 1], d_temp)):
                    if abs(exact) > 1e-250:
                        assert got == pytest.approx(float(exact), rel=1e-7)
                        checked += 1
    assert checked > 50


def test_austenite_continuation_is_smooth_positive_and_splits_evenly(shipped_params):
    """Below T(sigma_A = 0) the austenite well is floored: A escapes fast, to M+ and M- equally at zero stress."""
    constants = RateConstants.from_parameters(shipped_params)
    value, jacobian = _rate_functions(constants)
    t_zero_a, _ = constants.zero_stress_temperatures()
    temps = np.linspace(t_zero_a - 30, t_zero_a + 10, 401)
    rates = np.array(value.map(temps.size)(np.zeros_like(temps), temps))
    assert np.all(np.isfinite(rates)) and np.all(rates > 0)
    np.testing.assert_allclose(rates[2], rates[3], rtol=1e-12)  # pA+ = pA- at zero stress
    cold = temps < t_zero_a - 5
    assert np.all(rates[2, cold] > 1.0 / constants.attempt_time)  # faster than 1/tau
    assert np.all(rates[2] < 20.0 / constants.attempt_time)  # but bounded (no 1/0 blow-up)
    # Smooth through the continuation: the exact derivative matches central differences
    # of the values on a 1 mK grid across T(sigma_A = 0), so there is no jump or kink.
    fine = np.linspace(t_zero_a - 2.0, t_zero_a + 2.0, 4001)
    step = fine[1] - fine[0]
    values = np.array(value.map(fine.size)(np.zeros_like(fine), fine))[2]
    slopes = np.array(jacobian.map(fine.size)(np.zeros_like(fine), fine))[2, 1::2]
    central = (values[2:] - values[:-2]) / (2 * step)
    np.testing.assert_allclose(slopes[1:-1], central, rtol=2e-3, atol=1e-6 * np.max(np.abs(central)))
    # Under stress, A goes to the variant the stress favours.
    tensile = np.array(value(200e6, t_zero_a - 10)).ravel()
    assert tensile[2] > 1e3 * tensile[3]


def test_transformation_stresses_eq_2_5_2_6(shipped_params):
    c = RateConstants.from_parameters(shipped_params)
    sigma_a, sigma_m = transformation_stresses(c.low_temperature + 10.0, c)
    assert float(sigma_a) == pytest.approx(c.transformation_stress_low + 10.0 * c.stress_temperature_slope, rel=1e-15)
    assert float(sigma_a) - float(sigma_m) == pytest.approx(c.hysteresis_width, rel=1e-12)
    t_a, t_m = c.zero_stress_temperatures()
    assert float(transformation_stresses(t_a, c)[0]) == pytest.approx(0.0, abs=1e-3)
    assert float(transformation_stresses(t_m, c)[1]) == pytest.approx(0.0, abs=1e-3)


def test_smoothing_ceiling_leaves_slow_rates_alone(shipped_params):
    constants = RateConstants.from_parameters(shipped_params)
    exact, _ = _rate_functions(constants)
    smooth, _ = _rate_functions(constants, RateSmoothing(max_rate=500.0))
    _, t_zero_m = constants.zero_stress_temperatures()
    sigma_a, sigma_m = (float(v) for v in transformation_stresses(t_zero_m + 30, constants))
    for stress in [sigma_m + 20e6, 0.5 * (sigma_a + sigma_m), sigma_a - 20e6]:  # inside the hysteresis: slow
        e = np.array(exact(stress, t_zero_m + 30)).ravel()
        s = np.array(smooth(stress, t_zero_m + 30)).ravel()
        slow = e < 5.0
        np.testing.assert_allclose(s[slow], e[slow], rtol=1e-4)


def test_smoothing_rejects_bad_settings():
    with pytest.raises(ValueError, match="max_rate"):
        RateSmoothing(max_rate=0.0)
    with pytest.raises(ValueError, match="sharpness"):
        RateSmoothing(sharpness=100.0)
