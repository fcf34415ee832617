"""Issue 19: the Appendix B profiles have two effective constants, and the text's figures need g halved with lambda kept.

``problems/thermal_profiles_study.py`` runs Table 17 as printed, h doubled, and h and k doubled; these
tests pin the constants, the steady-state identity behind "h and k doubled = half the power", and the
h-and-k reading's numbers against the text's (B.4.1: 400 K, 2 mm, 80 % of 20 mm and 93 % of 60 mm).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sma_opt.parameters import load_parameters
from sma_opt.thermal import HalfWireGrid, isotherm_distance

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def study(problem_script):
    return problem_script("thermal_profiles_study")


@pytest.fixture(scope="module")
def sets(study):
    return study.readings(load_parameters("furst2012_tensile_100um"))


def test_effective_constants_of_the_readings(study, sets):
    g, lam = study.effective_constants(sets["Table 17"])
    assert g == pytest.approx(1 / (2 * math.pi * 50e-6 * 90), rel=1e-12)  # 35.4 K m/W
    assert lam == pytest.approx(math.sqrt(40 * 50e-6 / 180), rel=1e-12)  # 3.33 mm
    for label, g_factor, lam_factor in (("h x2", 0.5, 1 / math.sqrt(2)), ("h, k x2", 0.5, 1.0), ("R x2", 0.5, math.sqrt(2)),
                                        ("R x2, k /2", 0.5, 1.0)):
        g2, lam2 = study.effective_constants(sets[label])
        assert g2 == pytest.approx(g_factor * g, rel=1e-12) and lam2 == pytest.approx(lam_factor * lam, rel=1e-12), label


def test_h_and_k_doubled_is_table17_at_half_power_at_steady_state(study, sets):
    _, _, doubled = study.profile(sets["h, k x2"], 0.06, 6.0)
    _, _, half = study.profile(sets["Table 17"], 0.06, 3.0)
    assert np.max(np.abs(doubled[2::3] - half[2::3])) < 1e-4  # K
    assert np.max(np.abs(doubled - half)[0::3]) < 1e-6  # M+ fraction


def test_h_and_k_doubled_gives_the_texts_figures_at_0p006_w_per_mm(study, sets):
    long_wire = study.measures(sets["h, k x2"], 0.06, 6.0)
    short_wire = study.measures(sets["h, k x2"], 0.02, 6.0)
    assert long_wire["centre_K"] == pytest.approx(401.1, abs=0.2)  # text: about 400 K
    assert long_wire["layer_T_As_mm"] == pytest.approx(2.0, abs=0.05)  # text: 2 mm below T_As
    assert long_wire["layer_mm"] == pytest.approx(1.90, abs=0.05)  # austenite < 50 %
    assert short_wire["outside_layer"] == pytest.approx(0.797, abs=0.002)  # text: 80 % (eq. 27's measure)
    assert long_wire["outside_layer"] == pytest.approx(0.933, abs=0.002)  # text: 93 %
    assert short_wire["austenite"] == pytest.approx(0.824, abs=0.003)  # length-weighted austenite
    assert long_wire["austenite"] == pytest.approx(0.937, abs=0.003)


def test_h_doubled_alone_fixes_the_plateau_but_not_the_layer(study, sets):
    m = study.measures(sets["h x2"], 0.06, 6.0)
    assert m["centre_K"] == pytest.approx(401.1, abs=0.2)
    assert m["layer_mm"] == pytest.approx(1.24, abs=0.05)  # against the text's 2 mm


def test_radius_doubled_needs_k_halved(study, sets):
    alone = [study.measures(sets["R x2"], 0.06, p)["layer_mm"] for p in (6.0, 3.0)]
    assert alone == pytest.approx([2.8, 10.6], abs=0.1)  # against the text's 2 / 6.5 mm
    assert study.measures(sets["R x2, k /2"], 0.06, 6.0)["layer_mm"] == pytest.approx(1.90, abs=0.05)


def test_isotherm_distance_interpolates_from_the_clamp_face():
    grid = HalfWireGrid.uniform(0.01, 5)  # centres 0.5, 1.5, ... 4.5 mm
    temperatures = 300.0 + 10.0 * grid.centres / 1e-3  # 10 K/mm from 300 K at the clamp
    assert isotherm_distance(grid, temperatures, 320.0, 300.0) == pytest.approx(2e-3, rel=1e-12)
    assert isotherm_distance(grid, temperatures, 302.0, 300.0) == pytest.approx(0.2e-3, rel=1e-12)  # inside the first cell
    assert isotherm_distance(grid, temperatures, 400.0, 300.0) == pytest.approx(5e-3)  # never reached: half the wire
