"""Physics of one wire, integrated with scipy's Radau (an integrator independent of CasADi).

Tolerances: the single-crystal model transforms by thermal activation a few MPa
(a few thermal widths 1/q, q ~ 0.3-0.5 /MPa) before the barrier stress is
reached, and the strain rates here are slow, so plateaus sit within ~10 MPa of
sigma_A and sigma_M; we allow 15 MPa. Phase fractions are checked to the
integrator tolerance (1e-8).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sma_opt.model.wire import WireModel


def _integrate(rhs: ca.Function, jac: ca.Function, y0, t_end: float, drive, n_out: int = 2001):
    """Integrate d y/dt = rhs(y, drive(t)) with Radau and the exact CasADi Jacobian."""
    sol = solve_ivp(
        lambda t, y: np.array(rhs(y, drive(t))).ravel(),
        (0.0, t_end),
        np.asarray(y0, dtype=float),
        method="Radau",
        jac=lambda t, y: np.array(jac(y, drive(t))),
        rtol=1e-8,
        atol=1e-10,
        dense_output=True,
        max_step=t_end / 200,
    )
    assert sol.success, sol.message
    times = np.linspace(0.0, t_end, n_out)
    return times, sol.sol(times)


def _phase_system(wire: WireModel, controlled: str):
    """Phase fractions at a prescribed temperature; inputs [strain or stress, temperature]."""
    x, inputs = ca.SX.sym("x", 2), ca.SX.sym("inputs", 2)
    stress = wire.stress(inputs[0], x[0], x[1]) if controlled == "strain" else inputs[0]
    rates = ca.vertcat(*wire.phase_rates(x[0], x[1], stress, inputs[1]))
    rhs = ca.Function("phase_rhs", [x, inputs], [rates])
    jac = ca.Function("phase_rhs_jacobian", [x, inputs], [ca.jacobian(rates, x)])
    stress_of = ca.Function("stress_of", [x, inputs], [stress])
    return rhs, jac, stress_of


def _assert_fractions_valid(x_plus, x_minus, tol=1e-8):
    assert np.all(x_plus >= -tol) and np.all(x_minus >= -tol)
    assert np.all(x_plus + x_minus <= 1.0 + tol)


@pytest.fixture
def wire(shipped_params):
    return WireModel(shipped_params)


@pytest.mark.parametrize("kelvin_above", [15.0, 35.0, 55.0])
def test_isothermal_strain_cycle_plateaus_at_sigma_a_and_sigma_m(wire, kelvin_above):
    """Slow strain-controlled load-unload, superelastic: plateaus near sigma_A(T) on loading, sigma_M(T) on unloading."""
    _, t_zero_m = wire.rate_constants.zero_stress_temperatures()
    temperature = t_zero_m + kelvin_above
    rhs, jac, stress_of = _phase_system(wire, "strain")
    max_strain = 1.5 * wire.params["transformation_strain"] + 0.01
    half = 200.0  # s per branch: strain rate ~2e-4 /s, quasi-static
    drive = lambda t: [max_strain * (t / half if t < half else 2.0 - t / half), temperature]
    times, (x_plus, x_minus) = _integrate(rhs, jac, [0.0, 0.0], 2 * half, drive)
    stress = np.array([float(stress_of([xp, xm], drive(t))) for t, xp, xm in zip(times, x_plus, x_minus)])
    _assert_fractions_valid(x_plus, x_minus)
    mid = (x_plus > 0.25) & (x_plus < 0.75)
    loading, unloading = mid & (times < half), mid & (times > half)
    sigma_a, sigma_m = (float(v) for v in wire.transformation_stresses(temperature))
    assert np.median(stress[loading]) == pytest.approx(sigma_a, abs=15e6)
    assert np.median(stress[unloading]) == pytest.approx(sigma_m, abs=15e6)
    assert x_plus.max() > 0.99  # fully transformed at the top of the cycle
    assert x_plus[-1] < 0.01  # and back to austenite at zero strain


def test_heating_stress_free_martensite_reverts_above_t_sigma_m_zero(wire):
    """sigma_M(T) = 0 at T_M0: stress-free M+ becomes austenite on heating through T_M0."""
    _, t_zero_m = wire.rate_constants.zero_stress_temperatures()
    rhs, jac, _ = _phase_system(wire, "stress")
    start, rate = t_zero_m - 30.0, 0.5  # K, K/s
    drive = lambda t: [0.0, start + rate * t]
    times, (x_plus, x_minus) = _integrate(rhs, jac, [1.0, 0.0], 120.0, drive)
    _assert_fractions_valid(x_plus, x_minus)
    temps = start + rate * times
    x_a = 1.0 - x_plus - x_minus
    assert np.all(x_a[temps < t_zero_m - 5.0] < 0.01)
    assert np.all(x_a[temps > t_zero_m + 5.0] > 0.99)
    t_half = np.interp(0.5, x_a, temps)
    assert t_half == pytest.approx(t_zero_m, abs=3.0)


def test_cooling_stress_free_austenite_ends_twinned(wire):
    """Below T_A0 (sigma_A = 0) stress-free austenite splits into equal M+ and M-."""
    t_zero_a, _ = wire.rate_constants.zero_stress_temperatures()
    rhs, jac, _ = _phase_system(wire, "stress")
    start, rate = t_zero_a + 20.0, -0.5
    drive = lambda t: [0.0, start + rate * t]
    times, (x_plus, x_minus) = _integrate(rhs, jac, [0.0, 0.0], 100.0, drive)
    _assert_fractions_valid(x_plus, x_minus)
    temps = start + rate * times
    assert np.all(x_plus[temps > t_zero_a + 5.0] < 0.01)  # austenite is metastable above T_A0
    assert x_plus[-1] == pytest.approx(0.5, abs=1e-3)
    assert x_minus[-1] == pytest.approx(0.5, abs=1e-3)
    assert x_plus[-1] + x_minus[-1] > 0.998


def test_joule_heating_against_steady_temperature(wire):
    """Full heat balance: constant power settles at T_0 + P / (h 2 pi R L); hot enough, stress-free M+ reverts."""
    rhs, jac = wire.rhs_stress_function, None
    state, inputs = ca.SX.sym("s", 3), ca.SX.sym("u", 2)
    jac = ca.Function("wire_jac", [state, inputs], [ca.jacobian(rhs(state, inputs), state)])
    p = wire.params
    _, t_zero_m = wire.rate_constants.zero_stress_temperatures()
    surface_conductance = p["convection_coefficient"] * 2 * np.pi * p["wire_radius"] * p["wire_length"]
    for target, expect_austenite in ((t_zero_m + 25.0, True), (t_zero_m - 10.0, False)):
        power = (target - p["ambient_temperature"]) * surface_conductance
        t_end = 40 * wire.thermal_time_constant + 2.0
        times, (x_plus, x_minus, temperature) = _integrate(rhs, jac, [1.0, 0.0, p["ambient_temperature"]], t_end, lambda t: [0.0, power])
        _assert_fractions_valid(x_plus, x_minus)
        assert wire.steady_temperature(power) == pytest.approx(target, rel=1e-12)
        assert temperature[-1] == pytest.approx(target, abs=0.01)
        assert (1.0 - x_plus[-1] - x_minus[-1] > 0.99) == expect_austenite
        if expect_austenite:
            # Latent heat: the endothermic M -> A transformation holds the temperature back while it runs.
            no_latent = target - (target - p["ambient_temperature"]) * np.exp(-times / wire.thermal_time_constant)
            assert np.min(temperature - no_latent) < -1.0
