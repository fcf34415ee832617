"""The polycrystalline wire: sub-populations of single crystals in series (sma_opt.model.polycrystal)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.stats import norm

from sma_opt.model.law import wire_law
from sma_opt.model.polycrystal import (FLEXINOL_STRESS_SPREAD, PolycrystalWire, as_polycrystal, quadrature_nodes,
                                      stress_offsets)
from sma_opt.model.rates import RateSmoothing
from sma_opt.model.wire import WireModel
from sma_opt.parameters import load_parameters
from sma_opt.protocols.presets import opposing_alternating, single_spring_triangle
from sma_opt.simulate import SimulationSettings, simulate

STRESS_GRID = np.linspace(-1000e6, 1500e6, 51)  # Pa, the single crystal's test envelope (tests/model/test_rates.py)
TEMPERATURE_GRID = np.linspace(250.0, 550.0, 31)  # K


def polycrystal(base, count: int, spread: float, skew: float = 0.0, tail: float = 1.0):
    return base.with_values(grain_count=count, transformation_stress_spread=spread, transformation_stress_skew=skew,
                            transformation_stress_tail=tail)


@pytest.fixture(scope="module")
def spring_params():
    return load_parameters("furst2012_single_spring")


def test_the_parameter_set_chooses_the_law(spring_params):
    assert isinstance(wire_law(spring_params), WireModel)
    law = wire_law(polycrystal(spring_params, 4, 10e6))
    assert wire_law(spring_params.with_values(transformation_stress_spread=5e6)).grain_count == 32
    assert isinstance(law, PolycrystalWire) and law.n_states == 9
    assert law.state_names[0] == "x_plus_g1" and law.state_names[-1] == "temperature"


def test_nodes_are_normal_quantiles_and_offsets_follow_the_sinh_arcsinh_map():
    nodes, weights = quadrature_nodes(8)
    np.testing.assert_allclose(nodes, norm.ppf((np.arange(8) + 0.5) / 8), rtol=0, atol=1e-12)
    assert sum(weights) == pytest.approx(1.0, abs=1e-15)
    # tail 1 and skew 0: the offsets are normal quantiles times the spread
    np.testing.assert_allclose(stress_offsets(nodes, 20e6, 0.0, 1.0), 20e6 * np.array(nodes), rtol=1e-12)
    # the median sub-population keeps sigma_AL, and the map is increasing for any skew and tail
    for skew, tail in ((0.7, 0.4), (-1.2, 2.0)):
        assert stress_offsets([0.0], 20e6, skew, tail)[0] == pytest.approx(0.0, abs=1e-6)
        offsets = stress_offsets(nodes, 20e6, skew, tail)
        assert np.all(np.diff(offsets) > 0)
    # a positive skew stretches the upper tail: the top offset outgrows the bottom one
    skewed = stress_offsets(nodes, 20e6, 0.5, 1.0)
    assert skewed[-1] > -skewed[0] * 1.5


def test_as_polycrystal_spreads_the_set_s_own_constants_over_normal_offsets(spring_params):
    wider = spring_params.with_values(hysteresis_width=1.1 * spring_params["hysteresis_width"])
    poly = as_polycrystal(wider, 3)
    law = wire_law(poly)
    assert isinstance(law, PolycrystalWire) and law.grain_count == 3 and law.n_states == 7
    # the spread scales with this set's hysteresis width, no skew, normal tails; every other constant is kept
    assert poly["transformation_stress_spread"] == pytest.approx(FLEXINOL_STRESS_SPREAD * wider["hysteresis_width"],
                                                                 rel=1e-12)
    assert (poly["transformation_stress_skew"], poly["transformation_stress_tail"]) == (0.0, 1.0)
    assert all(poly[k] == wider[k] for k in wider.entries)
    for bad in ({"grain_count": 0}, {"grain_count": 2.0}, {"grain_count": 3, "spread": 0.0}):
        with pytest.raises(ValueError, match="as_polycrystal"):
            as_polycrystal(spring_params, **{"grain_count": 3, **bad})


def test_bad_grain_count_is_a_named_error(spring_params):
    with pytest.raises(ValueError, match="grain_count"):
        PolycrystalWire(polycrystal(spring_params, 4, 10e6).with_values(grain_count=2.5))
    with pytest.raises(ValueError, match="grain_count"):
        quadrature_nodes(0)


def test_strain_and_resistance_are_the_population_averages(spring_params, rng):
    """Against sub-populations built independently: one WireModel per offset, sums taken by hand."""
    params = polycrystal(spring_params, 5, 25e6, skew=0.4, tail=0.7)
    law = PolycrystalWire(params)
    offsets = law.stress_offsets
    for _ in range(5):
        fractions = rng.dirichlet([1.0, 1.0, 1.0], size=5)[:, :2]  # x+, x- of each sub-population, x+ + x- <= 1
        temperature, stress = rng.uniform(280.0, 420.0), rng.uniform(0.0, 300e6)
        state = ca.DM(list(fractions.ravel()) + [temperature])
        crystals = [WireModel(params.with_values(transformation_stress_low=params["transformation_stress_low"] + d))
                    for d in offsets]
        strain = sum(0.2 * float(c.strain(stress, xp, xm)) for c, (xp, xm) in zip(crystals, fractions))
        resistance = sum(0.2 * float(c.resistance(temperature, xp, xm, stress)) for c, (xp, xm) in zip(crystals, fractions))
        assert float(law.strain_of(state, stress)) == pytest.approx(strain, rel=1e-13)
        assert float(law.resistance_of(state, stress)) == pytest.approx(resistance, rel=1e-13)
        # rates: each sub-population's are its own crystal's; the temperature carries every latent heat
        rhs = np.array(law.rhs(state, stress, 0.05)).ravel()
        latent = 0.0
        for k, (c, (xp, xm)) in enumerate(zip(crystals, fractions)):
            dxp, dxm = (float(v) for v in c.phase_rates(xp, xm, stress, temperature))
            assert rhs[2 * k] == pytest.approx(dxp, rel=1e-12, abs=1e-300)
            assert rhs[2 * k + 1] == pytest.approx(dxm, rel=1e-12, abs=1e-300)
            latent += 0.2 * (dxp + dxm)
        expected_dtemp = float(crystals[0].temperature_rate(temperature, 0.05, latent, 0.0))
        assert rhs[-1] == pytest.approx(expected_dtemp, rel=1e-12)


@pytest.mark.parametrize("smoothing", [None, RateSmoothing()], ids=["exact", "smoothed"])
def test_rates_and_gradients_finite_over_the_envelope_for_every_sub_population(spring_params, smoothing):
    params = polycrystal(spring_params, 6, 60e6, skew=0.5, tail=0.5)  # offsets of +-240 MPa at the extremes
    law = PolycrystalWire(params, smoothing)
    state, stress = ca.SX.sym("x", law.n_states), ca.SX.sym("s")
    rhs = law.rhs(state, stress, 0.05)
    function = ca.Function("f", [state, stress], [rhs, ca.jacobian(rhs, ca.vertcat(state, stress))])
    rng = np.random.default_rng(3)
    fractions = rng.dirichlet([1.0, 1.0, 1.0], size=6)[:, :2].ravel()
    worst_value = worst_jacobian = 0.0
    for sigma in STRESS_GRID:
        for temperature in TEMPERATURE_GRID:
            value, jacobian = function(list(fractions) + [temperature], sigma)
            value, jacobian = np.array(value), np.array(jacobian)
            assert np.all(np.isfinite(value)) and np.all(np.isfinite(jacobian)), (sigma, temperature)
            worst_value = max(worst_value, float(np.max(np.abs(value))))
            worst_jacobian = max(worst_jacobian, float(np.max(np.abs(jacobian))))
    if smoothing is not None:  # every rate below its ceiling, so the fractions move at most that fast
        assert worst_value < 1e7


def test_symbolic_spread_skew_and_tail_for_fitting(spring_params):
    """The distribution's constants may be CasADi symbols (the fit's view); the count may not."""
    from sma_opt.parameters import ParameterView

    params = polycrystal(spring_params, 4, 25e6, skew=0.3, tail=0.8)
    theta = ca.SX.sym("theta", 3)
    view = ParameterView(params, {"transformation_stress_spread": theta[0], "transformation_stress_skew": theta[1],
                                  "transformation_stress_tail": theta[2]})
    symbolic = PolycrystalWire(view)
    state = ca.SX.sym("x", 9)
    f = ca.Function("f", [state, theta], [symbolic.rhs(state, 120e6, 0.05)])
    numeric = PolycrystalWire(params)
    x = [0.3, 0.1, 0.2, 0.2, 0.5, 0.0, 0.05, 0.05, 340.0]
    np.testing.assert_allclose(np.array(f(x, [25e6, 0.3, 0.8])).ravel(), np.array(numeric.rhs(ca.DM(x), 120e6, 0.05)).ravel(),
                               rtol=1e-12)


TIGHT = SimulationSettings(rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("system, preset", [("single_spring", single_spring_triangle), ("opposing", opposing_alternating)])
def test_zero_spread_is_the_single_crystal_over_a_whole_protocol(system, preset):
    """Five identical sub-populations follow the single crystal: every output to 1e-9 of its range."""
    base = load_parameters("furst2012_single_spring" if system == "single_spring" else "furst2012_opposing")
    protocol = preset(base)
    single = simulate(system, base, protocol, settings=TIGHT).columns
    poly = simulate(system, polycrystal(base, 5, 0.0, skew=0.6, tail=0.5), protocol, settings=TIGHT).columns
    for column in ("displacement_m", "x_plus", "temperature_K", "resistance_ohm", "force_N"):
        for name in [c for c in single if c.startswith(column)]:
            span = np.ptp(single[name])
            assert np.max(np.abs(poly[name] - single[name])) <= 1e-9 * span, name
