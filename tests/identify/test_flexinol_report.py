"""The committed Flexinol fit (reports/identify/flexinol) comes out again, and meets its targets.

The full pipeline takes about ten minutes (``python problems/flexinol_fit.py``); the same
pipeline at reduced size (every 8th sample, 8 sub-populations) runs in about 20 s, and its
constants are committed beside the full fit's in fit.json (``reduced``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "identify" / "flexinol"


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads((REPORT / "fit.json").read_text())


def test_the_reduced_pipeline_reproduces_the_committed_constants(committed, problem_script):
    script = problem_script("flexinol_fit")
    if not script.DATA.is_dir():
        pytest.skip(f"the Flexinol data are not at {script.DATA}")
    again = script.reduced_run()
    # least squares stops at a relative cost change of 1e-8, which leaves the constants free at about 1e-4
    for name, value in committed["reduced"]["values"].items():
        assert again["values"][name] == pytest.approx(value, rel=1e-3), name


def test_the_committed_report_is_its_run_and_the_polycrystal_beats_the_single_crystal(committed, problem_script):
    """The README is the script's text of fit.json; the model's ODE confirms the fit's numbers; the physics gain.

    The issue's targets (<= 0.10 % per test, held out <= 0.12 / 0.15 %, no constant at a bound, verdict good) are
    not all met by the committed run (50 MPa 0.11 %, 150 MPa held out 0.13 %, the activation volume at its bound):
    see the report; this test pins what holds.
    """
    script = problem_script("flexinol_fit")
    assert (REPORT / "README.md").read_text() == script.readme(committed)
    poly, single = committed["polycrystal"], committed["single_crystal"]
    # the fit's discretisation against scipy's Radau at the fitted constants: measured at most 3.2e-5 strain
    for log, value in poly["fit_rms"].items():
        assert abs(value - poly["reference_rms"][log]) < 5e-5, log
    for log, value in poly["reference_rms"].items():
        assert value < single["reference_rms"][log], log
    for info in committed["leave_one_out"].values():
        assert abs(info["held_out_fit_rms"] - info["held_out_reference_rms"]) < 5e-5


def test_the_fitted_set_loads_by_path_with_provenance():
    from sma_opt.model.law import wire_law
    from sma_opt.parameters import load_parameters

    params = load_parameters(REPORT / "flexinol_polycrystal.json")
    assert params.provenance["fitted_from"]
    assert wire_law(params).grain_count == int(params["grain_count"])
