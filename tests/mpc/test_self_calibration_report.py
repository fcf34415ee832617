"""The committed self-calibration study (reports/mpc/self_calibration.*) is what its code writes from its own data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "mpc" / "self_calibration.json"


@pytest.fixture(scope="module")
def study(problem_script):
    return problem_script("self_calibration_study")


@pytest.fixture(scope="module")
def report():
    if not REPORT.is_file():
        pytest.skip("no committed self-calibration study")
    return json.loads(REPORT.read_text())


def test_rows_are_the_summary_of_the_committed_per_wire_runs(report, study):
    rows = [row for system, wires in report["wires"].items() for row in study.summarise(system, wires)]
    assert rows == report["rows"]


def test_markdown_is_written_from_the_json(report, study):
    assert (REPORT.with_suffix(".md")).read_text() == study.markdown(report)


def test_key_numbers_self_calibrated_observer_reads_the_single_spring_within_a_third_of_the_mapping(report):
    # the measurement target on the single SMA-spring, pinned as measured (30 wires, seed 2; session 13): every
    # scenario's median ratio of the self-calibrated observer's measurement error to the mapping's below 1/3 (measured
    # 0.16 to 0.23), under the joint EKF's (0.66 to 0.92) and under the nominal observer's (1.56 to 2.30)
    rows = {(r["scenario"], r["estimator"]): r["measurement_ratio_to_mapping"]["median"] for r in report["rows"]
            if r["system"] == "single_spring" and r["controller"] == "pid"}
    scenarios = {scenario for scenario, _ in rows}
    assert len(scenarios) == 4
    assert all(r["wires"] >= 30 for r in report["rows"] if r["system"] == "single_spring")
    for scenario in scenarios:
        calibrated = rows[(scenario, "self-calibrated observer")]
        assert calibrated < 1.0 / 3.0, scenario
        assert calibrated < rows[(scenario, "joint EKF observer")] < rows[(scenario, "nominal observer")], scenario
    assert np.isfinite([r["true_tracking_rms_mm"]["p90"] for r in report["rows"]]).all()


def test_drift_option_sets_every_channel_and_refuses_a_wild_value(study):
    from mpc.population import WireSpread

    wire = WireSpread().draw("opposing", 1, 2)[0]
    drifted = study.with_drift(wire, 1e-3)
    assert drifted.sensor.drift_ohm_per_s == (1e-3, 1e-3)
    assert drifted.sensor.offset_ohm == wire.sensor.offset_ohm and drifted.params is wire.params
    assert study.with_drift(wire, None) is wire
    with pytest.raises(ValueError, match=r"--drift-ohm-per-s must lie in \[-0.01, 0.01\] ohm/s"):
        study.with_drift(wire, 0.5)


def test_the_drift_study_report_is_what_its_code_writes_and_names_its_command(study):
    """reports/mpc/self_calibration_drift.* (session 23: 10 single-spring and 10 opposing test wires, 1 mohm/s, the
    benchmark's set points and RTI settings, with the drift-carrying observer beside the self-calibrated one): the rows
    are the summary of the per-wire runs, the report the markdown of the JSON, with the command that ran it. Key
    numbers as measured: issue 17's target there (the self-calibrated observer's measurement error at most a fifth of
    the mapping's) is missed on every single-spring set point (median 0.21-0.34 under the PI) and met on the opposing
    pair's but the PI's 2 Hz (0.22); carrying the fitted drift as a state lowers the single spring's median on all four
    set points (0.0077 -> 0.0058 mm at 0.2 Hz) and raises the opposing pair's on three (session 16's smaller run, with
    the opposing observer on a single crystal, had it lower on all eight)."""
    drift = json.loads((ROOT / "reports" / "mpc" / "self_calibration_drift.json").read_text())
    rows = [row for system, wires in drift["wires"].items() for row in study.summarise(system, wires)]
    assert rows == drift["rows"] and drift["drift_ohm_per_s"] == 1e-3
    text = (ROOT / "reports" / "mpc" / "self_calibration_drift.md").read_text()
    assert text == study.markdown(drift)
    assert "self_calibration_study.py --wires 10 --rti --carry-drift --drift-ohm-per-s 0.001`" in text
    assert drift["set_points"] == {"single_spring": "wire", "opposing": "nominal"}
    medians = {(r["system"], r["scenario"], r["estimator"], r["controller"]): r for r in drift["rows"]}
    plain = {k[:2]: r for k, r in medians.items() if k[2:] == ("self-calibrated observer", "pid")}
    carried = {k[:2]: r for k, r in medians.items() if k[2:] == (study.CARRIED, "pid")}
    assert len(plain) == len(carried) == 8
    ratio = {k: r["measurement_ratio_to_mapping"]["median"] for k, r in plain.items()}
    assert all(v > 0.2 for (system, _), v in ratio.items() if system == "single_spring")
    assert [sc for (system, sc), v in ratio.items() if system == "opposing" and v > 0.2] == ["2.0 Hz"]
    lower = {k: carried[k]["measurement_rms_mm"]["median"] < plain[k]["measurement_rms_mm"]["median"] for k in plain}
    assert all(v for (system, _), v in lower.items() if system == "single_spring")
    assert sum(not v for (system, _), v in lower.items() if system == "opposing") == 3
    assert study._wire_flags({"wires": {"opposing": [{}] * 30}}) == " --systems opposing"


def test_the_report_names_every_non_default_option_it_ran_with(study):
    # the session-11 report ran with --rti and --duration 2 and named neither
    result = {"wires": {"single_spring": [{}] * 30, "opposing": [{}] * 10}, "duration_s": 2.0, "cycles": 3,
              "rows": [{"controller": "pid"}, {"controller": "rti"}]}
    assert study._command_flags(result) == " --opposing-wires 10 --duration 2 --cycles 3 --rti"
    plain = {"wires": {"single_spring": [{}] * 30, "opposing": [{}] * 30}, "duration_s": 4.0, "cycles": 2,
             "rows": [{"controller": "pid"}]}
    assert study._command_flags(plain) == ""


def test_the_carry_drift_probe_on_the_populations_own_drift_reads_worse_in_the_median(study):
    """reports/mpc/carry_drift_probe/ (session 16: 6 single-spring and 3 opposing test wires, the population's own
    drift, U(-0.5, +0.5) mohm/s): the report is its JSON's markdown; as measured, the drift-carrying observer reads worse
    in the median than the self-calibrated one on 6 of the 8 set points (the reason it is not the default: it pays off
    on the 1 mohm/s drift of reports/mpc/self_calibration_drift.*, not on the population's)."""
    probe = json.loads((ROOT / "reports" / "mpc" / "carry_drift_probe" / "self_calibration.json").read_text())
    assert (ROOT / "reports" / "mpc" / "carry_drift_probe" / "self_calibration.md").read_text() == study.markdown(probe)
    assert probe["drift_ohm_per_s"] is None
    medians = {(r["system"], r["scenario"], r["estimator"]): r["measurement_rms_mm"]["median"] for r in probe["rows"]}
    worse = [medians[(s, sc, e)] > medians[(s, sc, "self-calibrated observer")] for s, sc, e in medians
             if e == study.CARRIED]
    assert len(worse) == 8 and sum(worse) == 6
