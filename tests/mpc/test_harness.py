"""The closed-loop harness: true errors, the RMS window, time per sample, the plant's compute delay."""

from __future__ import annotations

import time

import numpy as np
import pytest

from mpc.controllers import PIController
from mpc.harness import ClosedLoopResult, run_closed_loop
from tests.mpc.toy import ToyPlant


def test_tracking_error_is_the_plants_when_the_estimate_is_wrong():
    """An estimator 0.2 mm off: the PI drives the estimate onto the set point, so the plant sits 0.2 mm away.
    The headline (true) error reports that; only the column named estimate-based is small."""
    plant = ToyPlant()
    bias = 0.2e-3

    def biased(readings, powers):
        return (readings[0] - plant.r0) * plant.slope + bias

    pi = PIController(200.0, 4000.0, 0.0, 1.0, plant.rate_hz)
    result = run_closed_loop(plant, biased, pi, lambda t: -0.5e-3, 3.0, (0.0, 1.0))
    m = result.metrics()
    assert m["true_tracking_rms_mm"] == pytest.approx(0.2, abs=0.02)  # the bias (tail after settling)
    assert m["estimate_tracking_rms_mm"] < 0.05
    assert m["measurement_rms_mm"] == pytest.approx(0.2, abs=0.01)
    assert np.allclose(result.true_m, result.measured_m - bias)  # true_m is the plant's, not the estimate


def test_metrics_use_the_last_three_quarters():
    """Errors differ by quarter (1, 2, 1, 1 mm after the first): the window of the last three quarters, not
    the last half nor the whole run."""
    t = np.arange(400) / 100.0
    reference = np.zeros(400)
    true = np.select([t < 1.0, t < 2.0], [5e-3, 2e-3], 1e-3)
    estimate = true + 0.5e-3
    result = ClosedLoopResult(t, reference, estimate, true, np.full(400, 0.2), np.zeros(400), np.full(400, 1e-5),
                              (0.1, 0.3))
    m = result.metrics()
    assert m["true_tracking_rms_mm"] == pytest.approx(np.sqrt((4 + 1 + 1) / 3))  # 1.414; last half: 1.0
    assert m["estimate_tracking_rms_mm"] == pytest.approx(np.sqrt((2.5 ** 2 + 1.5 ** 2 * 2) / 3))
    assert m["measurement_rms_mm"] == pytest.approx(0.5)
    assert m["time_beyond_power_limit_s"] == 0.0 and m["peak_power_W"] == 0.2


def test_laser_feedback_estimate_tracking_uses_the_fed_back_signal():
    t = np.arange(400) / 100.0
    true, estimate = np.full(400, 0.001), np.full(400, 0.003)
    laser = ClosedLoopResult(t, np.zeros(400), estimate, true, np.full(400, 0.2), np.zeros(400), np.full(400, 1e-5),
                             (0.1, 0.3), feedback_m=true)
    m = laser.metrics()
    assert m["estimate_tracking_rms_mm"] == pytest.approx(1.0)  # eq. 2.48: set point minus laser
    assert m["true_tracking_rms_mm"] == pytest.approx(1.0)
    assert m["measurement_rms_mm"] == pytest.approx(2.0)  # eq. 2.46: laser minus the resistance estimate
    with pytest.raises(ValueError, match="feedback must be 'resistance' or 'laser'"):
        run_closed_loop(None, None, None, None, 1.0, (0.0, 1.0), feedback="camera")


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_time_per_sample_includes_the_estimator():
    """A 3 ms estimator and a fast controller at 400 Hz: every sample is over the 2.5 ms period."""
    plant = ToyPlant()

    def slow_estimate(readings, powers):
        _busy(3e-3)
        return (readings[0] - plant.r0) * plant.slope

    pi = PIController(200.0, 4000.0, 0.0, 1.0, plant.rate_hz)
    result = run_closed_loop(plant, slow_estimate, pi, lambda t: -0.5e-3, 0.1, (0.0, 1.0))
    timing = result.step_timing()
    assert timing["median_ms"] >= 3.0 and timing["max_ms"] >= timing["p99_ms"] >= timing["median_ms"]
    assert timing["over_period_share"] == 1.0
    assert np.median(result.controller_s) < 1e-3  # the controller alone is fast: the estimator is counted
    assert result.metrics()["over_period_share"] == 1.0


def test_plant_holds_the_previous_powers_for_the_compute_delay():
    from mpc.plant import single_spring_plant

    delayed, reference = single_spring_plant(), single_spring_plant()
    for plant in (delayed, reference):
        plant.step([0.3])
    delayed.step([0.0], delay_s=1.0)  # longer than the period: the previous 0.3 W all interval
    reference.step([0.3])
    np.testing.assert_allclose(delayed.state, reference.state, rtol=1e-6, atol=1e-9)
    half, full = single_spring_plant(), single_spring_plant()
    half.step([0.4], delay_s=0.5 / half.rate_hz)
    full.step([0.4])
    assert half.state[-1] < full.state[-1] - 1e-4  # half the interval unpowered: cooler (K)
    with pytest.raises(ValueError, match="delay_s must be a finite time >= 0 s"):
        half.step([0.1], delay_s=-1.0)


def test_sensor_offsets_per_wire():
    from mpc.plant import SensorOptions, opposing_plant

    plain = opposing_plant()
    offset = opposing_plant(sensor=SensorOptions(offset_ohm=(0.3, -0.1), drift_ohm_per_s=(1e-3, 0.0)))
    np.testing.assert_allclose(offset.measure() - plain.measure(), [0.3, -0.1], atol=1e-12)
    with pytest.raises(ValueError, match=r"SensorOptions.offset_ohm must give 1 or 2 values"):
        opposing_plant(sensor=SensorOptions(offset_ohm=(0.1, 0.2, 0.3))).measure()
    with pytest.raises(ValueError, match="SensorOptions.drift_ohm_per_s must be finite"):
        SensorOptions(drift_ohm_per_s=float("nan"))


def test_the_plants_hottest_wire_and_highest_stress_are_logged():
    """A constant power that transforms the nominal single SMA-spring: the run's peak temperature and stress are the
    plant's own (its state's temperature, its output stress), sample by sample, and reach the metrics."""
    from mpc.population import build_plant

    plant = build_plant("single_spring")
    result = run_closed_loop(plant, lambda readings, powers: 0.0, lambda target, measured: [0.3], lambda t: 0.0,
                             0.5, (0.0, 0.43))
    # the independent log: the same constant power on a fresh rig, read from the plant after each step
    other, temperatures, stresses = build_plant("single_spring"), [], []
    for _ in range(result.time_s.size):
        temperatures.append(float(other.state[other.system.state_names().index("temperature")]))
        stresses.append(other.truth()["stress_Pa"])
        other.step([0.3])
    assert np.allclose(result.peak_temperature_K, temperatures, rtol=0, atol=1e-9)
    assert np.allclose(result.peak_stress_Pa, stresses, rtol=1e-12)
    m = result.metrics()
    assert m["peak_temperature_K"] == pytest.approx(max(temperatures)) and m["peak_temperature_K"] > 330.0
    assert m["peak_stress_MPa"] == pytest.approx(1e-6 * max(stresses))
    toy = run_closed_loop(ToyPlant(), lambda r, p: 0.0, lambda t, m: [0.1], lambda t: 0.0, 0.1, (0.0, 1.0))
    assert toy.peak_temperature_K is None and "peak_temperature_K" not in toy.metrics()
