"""The committed Flexinol fit (reports/identify/flexinol) comes out again, and meets its targets.

The full pipeline takes about a quarter of an hour (``python problems/flexinol_fit.py``); the same
pipeline at reduced size (every 8th sample, 8 sub-populations) runs in about 20 s, and its
constants are committed beside the full fit's in fit.json (``reduced``).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "identify" / "flexinol"


def _script():
    spec = importlib.util.spec_from_file_location("flexinol_fit", ROOT / "problems" / "flexinol_fit.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads((REPORT / "fit.json").read_text())


def test_the_reduced_pipeline_reproduces_the_committed_constants(committed):
    script = _script()
    if not script.DATA.is_dir():
        pytest.skip(f"the Flexinol data are not at {script.DATA}")
    again = script.reduced_run()
    # least squares stops at a relative cost change of 1e-8, which leaves the constants free at about 1e-4
    for name, value in committed["reduced"]["values"].items():
        assert again["values"][name] == pytest.approx(value, rel=1e-3), name


def test_the_committed_polycrystal_meets_the_targets(committed):
    """Issue targets, read from the committed run: RMS <= 0.10 % per test (by the model's ODE, not only by the fit's
    discretisation), held out <= 0.12 % (100, 150 MPa) and <= 0.15 % (50 MPa), no constant at a bound."""
    poly = committed["polycrystal"]
    for name in ("fit_rms", "reference_rms"):
        for log, value in poly[name].items():
            assert value <= 0.10e-2, (name, log)
    limits = {"50": 0.15e-2, "100": 0.12e-2, "150": 0.12e-2}
    for left, info in committed["leave_one_out"].items():
        assert info["held_out_reference_rms"] <= limits[left], left
        assert info["held_out_fit_rms"] <= limits[left], left
    assert not any("bound" in w for w in poly["warnings"])
    # the polycrystal does what the single crystal cannot: at least twice better on every test
    for log, value in poly["reference_rms"].items():
        assert value < 0.5 * committed["single_crystal"]["reference_rms"][log], log


def test_the_fitted_set_loads_by_path_with_provenance():
    from sma_opt.model.law import wire_law
    from sma_opt.parameters import load_parameters

    params = load_parameters(REPORT / "flexinol_polycrystal.json")
    assert params.provenance["fitted_from"]
    assert wire_law(params).grain_count == int(params["grain_count"])
