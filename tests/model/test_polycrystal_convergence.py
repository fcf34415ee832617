"""Quadrature convergence of the polycrystal: doubling the sub-populations changes a whole protocol by little.

The protocol is the Flexinol 100 MPa thermal cycle with the committed fitted set (the study of
reports/model/polycrystal_convergence, made there with Radau IIA steps of degree 5); here the fit's default
degree-3 steps (:func:`sma_opt.identify.fit.predict`) rerun it at 16, 32 and 64 sub-populations, which also
checks that the committed study's changes are the quadrature's and not the steps'.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sma_opt.identify.fit import predict
from sma_opt.identify.logs import read_flexinol_constant_stress
from sma_opt.model.polycrystal import DEFAULT_GRAIN_COUNT
from sma_opt.data import FLEXINOL_CONSTANT_STRESS
from sma_opt.parameters import load_parameters

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / "reports" / "model" / "polycrystal_convergence.json"
DATA = FLEXINOL_CONSTANT_STRESS
#: The stated tolerance: at the default count, doubling changes the cycle's strain by at most this RMS (strain;
#: measured 3.8e-4 on the committed set).
RMS_CHANGE_AT_DEFAULT = 6e-4



@pytest.fixture(scope="module")
def strains():
    study = json.loads(STUDY.read_text())
    params = load_parameters(ROOT / study["parameters"])
    log = read_flexinol_constant_stress(DATA / f"{study['log']}.txt").every(2)
    return study, {n: predict(log, "constant_stress", params.with_values(source="convergence test", grain_count=n))
                   ["signals"]["predicted_strain"] for n in (16, 32, 64)}


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def test_doubling_at_the_default_count_changes_the_cycle_by_less_than_the_tolerance(strains):
    _, s = strains
    assert DEFAULT_GRAIN_COUNT == 32
    change = _rms(s[64], s[32])
    assert change < RMS_CHANGE_AT_DEFAULT
    assert change < 0.8 * _rms(s[32], s[16])  # and it converges: each doubling changes less


def test_the_committed_study_is_reproduced_by_the_fit_s_own_steps(strains):
    study, s = strains
    rows = {row["count"]: row for row in study["rows"]}
    for count in (16, 32):
        # degree 5 (the study) against degree 3 (here): the change on doubling is the quadrature's, within 2 %
        assert _rms(s[2 * count], s[count]) == pytest.approx(rows[count]["rms_change"], rel=0.02), count
