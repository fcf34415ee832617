"""Algebraic relations of one wire: stress-strain, elastic strain, resistance, heat-balance signs."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from sma_opt.model.wire import WireModel
from sma_opt.parameters import load_parameters


@pytest.fixture
def wire(shipped_params):
    return WireModel(shipped_params)


def _f(expression, *symbols):
    return ca.Function("f", list(symbols), [expression])


def test_stress_strain_limits_and_round_trip(wire):
    p = wire.params
    eps = 0.02
    assert float(wire.stress(eps, 0.0, 0.0)) == pytest.approx(p["modulus_austenite"] * eps, rel=1e-14)
    assert float(wire.stress(eps, 1.0, 0.0)) == pytest.approx(p["modulus_martensite"] * (eps - p["transformation_strain"]), rel=1e-12)
    assert float(wire.stress(0.0, 0.5, 0.5)) == pytest.approx(0.0, abs=1e-6)  # twinned martensite carries no stress at zero strain
    for x_plus, x_minus, sigma in [(0.2, 0.1, 150e6), (0.7, 0.0, -50e6), (0.0, 0.9, 300e6)]:
        strain = float(wire.strain(sigma, x_plus, x_minus))
        assert float(wire.stress(strain, x_plus, x_minus)) == pytest.approx(sigma, rel=1e-12)


def test_elastic_strain_uses_sum_of_martensite_fractions(wire):
    """Corrected eq. 2.35: for twinned martensite (x+ = x- = 0.5) the elastic strain is sigma/E_M, not sigma/(2 E_A)."""
    sigma = 100e6
    assert float(wire.elastic_strain(sigma, 0.5, 0.5)) == pytest.approx(sigma / wire.params["modulus_martensite"], rel=1e-14)
    # and it is the strain of eq. 2.8 minus its transformation part
    total = float(wire.strain(sigma, 0.3, 0.2))
    assert float(wire.elastic_strain(sigma, 0.3, 0.2)) == pytest.approx(total - float(wire.transformation_strain(0.3, 0.2)), rel=1e-12)


def test_resistance_pure_phases_at_reference_temperature(wire):
    p = wire.params
    t_ref = p["resistivity_reference_temperature"]
    area = math.pi * p["wire_radius"] ** 2
    assert float(wire.resistance(t_ref, 0.0, 0.0, 0.0)) == pytest.approx(p["resistivity_austenite"] * p["wire_length"] / area, rel=1e-14)
    assert float(wire.resistance(t_ref, 0.5, 0.5, 0.0)) == pytest.approx(p["resistivity_martensite"] * p["wire_length"] / area, rel=1e-14)


def test_resistance_temperature_and_strain_sensitivity(wire):
    """d ln R / dT = alpha of the phase; d ln R / d eps_e = 1 + 2 nu at zero strain (eqs. 2.32-2.38)."""
    p = wire.params
    temperature, stress = ca.SX.sym("T"), ca.SX.sym("sigma")
    t_ref = p["resistivity_reference_temperature"]
    log_r_austenite = _f(ca.gradient(ca.log(wire.resistance(temperature, 0.0, 0.0, stress)), temperature), temperature, stress)
    assert float(log_r_austenite(t_ref, 0.0)) == pytest.approx(p["resistivity_tempco_austenite"], rel=1e-12)
    log_r_stress = _f(ca.gradient(ca.log(wire.resistance(t_ref, 0.0, 0.0, stress)), stress), stress)
    # d eps_e / d sigma = 1/E_A for austenite
    assert float(log_r_stress(0.0)) * p["modulus_austenite"] == pytest.approx(1 + 2 * p["poisson_ratio"], rel=1e-12)


def test_resistance_of_50mm_50um_wire_matches_text():
    """The text measures about 24.5 ohm mid-stroke on the 50 mm, 50 um opposing-pair wires (2.1.3.6).

    Mid-stroke: half transformed (x_A = 0.5, the rest detwinned M+) at a typical actuation
    temperature of 350 K and 150 MPa. The printed Table 7 resistivities (x1e-8) would give 2.3 ohm.
    """
    wire = WireModel(load_parameters("furst2012_opposing"))
    resistance = float(wire.resistance(350.0, 0.5, 0.0, 150e6))
    assert resistance == pytest.approx(24.5, rel=0.03)
    cold_martensite = float(wire.resistance(295.0, 1.0, 0.0, 100e6))
    hot_austenite = float(wire.resistance(400.0, 0.0, 0.0, 100e6))
    assert hot_austenite < 24.5 < cold_martensite  # the measured value lies inside the model's span
    single = WireModel(load_parameters("furst2012_single_spring"))
    assert float(single.resistance(295.0, 0.0, 0.0, 0.0)) == pytest.approx(24.2, rel=0.01)  # 53.35 mm wire


def test_heat_balance_signs(wire):
    """Corrected eq. 2.7: convection cools a hot wire, the A -> M transformation heats it."""
    p = wire.params
    t0 = p["ambient_temperature"]
    assert float(wire.temperature_rate(t0 + 50.0, 0.0, 0.0, 0.0)) < 0.0
    assert float(wire.temperature_rate(t0 - 20.0, 0.0, 0.0, 0.0)) > 0.0
    assert float(wire.temperature_rate(t0, 0.0, 0.0, 0.0)) == 0.0
    forward = float(wire.temperature_rate(t0, 0.0, 1.0, 0.0))  # dx+/dt = 1/s: A -> M+
    assert forward == pytest.approx(p["latent_heat"] / p["specific_heat"], rel=1e-12)  # adiabatic: H/c per unit fraction
    reverse = float(wire.temperature_rate(t0, 0.0, -0.5, -0.5))
    assert reverse == pytest.approx(-forward, rel=1e-12)
    power = 0.1
    assert float(wire.temperature_rate(wire.steady_temperature(power), power, 0.0, 0.0)) == pytest.approx(0.0, abs=1e-9)
    # Joule heating per unit volume: P / (pi R^2 L) / (rho c)
    heating = float(wire.temperature_rate(t0, power, 0.0, 0.0))
    assert heating == pytest.approx(power / wire.volume / (p["density"] * p["specific_heat"]), rel=1e-12)


def test_rhs_functions_agree_with_expressions(wire):
    state = np.array([0.3, 0.2, 340.0])
    stress, power = 180e6, 0.15
    by_stress = np.array(wire.rhs_stress_function(state, [stress, power])).ravel()
    strain = float(wire.strain(stress, state[0], state[1]))
    by_strain = np.array(wire.rhs_strain_function(state, [strain, power])).ravel()
    np.testing.assert_allclose(by_strain, by_stress, rtol=1e-9)
    out = np.array(wire.outputs_function(state, stress)).ravel()
    assert out[0] == pytest.approx(strain, rel=1e-14)
    assert out[1] == pytest.approx(float(wire.resistance(340.0, 0.3, 0.2, stress)), rel=1e-14)


def test_wire_model_rejects_incomplete_parameters():
    params = load_parameters("furst2012_opposing")
    entries = {k: v for k, v in params.entries.items() if k != "latent_heat"}
    from sma_opt.parameters import ParameterSet

    partial = ParameterSet("partial", "test", entries)
    with pytest.raises(KeyError, match="latent_heat"):
        WireModel(partial)
