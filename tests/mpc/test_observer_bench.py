"""sma-opt bench observer: what it measures and that both observers computed the same thing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mpc import observer_bench

ROOT = Path(__file__).resolve().parents[2]


def test_a_short_observer_bench_writes_its_fields_and_both_observers_agree():
    result = observer_bench.run(repeats=1, duration_s=0.5).to_dict()
    for key in ("name", "ours_s", "baseline", "baseline_s", "speedup", "agreement", "rows", "cases"):
        assert key in result
    assert result["name"] == "observer" and len(result["cases"]) == 2 and len(result["rows"]) == 4
    for case in result["cases"]:
        agreement = case["agreement"]
        assert agreement["max_position_difference_m"] < 1e-9
        assert agreement["newton_evaluations_per_sample_ours"] < agreement["newton_evaluations_per_sample_baseline"]
    with pytest.raises(ValueError, match="duration_s in"):
        observer_bench.run(repeats=1, duration_s=0.1)


def test_the_committed_observer_bench_shows_the_guess_saves_evaluations():
    committed = json.loads((ROOT / "reports" / "bench" / "observer.json").read_text())
    for case in committed["cases"]:
        agreement = case["agreement"]
        assert agreement["max_position_difference_m"] < 1e-9
        assert agreement["newton_evaluations_per_sample_ours"] < 0.85 * agreement["newton_evaluations_per_sample_baseline"]
