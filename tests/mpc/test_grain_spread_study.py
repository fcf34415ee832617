"""problems/grain_spread_study.py: its summary and report on synthetic runs, and its input checks."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "problems"))
import grain_spread_study as study  # noqa: E402


def _rows() -> list[dict]:
    rows = []
    for factor in (0.5, 2.0):
        for wire in range(3):
            for (estimator, controller), true, measured in ((("mapping", "pid"), 0.1 * (wire + 1), 0.05),
                                                            (("adaptive", "rti"), 0.02 * (wire + 1) * factor, 0.01)):
                rows.append({"system": "opposing", "factor": factor, "wire": wire, "scenario": "1.0 Hz",
                             "estimator": estimator, "controller": controller, "true_tracking_rms_mm": true,
                             "measurement_rms_mm": measured * factor, "peak_temperature_K": 400.0 + wire,
                             "peak_stress_MPa": 500.0 + 10 * factor})
    rows.append({"system": "opposing", "factor": 2.0, "wire": 3, "rejected": "no stroke"})
    return rows


def test_the_ratios_are_per_wire_over_the_mapping_pid_and_rejections_are_counted():
    by = {e["factor"]: e for e in study.summary(_rows())}
    assert by[0.5]["tracking_ratio_median"] == pytest.approx(0.1)  # 0.02 w f / 0.1 w at f = 0.5
    assert by[2.0]["tracking_ratio_median"] == pytest.approx(0.4)
    assert by[2.0]["measurement_ratio_median"] == pytest.approx(0.2)
    assert by[2.0]["wires"] == 3 and by[2.0]["rejected"] == 1 and by[0.5]["rejected"] == 0
    assert by[0.5]["adaptive/rti"]["true_tracking_rms_mm"] == pytest.approx([0.01, 0.02, 0.03])


def test_the_report_has_a_line_per_factor_and_set_point_with_the_peaks_and_the_rejected_wire():
    text = study.report(_rows(), ["--wires", "3"], 60.0)
    line = next(x for x in text.splitlines() if x.startswith("| 2 | 1.0 Hz |"))
    cells = [c.strip() for c in line.split("|")[1:-1]]
    assert cells[2] == "3 (1)" and cells[7] == "0.40" and cells[8] == "0.20"
    assert cells[9] == "402.0 (RTI 402.0)" and cells[10] == "520 (RTI 520)"
    assert cells[5] == f"{np.median([0.04, 0.08, 0.12]):.4f} ({np.percentile([0.04, 0.08, 0.12], 90):.4f})"
    assert "factor 2 wire 3: no stroke" in text


def test_bad_inputs_name_what_is_allowed():
    with pytest.raises(ValueError, match="system must be one of single_spring, opposing"):
        study.run("nozzle", 1, [1.0], ["circle"], 2.0, print)
    with pytest.raises(ValueError, match="factors in"):
        study.run("opposing", 1, [0.0], ["1.0 Hz"], 2.0, print)


def test_the_committed_report_is_its_json_and_pins_what_a_narrower_or_wider_spread_does():
    """reports/mpc/grain_spread.* (session 16: opposing test wires 0-3, factors 0.5, 1, 2): the report is the JSON's
    markdown. As measured: at the benchmark's spread (1) every RTI run keeps 423 K / 600 MPa; with the grains half as
    spread the observer loses test wire 2's state (0.06 mm at 1 Hz against 0.0095 at 1) and the RTI takes it beyond
    both limits (425.8 K / 634 MPa at 1 Hz, 436.8 K / 696 MPa on the step): the back-off does not cover it; twice as
    spread, the median measurement error at 1 Hz nearly doubles, within the limits."""
    import json

    root = Path(__file__).resolve().parents[2] / "reports" / "mpc"
    saved = json.loads((root / "grain_spread.json").read_text())
    assert (root / "grain_spread.md").read_text() == study.report(saved["rows"], saved["argv"], saved["elapsed_s"])
    rti = {(r["factor"], r["scenario"], r["wire"]): r for r in saved["rows"] if r.get("controller") == "rti"}
    assert all(r["peak_temperature_K"] <= 423.0 and r["peak_stress_MPa"] <= 600.0
               for (f, _, _), r in rti.items() if f in (1.0, 2.0))
    lost = rti[(0.5, "1.0 Hz", 2)]
    assert lost["measurement_rms_mm"] > 5 * rti[(1.0, "1.0 Hz", 2)]["measurement_rms_mm"]
    assert lost["peak_temperature_K"] > 423.0 and lost["peak_stress_MPa"] > 600.0
    by = {(e["factor"], e["scenario"]): e for e in study.summary(saved["rows"])}
    assert np.median(by[(2.0, "1.0 Hz")]["adaptive/rti"]["measurement_rms_mm"]) > 1.5 * np.median(
        by[(1.0, "1.0 Hz")]["adaptive/rti"]["measurement_rms_mm"])
