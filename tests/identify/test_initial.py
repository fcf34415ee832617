"""Start values from the data (sma_opt.identify.initial): physical, inside the fit's bounds, never silently moved."""

from __future__ import annotations


import numpy as np
import pytest

from sma_opt.data import FLEXINOL_CONSTANT_STRESS

from sma_opt.identify.initial import (CLIP_MARGIN, EstimateError, EstimateWarning, estimate_constant_stress,
                                      estimated_start)
from sma_opt.identify.synthetic import synthetic_log
from sma_opt.parameters import SPECS, load_parameters

TRUTH = load_parameters("furst2012_tensile_100um")
LINE = ["transformation_stress_low", "stress_temperature_slope", "hysteresis_width", "transformation_strain"]
DATA = FLEXINOL_CONSTANT_STRESS


def cycle(params, stress: float):
    """A 290 -> 440 -> 290 K ramp at constant stress (the fit's own model: these tests are about the estimate)."""
    temperature = np.concatenate([np.linspace(290, 440, 76), np.linspace(440, 290, 76)[1:]])
    time = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(temperature)) / 0.1)])
    metadata = {"system": "constant_stress", "stress_Pa": stress, "initial_state": [1.0, 0.0]}
    return synthetic_log("constant_stress", params, {"time_s": time, "temperature_K": temperature}, metadata,
                         path=f"cycle_{stress / 1e6:.0f}MPa.csv")


def sigma_a(params, temperature: float) -> float:
    """The line sigma_A(T) of a set, Pa."""
    return params["transformation_stress_low"] + params["stress_temperature_slope"] * (temperature - params["low_temperature"])


# Truths whose line crosses zero at 290-340 K; with T_L = 311 K (the shipped set's) several of them
# have sigma_A(T_L) < 0, as Flexinol HT does.
TRUTHS = [TRUTH,
          TRUTH.with_values(transformation_stress_low=-60e6),
          TRUTH.with_values(transformation_stress_low=-100e6, stress_temperature_slope=7e6, hysteresis_width=150e6),
          TRUTH.with_values(transformation_stress_low=20e6, stress_temperature_slope=2.5e6, hysteresis_width=120e6),
          TRUTH.with_values(low_temperature=280.0, transformation_stress_low=-40e6)]


@pytest.mark.parametrize("truth", TRUTHS, ids=lambda p: f"sigma_AL={p['transformation_stress_low'] / 1e6:g}MPa")
def test_the_estimate_is_inside_its_allowed_range_and_keeps_the_line(truth):
    logs = [cycle(truth, s) for s in (100e6, 200e6)]
    estimate = estimate_constant_stress(logs, TRUTH)
    for name in LINE + ["low_temperature"]:
        spec = SPECS[name]
        assert spec.minimum <= estimate[name] <= spec.maximum, name
    assert estimate["transformation_stress_low"] > 0  # sigma_A(T_L) positive: T_L inside the data
    assert estimate["stress_temperature_slope"] > 0 and estimate["hysteresis_width"] > 0
    # T_L is at the lowest cooling mid-stroke temperature, where sigma_A is about the lowest stress
    assert estimate["transformation_stress_low"] == pytest.approx(100e6, rel=0.1)
    # the same line as the truth's at its own T_L, to a few kelvin: the mid-stroke temperatures sit
    # off the transformation temperatures by thermal activation (measured 2.0-3.0 K on these truths)
    tolerance = 4.0 * truth["stress_temperature_slope"]
    assert abs(sigma_a(estimate, truth["low_temperature"]) - sigma_a(truth, truth["low_temperature"])) < tolerance


def test_keeping_a_low_temperature_below_the_zero_crossing_is_a_clear_error():
    truth = TRUTHS[2]  # sigma_A(311 K) = -100 MPa
    logs = [cycle(truth, s) for s in (100e6, 200e6)]
    with pytest.raises(EstimateError, match=r"transformation_stress_low .* outside its allowed range \(0, 2e\+09\] Pa"):
        estimate_constant_stress(logs, TRUTH, low_temperature="keep")
    with pytest.raises(EstimateError, match="low_temperature must be 'data', 'keep' or a temperature"):
        estimate_constant_stress(logs, TRUTH, low_temperature="warm")
    kept = estimate_constant_stress(logs, TRUTH, low_temperature=340.0)  # above the crossing at 325 K: fine
    assert kept["low_temperature"] == 340.0 and kept["transformation_stress_low"] > 0


def test_one_stress_level_is_not_enough():
    with pytest.raises(EstimateError, match="two or more stresses"):
        estimate_constant_stress([cycle(TRUTH, 150e6)] * 2, TRUTH)


def test_an_estimate_outside_the_users_bounds_is_clipped_with_a_warning_naming_it():
    logs = [cycle(TRUTH, s) for s in (100e6, 200e6)]
    estimate = estimate_constant_stress(logs, TRUTH)
    bounds = {"hysteresis_width": (250e6, 400e6)}  # the estimate is about 225 MPa
    assert estimate["hysteresis_width"] < 250e6
    with pytest.warns(EstimateWarning, match=r"estimate: hysteresis_width = 2\.\d+e\+08 Pa lies outside its bounds"):
        start, notes = estimated_start(logs, TRUTH, ["hysteresis_width", "transformation_strain"], bounds)
    assert start["hysteresis_width"] == pytest.approx(250e6 + CLIP_MARGIN * 150e6)
    assert start["transformation_strain"] == estimate["transformation_strain"]
    assert start["transformation_stress_low"] == TRUTH["transformation_stress_low"]  # not fitted: not moved
    assert any("hysteresis_width" in note for note in notes)


def test_the_start_moves_t_l_with_sigma_al_and_says_so():
    truth = TRUTHS[2]
    logs = [cycle(truth, s) for s in (100e6, 200e6)]
    start, notes = estimated_start(logs, TRUTH, LINE)
    assert start["low_temperature"] != TRUTH["low_temperature"] and start["transformation_stress_low"] > 0
    (note,) = notes
    assert note.startswith(f"estimate: T_L (low_temperature) moved from 311 K to {start['low_temperature']:g} K")


def test_flexinol_estimate_is_positive_at_its_t_l():
    """The README's example: with T_L = 311 K the line gives sigma_AL = -145 MPa; the estimate moves T_L instead."""
    from sma_opt.identify.logs import read_flexinol_constant_stress

    logs = [read_flexinol_constant_stress(DATA / f"filtered_data_{s}MPa.txt").every(4) for s in (50, 100, 150)]
    estimate = estimate_constant_stress(logs, TRUTH)
    assert estimate["low_temperature"] == pytest.approx(335.8)
    assert estimate["transformation_stress_low"] == pytest.approx(44.2e6, rel=1e-3)
    assert sigma_a(estimate, 311.0) == pytest.approx(-145.2e6, rel=1e-3)  # the same line
    with pytest.raises(EstimateError, match="the line crosses zero at 330.0 K"):
        estimate_constant_stress(logs, TRUTH, low_temperature="keep")
