"""Benchmark tables: ratios below 1 printed as such, never a NaN (issue 19)."""

from __future__ import annotations

from sma_opt.bench import BenchResult, speedup_text


def test_ratios_below_one_are_printed_as_such():
    assert speedup_text(24.0) == "speedup 24x"
    assert speedup_text(0.00671) == "ours takes 149x the baseline's time (slower)"
    assert speedup_text(float("nan")) == "speedup not measured"


def test_a_table_with_an_untimed_row_and_a_slow_headline_has_no_nan():
    result = BenchResult("thermal", ours_s=14.9, baseline="lumped wire", baseline_s=0.1, agreement={"diff_Pa": 1.0},
                         rows=[{"model": "clamped", "median_s": 14.9}, {"model": "adiabatic", "median_s": None},
                               {"model": "other", "median_s": float("nan")}],
                         cases=[{"name": "c", "ours_s": 2.0, "baseline_s": 1.0, "speedup": 0.5, "agreement": {}}])
    text = result.table()
    assert "nan" not in text.lower() and "None" not in text
    assert "ours takes 149x the baseline's time (slower)" in text and "speedup 0.00671x" not in text
    assert "ours takes 2x the baseline's time (slower)" in text
