"""problems/stroke_coverage_study.py: which test wires can reach the nominal wire's set points, and the committed report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "mpc" / "stroke_coverage"


def test_coverage_of_set_points_inside_and_beyond_a_stroke(problem_script):
    study = problem_script("stroke_coverage_study")
    inside = study.coverage(-1.0e-3, 0.0, -0.5e-3, 0.35e-3)  # -0.85 .. -0.15 mm in a 1 mm stroke
    assert inside["reaches"] and inside["shortfall_mm"] == 0.0 and inside["lowest_share"] == pytest.approx(0.85)
    short = study.coverage(-0.6e-3, 0.0, -0.5e-3, 0.35e-3)  # the lowest set point 0.25 mm beyond the stroke
    assert not short["reaches"] and short["shortfall_mm"] == pytest.approx(0.25)
    assert short["lowest_share"] == pytest.approx(0.85 / 0.6)
    above = study.coverage(-1.0e-3, -0.2e-3, -0.5e-3, 0.35e-3)  # the highest (-0.15 mm) above the stroke's end
    assert not above["reaches"] and above["shortfall_mm"] == 0.0
    with pytest.raises(ValueError, match="min < max"):
        study.coverage(0.0, -1e-3, -0.5e-3, 0.35e-3)


def test_split_takes_the_median_of_each_group(problem_script):
    study = problem_script("stroke_coverage_study")
    out = study.split([0.2, 0.4, 0.9, 1.0, 0.6], [True, True, False, False, True])
    assert out["all"] == {"wires": 5, "median": 0.6}
    assert out["reach"] == {"wires": 3, "median": 0.4} and out["short"] == {"wires": 2, "median": 0.95}
    assert study.split([0.5], [True])["short"] == {"wires": 0, "median": None}
    with pytest.raises(ValueError, match="ratios for"):
        study.split([0.5, 0.6], [True])


def test_rows_with_the_wires_own_set_points_are_refused(problem_script, tmp_path, monkeypatch):
    study = problem_script("stroke_coverage_study")
    rows = tmp_path / "rows.json"
    rows.write_text(json.dumps({"rows": [], "details": {"plan": {"set_points": "wire"}}}))
    monkeypatch.setattr(study.bm, "calibrated_rigs", lambda *a, **k: ([], []))
    monkeypatch.setattr(study.mc, "nominal_task", lambda system, cycles: study.mc.Task(system, ((0.06, 0.43),),
                                                                                        -0.5e-3, 0.35e-3))
    with pytest.raises(ValueError, match="'wire' set points, not the nominal"):
        study.study(1, str(rows), progress=False)


def test_the_committed_report_is_what_the_study_writes_from_its_json(problem_script):
    study = problem_script("stroke_coverage_study")
    result = json.loads(REPORT.with_suffix(".json").read_text())
    assert REPORT.with_suffix(".md").read_text() == study.markdown(result)


def test_key_numbers_a_third_of_the_test_wires_cannot_reach_and_their_ratios_tend_to_one(problem_script):
    """The committed run: 11 of the 30 test wires' strokes end short of the nominal set points' lowest position; with
    the nominal set points the 1 Hz ratio's median was 0.93 on them and 0.61 on the others."""
    result = json.loads(REPORT.with_suffix(".json").read_text())
    lowest_mm = result["nominal_centre_mm"] - result["nominal_amplitude_mm"]
    wires = result["per_wire"]
    assert len(wires) == 30
    assert all(w["reaches"] == (w["stroke_min_mm"] <= lowest_mm) for w in wires)  # the lowest set point decides
    assert sum(not w["reaches"] for w in wires) == 11
    one_hz = result["ratios"]["1.0 Hz"]
    assert one_hz["all"]["median"] == pytest.approx(0.70, abs=0.005)
    assert one_hz["reach"]["median"] == pytest.approx(0.61, abs=0.005)
    assert one_hz["short"]["median"] == pytest.approx(0.93, abs=0.005)
    assert all(w["own_lowest_mm"] >= w["stroke_min_mm"] for w in wires)  # the wire's own set points fit its stroke
