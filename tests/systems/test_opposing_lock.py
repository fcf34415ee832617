"""Issue 19: the opposing-pair study compares the text's figures at eps_p1, the strain where the cycles begin.

2.1.3.4 stretches the pair to eps_p0 and releases it to zero force at eps_p1; the text's 2.48 % run
(2.1.3.5-2.1.3.6: +/- 1.8 %, 200 MPa) is an eps_p1. ``problems/opposing_study.py`` finds the stretch
target that releases to each eps_p1; these tests pin the search and the 2.48 % run's numbers.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from sma_opt.parameters import load_parameters
from sma_opt.protocols.presets import opposing_alternating

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def study(problem_script):
    return problem_script("opposing_study")


@pytest.fixture(scope="module")
def params():
    return load_parameters("furst2012_opposing")


def test_table10_stretch_target_of_2_5_percent_locks_near_2_01_percent(study, params):
    # the old report's "2.5 %" run: released to 2.01 %, not the text's 2.48 % (elastic recovery ~151 MPa / 30.9 GPa)
    assert study.released_strain(params, 0.025) == pytest.approx(0.02013, abs=5e-5)


def test_lock_search_hits_eps_p1(study, params):
    target = study.pre_strain_for_lock(params, 0.0248, tol=1e-6)
    assert study.released_strain(params, target) == pytest.approx(0.0248, abs=1e-6)
    assert target == pytest.approx(0.0297, abs=2e-4)  # 2.48 % + the plateau's elastic recovery (about 0.49 %)


def test_run_locked_at_2_48_percent_gives_2_17_percent_and_223_mpa(study, params):
    target = study.pre_strain_for_lock(params, 0.0248, tol=1e-6)
    df = study.run(params, opposing_alternating(params, pre_strain=target))
    assert float(df.strain_1.iloc[0]) == pytest.approx(0.0248, abs=1e-5)  # the cycles begin at eps_p1
    assert 100 * study.half_stroke(df) == pytest.approx(2.17, abs=0.01)  # text: +/- 1.8 %
    assert study.peak_stress(df) / 1e6 == pytest.approx(223.0, abs=1.5)  # text: 200 MPa
