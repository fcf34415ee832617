"""erfcx and the log-rate building blocks against mpmath (50 significant digits)."""

from __future__ import annotations

import casadi as ca
import mpmath as mp
import numpy as np
import pytest

from sma_opt.model.special import erfcx_nonneg, log_erfc_ratio, log_gaussian_interval_mass, soft_floor, softplus

mp.mp.dps = 50


def _function(expression_builder, n_args=1):
    symbols = [ca.SX.sym(f"x{i}") for i in range(n_args)]
    expression = expression_builder(*symbols)
    value = ca.Function("f", symbols, [expression])
    gradient = ca.Function("g", symbols, [ca.gradient(expression, symbols[0])])
    return value, gradient


def _erfcx_exact(x: float) -> mp.mpf:
    x = mp.mpf(x)
    return mp.exp(x * x) * mp.erfc(x)


ERFCX_GRID = np.unique(np.concatenate([np.linspace(0.0, 10.0, 2001), np.logspace(1, 6, 200), [0.46875, 4.0]]))


def test_erfcx_matches_mpmath_to_1e_14():
    value, _ = _function(erfcx_nonneg)
    ours = np.array(value(ERFCX_GRID)).ravel()
    exact = np.array([float(_erfcx_exact(x)) for x in ERFCX_GRID])
    assert np.max(np.abs(ours / exact - 1.0)) < 1e-14


def test_erfcx_derivative_matches_closed_form():
    # d/dx erfcx(x) = 2 x erfcx(x) - 2/sqrt(pi), including at the branch switches 0.46875 and 4.
    _, gradient = _function(erfcx_nonneg)
    ours = np.array(gradient(ERFCX_GRID)).ravel()
    exact = np.array([float(2 * mp.mpf(x) * _erfcx_exact(x) - 2 / mp.sqrt(mp.pi)) for x in ERFCX_GRID])
    assert np.max(np.abs(ours / exact - 1.0)) < 1e-11


def test_log_erfc_ratio_matches_mpmath_for_all_signs():
    grid = np.concatenate([np.linspace(-40.0, 40.0, 1601), np.linspace(40.0, 2000.0, 200), [0.0, -0.5, 0.5]])
    value, gradient = _function(log_erfc_ratio)
    ours = np.array(value(grid)).ravel()
    exact = np.array([float(-mp.mpf(a) ** 2 - mp.log(mp.erfc(mp.mpf(a)))) for a in grid])
    # An absolute error in the log is a relative error of the rate.
    assert np.max(np.abs(ours - exact)) < 1e-12
    ours_d = np.array(gradient(grid)).ravel()
    exact_d = np.array([float(mp.diff(lambda z: -z * z - mp.log(mp.erfc(z)), mp.mpf(a))) for a in grid])
    assert np.max(np.abs(ours_d - exact_d) / np.abs(exact_d)) < 1e-12


@pytest.mark.parametrize("u", [0.0, 0.1, 1.0, 3.0, 10.0, 100.0, 700.0, 5000.0])
@pytest.mark.parametrize("s", [0.08, 0.3, 1.0, 3.0, 30.0])
def test_gaussian_interval_mass(u, s):
    value, _ = _function(log_gaussian_interval_mass, 2)
    exact = mp.log(mp.exp(mp.mpf(u) ** 2) * (mp.erfc(mp.mpf(u)) - mp.erfc(mp.mpf(u) + s)))
    assert abs(float(value(u, s)) - float(exact)) < 1e-12


def test_softplus_and_soft_floor():
    value, gradient = _function(softplus)
    for z in [-800.0, -30.0, -1.0, 0.0, 1.0, 30.0, 800.0]:
        assert float(value(z)) == pytest.approx(float(mp.log1p(mp.exp(z))), rel=1e-14, abs=1e-300)
        assert float(gradient(z)) == pytest.approx(float(1 / (1 + mp.exp(-z))), rel=1e-14, abs=1e-300)
    floor, _ = _function(lambda z: soft_floor(z, 2.0, 5.0))
    assert float(floor(-1e6)) == pytest.approx(2.0, abs=1e-15)
    assert float(floor(10.0)) == pytest.approx(10.0, abs=1e-15)
