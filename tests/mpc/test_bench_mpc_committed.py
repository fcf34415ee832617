"""The committed closed-loop benchmark (reports/bench/mpc.json) and what is written from it.

The targets are what :func:`mpc.bench_mpc.targets_measured` computes from the rows' per-wire errors, the
reports (reports/mpc/mpc.md, reports/closed_loop/monte_carlo.md and the generated block of docs/mpc.md)
are what :mod:`mpc.mc_report` writes from the JSON, and the key numbers are pinned as measured.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from mpc import bench_mpc, mc_report
from mpc import montecarlo as mc

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "reports" / "bench" / "mpc.json"


@pytest.fixture(scope="module")
def data():
    return json.loads(BENCH.read_text())


def test_targets_are_computed_from_the_rows(data):
    assert bench_mpc.targets_measured(data["rows"], data["known_plant"], data["quiet_timing"]) == \
        data["targets_measured"]


def test_the_reports_are_what_the_code_writes_from_the_json(data, tmp_path, monkeypatch):
    (tmp_path / "docs").mkdir()
    shutil.copy(ROOT / "docs" / "mpc.md", tmp_path / "docs" / "mpc.md")
    monkeypatch.chdir(ROOT)  # as `python -m mpc.mc_report` runs: the JSON named relative to the checkout
    mc_report.write_all("reports/bench/mpc.json", tmp_path)
    for relative in ("reports/mpc/mpc.md", "reports/closed_loop/monte_carlo.md", "docs/mpc.md"):
        assert (tmp_path / relative).read_text() == (ROOT / relative).read_text(), relative


def test_every_row_of_the_two_self_calibrating_systems_has_thirty_test_wires(data):
    for row in data["rows"]:
        if row["system"] in mc.SELF_CALIBRATING and "skipped" not in row and row["controller"] != "converged":
            assert row["wires"] == 30 and len(row["per_wire"]["true_tracking_rms_mm"]) == 30


def _targets(data) -> dict:
    return {(e["system"], e["scenario"]): e for e in data["targets_measured"]}


def test_key_numbers_the_self_calibrated_observer_reads_every_wire_within_a_third_of_the_mapping(data):
    # issue 17's measurement target, as measured (30 wires per system, seed 2): median per-wire ratio 0.10 to 0.19
    for (system, scenario), entry in _targets(data).items():
        if system in mc.SELF_CALIBRATING:
            assert entry["measurement_ratio_to_mapping"]["median"] < 0.25, (system, scenario)
            assert entry["met"]["measurement_ratio_to_mapping"]


def test_key_numbers_tracking_against_the_tuned_baseline_and_the_known_plant(data):
    # as measured: the RTI on the self-calibrated observer halves the mapping's tuned PI/PID on the opposing pair at
    # 1 Hz (per-wire median 0.23) and on the single SMA-spring at 2 Hz (0.49), but not at the single SMA-spring's
    # 1 Hz (1.34: the PI/PID on the mapping tracks the slow sinusoids better); against the converged NMPC on the
    # perfectly known plant the opposing pair's 1 Hz is 4.9x (the target: 1.5x)
    t = _targets(data)
    assert t[("opposing", "1.0 Hz")]["ratio_to_tuned_baseline"]["median"] == pytest.approx(0.23, abs=0.05)
    assert t[("single_spring", "2.0 Hz")]["ratio_to_tuned_baseline"]["median"] == pytest.approx(0.49, abs=0.05)
    assert t[("single_spring", "1.0 Hz")]["ratio_to_tuned_baseline"]["median"] > 1.0
    assert t[("opposing", "1.0 Hz")]["ratio_to_converged_known_plant"]["median"] == pytest.approx(4.9, rel=0.2)


def test_key_numbers_on_the_opposing_pair_the_pi_pid_on_the_self_calibrated_observer_beats_the_rti_on_it(data):
    # a finding of this run, said in docs/mpc.md: on the sinusoids the self-calibration, not the NMPC, carries the
    # opposing pair's gain (the steps: the RTI on it slightly ahead, 0.102 against 0.107 mm median)
    rows = {(r["scenario"], r["estimator"], r["controller"]): r for r in data["rows"] if r["system"] == "opposing"}
    for scenario in ("0.2 Hz", "1.0 Hz", "2.0 Hz"):
        pid = rows[(scenario, "adaptive", "pid")]["true_tracking_rms_mm"]["median"]
        assert pid < rows[(scenario, "adaptive", "rti")]["true_tracking_rms_mm"]["median"], scenario
        assert pid < 0.5 * rows[(scenario, "mapping", "pid")]["true_tracking_rms_mm"]["median"], scenario


def test_key_numbers_the_plants_limits_over_the_population(data):
    # the population-wide check (issue 17 item 4), as measured: the RTI on the self-calibrated observer keeps every
    # single SMA-spring wire within 423 K and 600 MPa (session 11), but not every opposing wire, even with the
    # back-off measured on the training wires and the extreme corner (session 12: hottest 432-438 K, most stressed
    # 644-666 MPa over the set points); the PI/PID has no limits (up to about 530 K and 1170 MPa on the mapping)
    t = _targets(data)
    for scenario in ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"):
        assert t[("single_spring", scenario)]["met"]["limits"], scenario
        opposing = t[("opposing", scenario)]
        assert not opposing["met"]["limits"], scenario
        assert 423.0 < opposing["peak_temperature_K"] < 445.0 and 600.0 < opposing["peak_stress_MPa"] < 700.0
    rows = {(r["system"], r["scenario"], r["estimator"], r["controller"]): r for r in data["rows"]}
    assert rows[("opposing", "1.0 Hz", "mapping", "pid")]["peak_temperature_K"] > 500.0


def test_key_numbers_the_converged_nmpc_rows(data):
    # the converged NMPC on the observer: every single-spring set point on 30 wires, the opposing pair's 1 Hz, 2 Hz
    # and Step on its first 10 wires, compiled (the MX graph); medians as measured: opposing 0.108 / 0.099 / 0.085 mm
    rows = {(r["system"], r["scenario"]): r for r in data["rows"] if r["controller"] == "converged"}
    for scenario in ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"):
        assert rows[("single_spring", scenario)]["wires"] == 30
    for scenario in ("1.0 Hz", "2.0 Hz", "Step"):
        row = rows[("opposing", scenario)]
        assert row["wires"] == 10 and row["compiled"]
    assert rows[("opposing", "1.0 Hz")]["true_tracking_rms_mm"]["median"] == pytest.approx(0.108, abs=0.01)


def test_key_numbers_the_back_off_held_on_the_training_wires_and_not_on_the_test_wires(data):
    # session 12 (issue 17 items 3 and 4): the opposing pair's RTI on the self-calibrated observer, its settings tuned
    # (power_change_scale_W 0.5 of the four candidates) and its back-off measured on 3 training wires and the extreme
    # corner: they peaked at 421 K and 603 MPa with none, so the back-off is 0 K and 13 MPa, and held there; on the
    # 30 test wires the limits are still exceeded: the training set has no wire whose estimate runs as cool as the
    # worst test wires' (docs/mpc.md)
    tuning = data["details"]["tuning"]["opposing"]
    backoff = tuning["backoff"]
    assert backoff["held"] and backoff["temperature_backoff_K"] == 0.0
    assert backoff["stress_backoff_Pa"] == pytest.approx(13.2e6, abs=1e6)
    assert backoff["rounds"][0]["peak_temperature_K"] < 423.0 < _targets(data)[("opposing", "2.0 Hz")]["peak_temperature_K"]
    assert tuning["nmpc"]["adaptive"]["changes"] == {"power_change_scale_W": 0.5}
    for row in data["rows"]:
        if row["system"] == "opposing" and (row["estimator"], row["controller"]) == ("adaptive", "rti"):
            assert row["nmpc_settings"] == {"power_change_scale_W": 0.5, "stress_backoff_Pa": backoff["stress_backoff_Pa"]}


def test_key_numbers_the_time_per_sample_alone_on_the_machine(data):
    # session 12's quiet timing (subnormals flushed in the compiled kernels, the observer's outputs through buffers):
    # estimator plus controller p99 0.94 ms on the single SMA-spring (target 1.25 ms: met; session 11: 1.51 ms) and
    # 1.32 ms on the opposing pair (not met; session 11: 2.08 ms), the RTI on the self-calibrated observer
    quiet = data["quiet_timing"]
    assert quiet["single_spring"]["adaptive/rti"]["p99"] == pytest.approx(0.94, abs=0.2)
    assert quiet["opposing"]["adaptive/rti"]["p99"] == pytest.approx(1.32, abs=0.25)
    assert quiet["opposing"]["adaptive/rti"]["nmpc_settings"]["power_change_scale_W"] == 0.5  # the rows' settings
    t = _targets(data)
    assert all(t[("single_spring", s)]["met"]["step_ms_p99"] for s in ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"))
    assert not any(t[("opposing", s)]["met"]["step_ms_p99"] for s in ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"))
