"""The committed back-off cause study (reports/mpc/backoff_cause.*): its report is what its code writes from its
data, and the key numbers behind docs/mpc.md's account of where the opposing back-off comes from."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "mpc" / "backoff_cause.json"


@pytest.fixture(scope="module")
def study(problem_script):
    return problem_script("backoff_cause_study")


@pytest.fixture(scope="module")
def data():
    if not REPORT.is_file():
        pytest.skip("no committed back-off cause study")
    return json.loads(REPORT.read_text())


def test_markdown_is_written_from_the_json(data, study):
    text = study.report(data["rows"], data["settings"], data["elapsed_s"], data["argv"], study.saved_noise_K(data))
    assert REPORT.with_suffix(".md").read_text() == text


def test_the_temperature_error_is_the_observers_and_its_covariance_does_not_cover_it(data):
    """With no back-off the plant ran past 423 K on rigs where the observer read the hottest sample cold by up to
    12 K, while its standard deviation there was about 1 K (measured: median error 3.8 K, largest 12.0 K; median
    std 1.0 K; 8 of 21 runs within 3 std)."""
    rows = data["rows"]
    errors = np.array([r["error_at_peak_K"] for r in rows])
    stds = np.array([r["std_at_peak_K"] for r in rows])
    assert len(rows) == 21 and data["settings"] == {"power_change_scale_W": 0.5}
    assert np.max(errors) == pytest.approx(12.0, abs=0.1) and np.median(errors) == pytest.approx(3.8, abs=0.1)
    assert np.median(stds) == pytest.approx(1.0, abs=0.1)
    assert int(np.sum(np.abs(errors) <= 3.0 * stds)) == 8
    over = [r for r in rows if r["peak_true_K"] > 423.0]
    assert over and all(r["estimate_at_peak_K"] < 423.0 - 2.0 for r in over)  # the plan saw itself inside the limit


def test_the_online_transformation_stress_estimate_is_biased_low_on_every_wire(data):
    """The augmented EKF through the calibration recording: every estimate far below the drawn factor, none within
    3 std, though in nearly the drawn order (measured: -0.42 to -0.16; rank correlation 0.86)."""
    replays = {r["rig"]: r["transformation_stress"] for r in data["rows"]}
    off = np.array([t["estimated"] - t["drawn"] for t in replays.values()])
    assert len(replays) == 7 and np.all(off < -0.15) and off.min() == pytest.approx(-0.424, abs=0.002)
    assert all(abs(o) > 3.0 * t["std"] for o, t in zip(off, replays.values()))


def test_temperature_error_takes_the_plants_hottest_sample_and_wire(study):
    class Log:
        true_K = [[400.0, 410.0], [420.0, 430.0], [405.0, 401.0]]
        estimate_K = [[401.0, 409.0], [419.0, 421.0], [404.0, 402.0]]
        std_K = [[1.0, 1.0], [1.0, 2.5], [1.0, 1.0]]

    figures = study.temperature_error(Log())
    assert figures["peak_true_K"] == 430.0 and figures["estimate_at_peak_K"] == 421.0
    assert figures["std_at_peak_K"] == 2.5 and figures["error_at_peak_K"] == 9.0  # true minus estimate
    assert figures["error_mean_K"] == pytest.approx(np.mean([-1, 1, 1, 9, 1, -1]))


def test_the_shadow_observers_figures_are_at_the_same_sample_and_its_priors_are_checked(study):
    class Log:
        true_K = [[400.0, 410.0], [420.0, 430.0]]
        estimate_K = [[401.0, 409.0], [419.0, 421.0]]
        std_K = [[1.0, 1.0], [1.0, 2.5]]
        shadow_estimate_K = [[400.0, 411.0], [420.0, 426.0]]
        shadow_std_K = [[1.0, 1.0], [1.0, 3.0]]

    figures = study.temperature_error(Log())
    assert figures["shadow_estimate_at_peak_K"] == 426.0 and figures["shadow_std_at_peak_K"] == 3.0
    assert figures["shadow_error_at_peak_K"] == 4.0
    assert study.parse_considered(["latent_heat=0.058", "hysteresis_width=0.05"]) == {"latent_heat": 0.058,
                                                                                     "hysteresis_width": 0.05}
    for bad in ("latent_heat", "latent_heat=1.5", "=0.1", "latent_heat=x"):
        with pytest.raises(ValueError, match="NAME=STD"):
            study.parse_considered([bad])


AFTER = ROOT / "reports" / "mpc" / "backoff_cause_after.json"


def test_after_the_heat_balance_fix_the_hot_sample_is_read_within_a_few_kelvins(data, study):
    """The same study on the same rigs with the observer's temperature noise 0.05 K per step (session 19,
    mpc.self_calibration.OBSERVER_TEMPERATURE_NOISE_K): at the plant's hottest sample the error's median 3.8 -> 0.2 K,
    its largest 12.0 -> 4.4 K, the run's largest 99th percentile 14.0 -> 5.4 K, the hottest sample 430.2 -> 424.5 K;
    the report is what the code writes from its JSON."""
    if not AFTER.is_file():
        pytest.skip("no committed after-fix study")
    after = json.loads(AFTER.read_text())
    text = study.report(after["rows"], after["settings"], after["elapsed_s"], after["argv"],
                        after["temperature_noise_K_per_step"])
    assert AFTER.with_suffix(".md").read_text() == text
    assert after["temperature_noise_K_per_step"] == 0.05 and data.get("temperature_noise_K_per_step") is None
    rigs = [(r["rig"], r["scenario"]) for r in after["rows"]]
    assert rigs == [(r["rig"], r["scenario"]) for r in data["rows"]]  # the same rigs and set points
    errors = np.array([r["error_at_peak_K"] for r in after["rows"]])
    before = np.array([r["error_at_peak_K"] for r in data["rows"]])
    assert np.median(errors) == pytest.approx(0.17, abs=0.1) and np.max(errors) == pytest.approx(4.4, abs=0.1)
    assert np.max(errors) < 0.5 * np.max(before) and np.median(errors) < 0.25 * np.median(before)
    assert max(r["error_p99_K"] for r in after["rows"]) == pytest.approx(5.4, abs=0.1)
    assert max(r["peak_true_K"] for r in after["rows"]) == pytest.approx(424.5, abs=0.1)
