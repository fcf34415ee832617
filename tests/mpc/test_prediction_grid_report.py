"""The committed prediction-grid study (reports/mpc/prediction_grid.*): its report is what its code writes from its
data, and the key numbers behind docs/mpc.md's account of the RTI's grid on the known plants."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "mpc" / "prediction_grid.json"


@pytest.fixture(scope="module")
def data():
    return json.loads(REPORT.read_text())


def _error(data, system, controller, grid, scenario) -> float:
    (row,) = [r for r in data["rows"] if (r["system"], r["controller"], r["grid"], r["scenario"])
              == (system, controller, grid, scenario)]
    return row["true_tracking_rms_mm"]


def test_markdown_is_written_from_the_json(data, problem_script):
    study = problem_script("prediction_grid_study")
    assert REPORT.with_suffix(".md").read_text() == study.report(data["rows"], data["argv"], data["elapsed_s"])


def test_fine_first_intervals_track_the_single_spring_closer_on_its_known_plant(data):
    """Measured (session 20): 1 Hz 0.0216 -> 0.0045 mm, 2 Hz 0.064 -> 0.032 mm, the steps 0.043 -> 0.033 mm; with the
    horizon cut to 0.6 s the 0.2 Hz set point is lost (0.42 mm), with 1 s kept it is not."""
    fine, default = "10 x 10 ms, then 10 x 90 ms", "default"
    assert _error(data, "single_spring", "rti", fine, "1.0 Hz") < 0.3 * _error(data, "single_spring", "rti", default,
                                                                                "1.0 Hz")
    assert _error(data, "single_spring", "rti", fine, "2.0 Hz") < 0.7 * _error(data, "single_spring", "rti", default,
                                                                                "2.0 Hz")
    for scenario in ("0.2 Hz", "Step"):
        assert _error(data, "single_spring", "rti", fine, scenario) <= _error(data, "single_spring", "rti", default,
                                                                               scenario) + 1e-3, scenario
    assert _error(data, "single_spring", "rti", "10 x 10 ms, then 10 x 50 ms (0.6 s)", "0.2 Hz") > 0.1


def test_the_converged_nmpc_on_the_default_grid_is_no_closer_than_the_rti_on_the_fine_one(data):
    """The grid, not the single iteration, held the single spring's RTI back on its known plant."""
    for scenario in ("1.0 Hz", "2.0 Hz"):
        converged = _error(data, "single_spring", "converged", "default", scenario)
        assert _error(data, "single_spring", "rti", "10 x 10 ms, then 10 x 90 ms", scenario) < converged, scenario


def test_on_the_opposing_pair_the_fine_grid_tightens_the_known_plant_reference_too(data):
    """Measured (session 20): the converged NMPC on 10 x 10 ms then 10 x 30 ms tracks 1 Hz at 0.0048 against 0.0087 mm
    on the default grid: an RTI moved to a fine grid must be compared with the converged NMPC on it. At 2 Hz the fine
    grids do not help the RTI (0.077 to 0.110 against 0.079 mm)."""
    fine = "10 x 10 ms, then 10 x 30 ms"
    assert _error(data, "opposing", "converged", fine, "1.0 Hz") < 0.7 * _error(data, "opposing", "converged", "default",
                                                                                  "1.0 Hz")
    assert _error(data, "opposing", "rti", fine, "1.0 Hz") < 0.7 * _error(data, "opposing", "rti", "default", "1.0 Hz")
    default_2hz = _error(data, "opposing", "rti", "default", "2.0 Hz")
    assert all(r["true_tracking_rms_mm"] > 0.95 * default_2hz for r in data["rows"]
               if r["system"] == "opposing" and r["controller"] == "rti" and r["scenario"] == "2.0 Hz")


def test_the_known_plant_reference_runs_on_the_grid_that_tracks_closest(data):
    """mpc.bench_mpc.KNOWN_PLANT_CHANGES (the converged NMPC on the perfectly known plant, the reference of the
    targets) is the converged grid of this study that tracks every set point the targets compare with at least as
    close as the other: the reference at its best."""
    from mpc.bench_mpc import KNOWN_PLANT_CHANGES, KNOWN_PLANT_SCENARIOS

    for system, scenarios in KNOWN_PLANT_SCENARIOS.items():
        converged = [r for r in data["rows"] if r["system"] == system and r["controller"] == "converged"]
        (chosen,) = {r["grid"] for r in converged if r["changes"] == KNOWN_PLANT_CHANGES.get(system, {})}
        for scenario in scenarios:
            best = min(r["true_tracking_rms_mm"] for r in converged if r["scenario"] == scenario)
            assert _error(data, system, "converged", chosen, scenario) == best, (system, scenario)
