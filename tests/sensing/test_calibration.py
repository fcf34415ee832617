"""Calibration of the linear resistance-to-displacement mapping (2.2.1.1, 2.2.2.2)."""

from __future__ import annotations

import numpy as np
import pytest

from sma_opt.sensing import LinearMapping, MappingError, calibrate_linear


def resistance_on_heating(p: np.ndarray) -> np.ndarray:
    """Hook (rising) below 0.2 W, transformation (falling) to 0.8 W, austenite heating (rising) above."""
    return np.where(p < 0.2, 10.0 + p, np.where(p < 0.8, 10.2 - 2.0 * (p - 0.2), 9.0 + 0.5 * (p - 0.8)))


def synthetic_run(slope=-4e-4, offset=4.1e-3, cycles=5, period=10.0, rate=200.0):
    time = np.arange(0.0, cycles * period, 1.0 / rate)
    phase = (time / period) % 1.0
    power = np.where(phase < 0.5, 2 * phase, 2 - 2 * phase)  # 0 -> 1 W -> 0
    heating = phase < 0.5
    # cooling: the same curve 0.05 W lower (hysteresis)
    resistance = np.where(heating, resistance_on_heating(power), resistance_on_heating(power + 0.05))
    return time, power, resistance, slope * resistance + offset


def test_recovers_a_known_linear_map_and_the_power_limits():
    time, power, resistance, displacement = synthetic_run()
    mapping = calibrate_linear(time, power, resistance, displacement, 10.0)
    assert mapping.slope_m_per_ohm == pytest.approx(-4e-4, rel=1e-9)
    assert mapping.offset_m == pytest.approx(4.1e-3, rel=1e-9)
    assert mapping.power_max_W == pytest.approx(0.8, abs=0.01)  # lowest resistance while heating
    assert mapping.power_min_W == pytest.approx(0.15, abs=0.01)  # highest resistance while cooling
    assert mapping(9.5) == pytest.approx(-4e-4 * 9.5 + 4.1e-3)


def test_lower_limit_from_all_samples_and_a_fixed_ceiling():
    time, power, resistance, displacement = synthetic_run()
    mapping = calibrate_linear(time, power, resistance, displacement, 10.0, lower_from="all", power_ceiling_W=0.7)
    assert mapping.power_min_W == pytest.approx(0.2, abs=0.01)  # the global maximum sits on the heating branch
    assert mapping.power_max_W == 0.7


def test_noisy_recovery_within_the_fit_uncertainty():
    time, power, resistance, displacement = synthetic_run()
    rng = np.random.default_rng(1)
    noisy = displacement + rng.normal(0.0, 1e-6, displacement.size)
    mapping = calibrate_linear(time, power, resistance, noisy, 10.0)
    assert mapping.slope_m_per_ohm == pytest.approx(-4e-4, rel=1e-2)


def test_the_first_cycle_is_dropped():
    time, power, resistance, displacement = synthetic_run()
    displacement = displacement.copy()
    displacement[time < 10.0] += 1e-3  # a first cycle from another state must not bias the fit
    mapping = calibrate_linear(time, power, resistance, displacement, 10.0)
    assert mapping.offset_m == pytest.approx(4.1e-3, rel=1e-9)


def test_bad_calibration_data_is_rejected():
    time, power, resistance, displacement = synthetic_run()
    bad = resistance.copy()
    bad[7] = np.nan
    with pytest.raises(MappingError, match="resistance_ohm has non-finite values \\(first at sample 7\\)"):
        calibrate_linear(time, power, bad, displacement, 10.0)
    with pytest.raises(MappingError, match="must be a 1-D array"):
        calibrate_linear(time, power[:-1], resistance, displacement, 10.0)
    with pytest.raises(MappingError, match="fewer than 10 samples"):
        calibrate_linear(time, power, resistance, displacement, 100.0)
    with pytest.raises(MappingError, match="lower_from"):
        calibrate_linear(time, power, resistance, displacement, 10.0, lower_from="heating")


def test_mapping_saves_and_loads(tmp_path):
    mapping = LinearMapping(-4e-4, 4.1e-3, 0.1, 0.8, -1e-3, 0.0, "test")
    assert LinearMapping.load(mapping.save(tmp_path / "map.json")) == mapping
    (tmp_path / "bad.json").write_text('{"type": "quadratic"}')
    with pytest.raises(MappingError, match="not a linear mapping"):
        LinearMapping.load(tmp_path / "bad.json")
    with pytest.raises(MappingError, match="power_min_W < power_max_W"):
        LinearMapping(-4e-4, 0.0, 0.9, 0.8, -1e-3, 0.0)
