"""problems/saturation_study.py: the split of a run's true error by the power limits, on signals whose split is known."""

from __future__ import annotations

import numpy as np
import pytest


def _signals(n: int = 400):
    """Four quarters: the first (outside the RMS window) anything; then at the maximum power short of the set point in
    the heating direction (the position above it: heating lowers it), at the minimum power below it (past it while
    cooling), and between the limits with an error of either sign."""
    t = np.arange(n) * 0.0025
    reference = np.zeros(n)
    true = np.zeros(n)
    power = np.full(n, 0.2)
    q = n // 4
    true[:q] = 5e-4  # outside the window: must not count
    power[:q] = 0.4
    true[q:2 * q], power[q:2 * q] = 2e-4 - 1e-6 * np.arange(q), 0.4  # heating-limited, the position falling
    true[2 * q:3 * q], power[2 * q:3 * q] = -1e-4, 0.06  # cooling-limited
    true[3 * q:] = np.where(np.arange(n - 3 * q) % 2 == 0, 1e-4, -1e-4)  # free, between the limits
    return t, reference, true, power


def test_error_split_shares_and_window(problem_script):
    study = problem_script("saturation_study")
    t, reference, true, power = _signals()
    split = study.error_split(reference, true, power, (0.06, 0.4), t)
    q = t.size // 4
    e = (reference - true)[q:]
    squared = e ** 2
    total = squared.sum()
    assert split["rms_mm"] == pytest.approx(1e3 * np.sqrt(np.mean(squared)), rel=1e-12)
    assert split["heating_limited_share"] == pytest.approx(squared[:q].sum() / total, rel=1e-12)
    assert split["cooling_limited_share"] == pytest.approx(squared[q:2 * q].sum() / total, rel=1e-12)
    assert split["at_max_share"] == pytest.approx(1 / 3) and split["at_min_share"] == pytest.approx(1 / 3)
    assert split["unlimited_rms_mm"] == pytest.approx(1e3 * np.sqrt(squared[2 * q:].sum() / squared.size), rel=1e-12)
    assert split["heating_motion_mm_per_s"] < -0.3  # falls at 0.4 mm/s (more at the quarter's edges): HEATING_SIGN -1
    assert study.HEATING_SIGN == -1.0


def test_error_split_counts_nothing_limited_when_the_error_points_the_other_way(problem_script):
    """At the maximum power with the wire already past the set point (below it), or at the minimum short of it, the
    limit is not what holds the wire back: none of that error is the power's."""
    study = problem_script("saturation_study")
    t, reference, true, power = _signals()
    q = t.size // 4
    true[q:2 * q] = -2e-4  # at the maximum power but past the set point
    true[2 * q:3 * q] = 1e-4  # at the minimum power but short of it (heating would help, not cooling)
    split = study.error_split(reference, true, power, (0.06, 0.4), t)
    assert split["heating_limited_share"] == 0.0 and split["cooling_limited_share"] == 0.0
    assert split["unlimited_rms_mm"] == pytest.approx(split["rms_mm"], rel=1e-12)


def test_summary_ratios_per_wire(problem_script):
    study = problem_script("saturation_study")
    rows = []
    for wire, (rti, pid, limited) in enumerate([(0.1, 0.1, 0.9), (0.01, 0.04, 0.0), (0.02, 0.04, 0.1)]):
        common = {"wire": wire, "scenario": "1.0 Hz", "at_max_share": 0.0, "at_min_share": 0.0,
                  "heating_motion_mm_per_s": -1.0}
        rows.append({**common, "estimator": "adaptive", "controller": "rti", "rms_mm": rti, "bench_rms_mm": rti,
                     "heating_limited_share": limited, "cooling_limited_share": 0.0,
                     "unlimited_rms_mm": rti * np.sqrt(1 - limited)})
        rows.append({**common, "estimator": "mapping", "controller": "pid", "rms_mm": pid, "bench_rms_mm": pid + 1e-3,
                     "heating_limited_share": 0.0, "cooling_limited_share": 0.0, "unlimited_rms_mm": pid})
    s = study.summary(rows, "1.0 Hz")
    assert s["wires"] == 3 and s["ratio_median"] == pytest.approx(0.5)
    assert s["mostly_limited_wires"] == 1 and s["ratio_median_mostly_limited"] == pytest.approx(1.0)
    assert s["ratio_median_others"] == pytest.approx(0.375) and s["bench_agreement_mm"] == pytest.approx(1e-3)


