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
    # issue 17's measurement target, as measured (30 wires per system, seed 2): median per-wire ratio 0.09 to 0.19
    for (system, scenario), entry in _targets(data).items():
        if system in mc.SELF_CALIBRATING:
            assert entry["measurement_ratio_to_mapping"]["median"] < 0.25, (system, scenario)
            assert entry["met"]["measurement_ratio_to_mapping"]


def test_key_numbers_tracking_against_the_tuned_baseline_and_the_known_plant(data):
    # as measured (session 13): the RTI on the self-calibrated observer halves the mapping's tuned PI/PID on the
    # single SMA-spring at 2 Hz (per-wire median 0.49) but not at its 1 Hz (1.34: the PI/PID on the mapping tracks the
    # slow sinusoids better), and on the opposing pair, planning within the back-off measured on 10 training wires
    # (30 K, 169 MPa), only on the steps (0.30); at 1 Hz 0.85 (session 12, with a 13 MPa back-off: 0.23) and 23x the
    # converged NMPC on the perfectly known plant (the target: 1.5x; session 12: 4.9x)
    t = _targets(data)
    assert t[("single_spring", "2.0 Hz")]["ratio_to_tuned_baseline"]["median"] == pytest.approx(0.49, abs=0.05)
    assert t[("single_spring", "1.0 Hz")]["ratio_to_tuned_baseline"]["median"] > 1.0
    assert t[("opposing", "Step")]["ratio_to_tuned_baseline"]["median"] == pytest.approx(0.30, abs=0.05)
    assert t[("opposing", "1.0 Hz")]["ratio_to_tuned_baseline"]["median"] == pytest.approx(0.85, abs=0.1)
    assert t[("opposing", "1.0 Hz")]["ratio_to_converged_known_plant"]["median"] == pytest.approx(23.3, rel=0.2)


def test_key_numbers_on_the_opposing_pair_the_pi_pid_on_the_self_calibrated_observer_beats_the_rti_on_it(data):
    # a finding said in docs/mpc.md: on the sinusoids the self-calibration, not the NMPC, carries the opposing pair's
    # gain (session 13: PI/PID on it 0.012 / 0.023 / 0.090 mm median, the RTI within its back-off 0.037 / 0.21 / 0.28;
    # the steps: the RTI ahead, 0.046 against 0.109 mm)
    rows = {(r["scenario"], r["estimator"], r["controller"]): r for r in data["rows"] if r["system"] == "opposing"}
    for scenario in ("0.2 Hz", "1.0 Hz", "2.0 Hz"):
        pid = rows[(scenario, "adaptive", "pid")]["true_tracking_rms_mm"]["median"]
        assert pid < rows[(scenario, "adaptive", "rti")]["true_tracking_rms_mm"]["median"], scenario
        assert pid < 0.5 * rows[(scenario, "mapping", "pid")]["true_tracking_rms_mm"]["median"], scenario


def test_key_numbers_the_plants_limits_over_the_population(data):
    # the population-wide check (issue 17 item 4), as measured: the RTI on the self-calibrated observer keeps every
    # single SMA-spring wire within 423 K and 600 MPa, and (session 13) every opposing wire at 1 Hz, but not at
    # 0.2 Hz, 2 Hz and the steps: there one or two of the 30 wires (test wires 2 and 8) go over, up to 445 K and
    # 770 MPa, and on each of them the self-calibrated observer has lost the wire's state (its measurement error
    # over ten times the median wire's, on every set point; its fitted constants are right, docs/mpc.md); the PI/PID
    # has no limits (up to about 530 K and 1170 MPa on the mapping)
    import numpy as np

    t = _targets(data)
    rows = {(r["system"], r["scenario"], r["estimator"], r["controller"]): r for r in data["rows"]}
    for scenario in ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"):
        assert t[("single_spring", scenario)]["met"]["limits"], scenario
        assert t[("opposing", scenario)]["met"]["limits"] == (scenario == "1.0 Hz"), scenario
        wires = rows[("opposing", scenario, "adaptive", "rti")]["per_wire"]
        over = (np.array(wires["peak_temperature_K"]) > 423.0) | (np.array(wires["peak_stress_MPa"]) > 600.0)
        measurement = np.array(wires["measurement_rms_mm"])
        assert over.sum() <= 2 and set(np.flatnonzero(over)) <= {2, 8}, scenario
        assert np.all(measurement[over] > 10.0 * np.median(measurement)), scenario
    assert t[("opposing", "Step")]["peak_temperature_K"] == pytest.approx(445.3, abs=3.0)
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
    # session 13 (issue 17 items 3 and 4): the RTI on the self-calibrated observer, its settings tuned and its
    # back-off measured on 10 training wires and the extreme corner. Opposing pair: power_change_scale_W 0.5 of the
    # four candidates; with no back-off they peaked at 451 K and 759 MPa, so the back-off is 30 K and 169 MPa, which
    # held in the second round (422 K, 593 MPa) at 2.4x the tracking error; on the test wires the limits are still
    # exceeded, on the two wires whose observer lost their state (see the limits test). Single spring: 384 K and 313 MPa
    # with none, no back-off
    tuning = data["details"]["tuning"]["opposing"]
    backoff = tuning["backoff"]
    assert backoff["held"] and len(backoff["rounds"]) == 2
    assert backoff["rounds"][0]["peak_temperature_K"] == pytest.approx(451.5, abs=3.0)
    assert backoff["temperature_backoff_K"] == pytest.approx(30.5, abs=2.0)
    assert backoff["stress_backoff_Pa"] == pytest.approx(168.5e6, abs=10e6)
    assert backoff["rounds"][1]["peak_temperature_K"] < 423.0 < _targets(data)[("opposing", "2.0 Hz")]["peak_temperature_K"]
    assert tuning["nmpc"]["adaptive"]["changes"] == {"power_change_scale_W": 0.5}
    for row in data["rows"]:
        if row["system"] == "opposing" and (row["estimator"], row["controller"]) == ("adaptive", "rti"):
            assert row["nmpc_settings"] == {"power_change_scale_W": 0.5,
                                            "temperature_backoff_K": backoff["temperature_backoff_K"],
                                            "stress_backoff_Pa": backoff["stress_backoff_Pa"]}
    single = data["details"]["tuning"]["single_spring"]["backoff"]
    assert single["held"] and single["temperature_backoff_K"] == 0.0 and single["stress_backoff_Pa"] == 0.0


def test_key_numbers_the_time_per_sample_alone_on_the_machine(data):
    # session 13's quiet timing, the RTI on the self-calibrated observer with the rows' settings: estimator plus
    # controller p99 0.71 ms on the single SMA-spring (target 1.25 ms: met; session 12: 0.94 ms) and 1.83 ms on the
    # opposing pair (not met; session 12: 1.32 ms, with a 13 MPa back-off: its 30 K and 169 MPa keep the QP's
    # constraints active more often)
    quiet = data["quiet_timing"]
    assert quiet["single_spring"]["adaptive/rti"]["p99"] == pytest.approx(0.71, abs=0.2)
    assert quiet["opposing"]["adaptive/rti"]["p99"] == pytest.approx(1.83, abs=0.3)
    assert quiet["opposing"]["adaptive/rti"]["nmpc_settings"]["power_change_scale_W"] == 0.5  # the rows' settings
    t = _targets(data)
    assert all(t[("single_spring", s)]["met"]["step_ms_p99"] for s in ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"))
    assert not any(t[("opposing", s)]["met"]["step_ms_p99"] for s in ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"))
