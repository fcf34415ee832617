"""The polycrystal fit (sma_opt.identify.grains) recovers the distribution of a wire it did not simulate itself.

The logs come from scipy's adaptive Radau at tight tolerances (sma_opt.identify.reference), not from the
fit's fixed Radau IIA steps, so a bug shared by the fit's discretisation and its data cannot pass.
"""

from __future__ import annotations

import numpy as np
import pytest

from sma_opt.identify.fit import FitSettings, fit, predict
from sma_opt.identify.logs import LoggedTest
from sma_opt.identify.reference import constant_stress_strain
from sma_opt.parameters import load_parameters

DISTRIBUTION = ["transformation_stress_low", "transformation_stress_spread", "transformation_stress_skew",
                "transformation_stress_tail"]
TRUTH = load_parameters("furst2012_tensile_100um").with_values(
    low_temperature=343.15, transformation_stress_low=200e6, stress_temperature_slope=7.5e6, hysteresis_width=280e6,
    activation_volume=5e-25, transformation_strain=0.042, grain_count=8, transformation_stress_spread=8e6,
    transformation_stress_skew=0.3, transformation_stress_tail=0.6)


def _cycle(stress_Pa: float) -> LoggedTest:
    """A thermal cycle 300 -> 410 -> 300 K at 0.1 K/s, one sample per kelvin, strain by scipy's Radau."""
    temperature = np.concatenate([np.linspace(300.0, 410.0, 111), np.linspace(409.0, 300.0, 110)])
    time = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(temperature)) / 0.1)])
    # the first strain that both the reference and the fit read as x+ = 0.999 (all but 0.1 % in M+; exactly 1 makes
    # scipy's Radau crawl at 50 MPa), so that they start alike
    fully_martensite = 0.999 * TRUTH["transformation_strain"] + stress_Pa * (1 / TRUTH["modulus_martensite"]
                                                                             - 1 / TRUTH["modulus_austenite"])
    shell = LoggedTest("cycle.csv", {"time_s": time, "temperature_K": temperature,
                                     "strain": np.full(time.size, fully_martensite)}, {"stress_Pa": stress_Pa})
    strain = constant_stress_strain(shell, TRUTH, rtol=1e-10, atol=1e-12)
    return LoggedTest(f"cycle_{stress_Pa / 1e6:.0f}MPa.csv", {"time_s": time, "temperature_K": temperature,
                                                              "strain": strain}, {"stress_Pa": stress_Pa})


@pytest.fixture(scope="module")
def logs():
    return [_cycle(50e6), _cycle(150e6)]


def _start():
    return TRUTH.with_values(source="30 % off", transformation_stress_low=1.3 * 200e6, transformation_stress_spread=0.7 * 8e6,
                             transformation_stress_skew=1.3 * 0.3, transformation_stress_tail=0.7 * 0.6)


def test_centre_width_and_shape_recovered_from_30_percent_off(logs):
    # Radau IIA of degree 5 (order 9) between the 10 s samples, so that the fit's discretisation error is below the
    # issue's 1e-4: measured relative errors 2.9e-7 (sigma_AL), 8.7e-6 (spread), 1.7e-5 (skew), 2.8e-6 (tail),
    # residual RMS 9.3e-7 strain (degree 3 gives 2.5e-4 on spread and skew).
    result = fit(logs, "constant_stress", _start(), DISTRIBUTION, settings=FitSettings(degree=5))
    for name in DISTRIBUTION:
        assert result.values[name] == pytest.approx(TRUTH[name], rel=1e-4), name
    assert max(channels["strain"] for channels in result.rms.values()) < 2e-6
    assert result.verdict.grade == "good", result.verdict.describe()
    # predict takes the same path: the fitted set reproduces the fit's residual
    again = predict(logs[1], "constant_stress", result.parameters, FitSettings(degree=5))["rms"][logs[1].name]["strain"]
    assert again == pytest.approx(result.rms[logs[1].name]["strain"], rel=1e-6)


def test_noisy_recovery_within_three_standard_errors(logs):
    rng = np.random.default_rng(7)
    noise = 3e-4
    noisy = [LoggedTest(log.path, {**log.columns, "strain": log["strain"] + rng.normal(0.0, noise, log.time.size)},
                        dict(log.metadata)) for log in logs]
    result = fit(noisy, "constant_stress", _start(), DISTRIBUTION,
                 settings=FitSettings(noise={"strain": noise}))
    for name in DISTRIBUTION:
        assert abs(result.values[name] - TRUTH[name]) < 3 * result.stderr[name], name
        assert result.stderr[name] < 0.2 * abs(TRUTH[name]), name  # and the data do determine it