REPORT = __import__("pathlib").Path(__file__).resolve().parents[2] / "reports" / "mpc" / "saturation.json"


def test_the_committed_report_is_written_from_its_json_and_agrees_with_the_benchmark_rows(problem_script):
    """reports/mpc/saturation.md is what the script writes from its JSON; its runs are the benchmark's (per wire within
    0.03 mm of the row, the computation delay as measured that day; 1 Hz and 2 Hz within 2 um), and its key numbers
    (session 23, each wire's own set points; session 21's, with the nominal wire's: 13 wires mostly limited at 1 Hz,
    0.84 of the PI on those against 0.65 on the others): at 1 Hz 9 of 30 wires have most of the RTI's error at a power
    limit, and the RTI is about 0.55 of the tuned PI on those and on the others alike; at 2 Hz 29 wires do."""
    import json

    study = problem_script("saturation_study")
    data = json.loads(REPORT.read_text())
    assert REPORT.with_suffix(".md").read_text() == study.report(data["rows"], data["meta"], data["argv"],
                                                                 data["elapsed_s"])
    one, two, step = (study.summary(data["rows"], sc) for sc in ("1.0 Hz", "2.0 Hz", "Step"))
    assert one["wires"] == two["wires"] == step["wires"] == 30
    assert one["bench_agreement_mm"] < 2e-3 and two["bench_agreement_mm"] < 2e-3 and step["bench_agreement_mm"] < 0.03
    assert one["ratio_median"] == pytest.approx(0.55, abs=0.02)
    assert one["mostly_limited_wires"] == 9
    assert one["ratio_median_mostly_limited"] == pytest.approx(0.56, abs=0.02)
    assert one["ratio_median_others"] == pytest.approx(0.51, abs=0.02)
    # the rows' RTI settings
    assert data["meta"]["settings"] == {"fine_intervals": 10, "fine_interval_s": 0.01, "power_change_scale_W": 1.0}
    assert two["mostly_limited_wires"] == 29
    motion = [r["heating_motion_mm_per_s"] * study.HEATING_SIGN for r in data["rows"]
              if r["heating_motion_mm_per_s"] == r["heating_motion_mm_per_s"]]  # runs with samples at the maximum
    assert min(motion) >= 0.0 and sum(m > 0 for m in motion) >= 0.9 * len(motion)  # heating lowered the position


def test_a_run_moving_against_the_heating_sign_is_refused_and_bad_input_is_named(problem_script):
    study = problem_script("saturation_study")
    t, reference, true, power = _signals()
    split = study.error_split(reference, true, power, (0.06, 0.4), t)
    study.check_heating_direction(split, "ok")  # falls at the maximum: passes
    rising = study.error_split(reference, true[::-1].copy(), power, (0.06, 0.4), t)  # rises at the maximum
    with pytest.raises(RuntimeError, match="against HEATING_SIGN"):
        study.check_heating_direction(rising, "reversed")
    study.check_heating_direction({**split, "heating_motion_mm_per_s": float("nan")}, "never at the maximum")
    with pytest.raises(ValueError, match="one wire's power"):
        study.error_split(reference, true, np.c_[power, power], (0.06, 0.4), t)
    with pytest.raises(ValueError, match="no wire with both configurations at 2.0 Hz"):
        study.summary([], "2.0 Hz")


def test_render_rewrites_the_report_from_the_json(problem_script, tmp_path):
    study = problem_script("saturation_study")
    out = tmp_path / "saturation.md"
    study.main(["--from-json", str(REPORT), "--out", str(out)])
    assert out.read_text() == REPORT.with_suffix(".md").read_text()
