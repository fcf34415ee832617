"""End losses of clamped wires (sma_opt.thermal.design)."""

from __future__ import annotations

import pytest

from sma_opt.parameters import load_parameters
from sma_opt.thermal import GridError
from sma_opt.thermal.design import end_loss

PARAMS = load_parameters("furst2012_tensile_100um")


def test_adiabatic_clamps_lose_nothing():
    point = end_loss(PARAMS, 0.02, 6.0, 150e6, end="adiabatic")
    assert point.stroke_ratio == pytest.approx(1.0, abs=1e-9)
    assert point.lumped_stroke > 0.04  # eps_T = 4.2 % plus the elastic difference, fully recovered


def test_short_wires_lose_more_and_long_wires_approach_the_lumped_stroke():
    ratios = [end_loss(PARAMS, length, 4.5, 150e6).stroke_ratio for length in (0.01, 0.02, 0.05, 0.15)]
    assert ratios == sorted(ratios)  # monotonic in length
    assert ratios[0] < 0.5  # "costs short wires up to half their stroke" (and more, at this power)
    assert 0.95 < ratios[-1] < 1.0


def test_more_power_recovers_more_stroke_and_lowers_the_hot_resistance():
    low, high = end_loss(PARAMS, 0.02, 3.0, 150e6), end_loss(PARAMS, 0.02, 6.0, 150e6)
    assert high.stroke > low.stroke
    assert high.resistance_hot_ohm_per_m < low.resistance_hot_ohm_per_m < low.resistance_cold_ohm_per_m


def test_bad_inputs_are_rejected():
    with pytest.raises(GridError, match="power_W_per_m must be >= 0"):
        end_loss(PARAMS, 0.02, -1.0)
    with pytest.raises(GridError, match="wire length must be positive"):
        end_loss(PARAMS, 0.0, 3.0)
