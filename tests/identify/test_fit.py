"""Collocation (Ipopt) fits recovering known constants from logs of the independent integrator.

The recovery tests fit CVODES runs (:mod:`sma_opt.identify.simulated`), not logs of the fit's own
Radau IIA discretisation, so a bug shared by the fit and its data would show. The fit model then
reproduces a log at the true constants only to its discretisation error at the log's sample
interval; each test states that error as measured and holds its tolerance within about 1.5x of
it. The shooting method and the opposing pair: test_shooting.py.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from sma_opt.identify import simulated
from sma_opt.identify.fit import FitError, FitSettings, fit, predict
from sma_opt.identify.logs import LoggedTest
from sma_opt.identify.synthetic import opposing_log, synthetic_log
from sma_opt.parameters import load_parameters

TRUTH = load_parameters("furst2012_tensile_100um")


def synthetic(stress: float, samples: int = 41, noise: float = 0.0, seed: int = 0) -> LoggedTest:
    """A heating-cooling ramp 300 -> 420 -> 300 K at constant stress, strain from the fit's own model."""
    temperature = np.concatenate([np.linspace(300, 420, samples // 2 + 1), np.linspace(420, 300, samples // 2 + 1)[1:]])
    time = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(temperature)) / 0.1)])
    metadata = {"system": "constant_stress", "stress_Pa": stress, "initial_state": [1.0, 0.0]}
    return synthetic_log("constant_stress", TRUTH, {"time_s": time, "temperature_K": temperature}, metadata,
                         {"strain": noise}, seed, f"synthetic_{stress / 1e6:.0f}MPa.csv")


@lru_cache(maxsize=None)
def cvodes(stress: float, noise: float = 0.0, seed: int = 0) -> LoggedTest:
    """One constant-stress thermal cycle by CVODES (295 -> 434 -> 300 K in 120 s, logged at 1 Hz: 121 samples)."""
    return simulated.constant_stress_log(TRUTH, stress, {"strain": noise} if noise else None, seed, sample_rate_hz=1.0)


#: The fit model's prediction at the true constants against each CVODES log, RMS over the strain
#: range: the Radau discretisation error at 1 Hz (measured 0.466, 0.526, 0.432 %). It comes from the
#: samples next to the fronts, where latent heat holds the wire near 378 K and the strain depends on
#: fractions of a kelvin; 0.5 Hz gives 1.3-2.0 %, 2 Hz 0.17 %.
DISCRETISATION = {100e6: 0.0070, 150e6: 0.0079, 200e6: 0.0065}


def test_constant_stress_fit_model_against_cvodes():
    for stress, tolerance in DISCRETISATION.items():
        log = cvodes(stress)
        assert np.ptp(log["strain"]) > 0.04  # the cycle transforms the wire fully
        error = simulated.discretisation_error(log, "constant_stress", TRUTH)["strain"]
        assert error < tolerance, (stress, error)


def test_predict_reproduces_its_own_synthetic_log():
    log = synthetic(150e6)
    result = predict(log, "constant_stress", TRUTH)
    assert result["rms"][log.name]["strain"] < 1e-12
    assert log["strain"].max() > 0.03  # the ramp transforms the wire


def test_noise_free_recovery_of_transformation_strain():
    logs = [cvodes(100e6), cvodes(150e6)]
    start = TRUTH.with_values(transformation_strain=TRUTH["transformation_strain"] * 0.7)
    result = fit(logs, "constant_stress", start, ["transformation_strain"], settings=FitSettings(fit_initial_state=False))
    # measured: eps_T -0.117 % off (the discretisation's bias), RMS strain 2.06e-4 and 2.30e-4
    assert result.values["transformation_strain"] == pytest.approx(TRUTH["transformation_strain"], rel=1.75e-3)
    assert max(r["strain"] for r in result.rms.values()) < 3.5e-4
    assert result.verdict.grade == "good", result.verdict.describe()
    fitted = result.parameters
    assert fitted["transformation_strain"] == result.values["transformation_strain"]
    assert fitted.provenance["fitted"] == ["transformation_strain"] and len(fitted.provenance["logs"]) == 2


def test_noisy_recovery_lies_within_three_standard_errors():
    # 1e-3 strain noise, so that the noise-free bias (eps_T -0.117 %, 4.5 standard errors at 1e-4
    # noise) is under half a standard error here: the test checks the standard error, not the bias
    noise = 1e-3
    logs = [cvodes(100e6, noise, 1), cvodes(150e6, noise, 2)]
    start = TRUTH.with_values(transformation_strain=TRUTH["transformation_strain"] * 1.3)
    result = fit(logs, "constant_stress", start, ["transformation_strain"],
                 settings=FitSettings(fit_initial_state=False, noise={"strain": noise}))
    error = abs(result.values["transformation_strain"] - TRUTH["transformation_strain"])
    assert 0 < result.stderr["transformation_strain"] < 0.01 * TRUTH["transformation_strain"]
    assert error < 3 * result.stderr["transformation_strain"]
    for log in logs:  # residuals at the noise level (measured 0.87 and 1.04 of it)
        assert 0.8 * noise < result.rms[log.name]["strain"] < 1.25 * noise


def test_fit_input_errors():
    log = synthetic(150e6, samples=11)
    with pytest.raises(KeyError, match="transformation_strian"):
        fit([log], "constant_stress", TRUTH, ["transformation_strian"])
    with pytest.raises(FitError, match="outside its bounds"):
        fit([log], "constant_stress", TRUTH, ["transformation_strain"], bounds={"transformation_strain": (0.05, 0.06)})
    with pytest.raises(FitError, match="at least one log"):
        fit([], "constant_stress", TRUTH, ["transformation_strain"])
    bad = LoggedTest("no_stress.csv", dict(log.columns), {"system": "constant_stress"})
    with pytest.raises(Exception, match="stress_Pa"):
        predict(bad, "constant_stress", TRUTH)


@pytest.mark.parametrize("method", ["collocation", "shooting"])
def test_cli_fit_and_predict(tmp_path, method):
    import json

    from click.testing import CliRunner

    from sma_opt.cli import main
    from sma_opt.identify.logs import write_log

    paths = []
    for stress in (100e6, 150e6):
        paths.append(str(write_log(cvodes(stress), tmp_path / f"syn_{stress / 1e6:.0f}.csv")))
    start = TRUTH.with_values(transformation_strain=0.03)
    start_path = start.save(tmp_path / "start.json")
    out, summary = tmp_path / "fitted.json", tmp_path / "fit.json"
    result = CliRunner().invoke(main, ["fit", *paths, "--system", "constant_stress", "--params", str(start_path),
                                       "--fit", "transformation_strain", "--out", str(out), "--json", str(summary),
                                       "--report", str(tmp_path / "report"), "--method", method])
    assert result.exit_code == 0, result.output
    data = json.loads(summary.read_text())
    # CVODES logs, initial states fitted: measured -8.0e-5 (collocation) and -4.9e-5 (shooting) off 0.042
    assert abs(data["parameters"]["transformation_strain"]["value"] - 0.042) < 1.2e-4
    assert data["verdict"]["grade"] == "good"
    assert set(data["rms"]) == {"syn_100", "syn_150"}
    assert (tmp_path / "report" / "fit.png").exists()
    result = CliRunner().invoke(main, ["predict", paths[0], "--system", "constant_stress", "--params", str(out),
                                       "--json", str(tmp_path / "p.json"), "--plot", str(tmp_path / "p.png")])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "p.json").read_text())["rms"]["syn_100"]["strain"] < 3.2e-4  # measured 2.09e-4, 2.06e-4


def test_global_screening_then_local_fit():
    logs = [cvodes(150e6)]
    start = TRUTH.with_values(transformation_strain=0.02)
    result = fit(logs, "constant_stress", start, ["transformation_strain"],
                 bounds={"transformation_strain": (0.01, 0.08)},
                 settings=FitSettings(fit_initial_state=False, global_samples=8, global_starts=2))
    # measured -0.206 % (the discretisation's bias on this log)
    assert result.values["transformation_strain"] == pytest.approx(TRUTH["transformation_strain"], rel=3.1e-3)
    assert result.parameters.entry("transformation_strain").note.startswith("start 0.02")  # provenance: the user's start


def test_single_spring_fit_model_agrees_with_the_simulator():
    """The fit's single_spring model (Radau IIA per sample) against simulate() (CVODES) on the same locked run.

    Both discretisations of the same equations (the same smoothed rates), the log starting at the
    lock: measured 3.25e-5 of the stroke RMS at 10 Hz and 3.2e-7 at 40 Hz (all channels within 1.14x of it). (The check this replaces
    measured 0.15 %: it took the locked segment's first kept sample, one 5 ms step after the lock,
    as the lock, shifting the reference by a sample.)
    """
    params = load_parameters("furst2012_single_spring")
    for rate, tolerance in ((10.0, 5e-5), (40.0, 4.8e-7)):
        log = simulated.single_spring_log(params, sample_rate_hz=rate)
        errors = simulated.discretisation_error(log, "single_spring", params)
        assert errors["displacement_m"] < tolerance, (rate, errors)
        assert max(errors.values()) < 1.5 * tolerance, (rate, errors)

FRONT_CONSTANTS = ["transformation_stress_low", "stress_temperature_slope", "hysteresis_width", "transformation_strain"]


def at_truth_low_temperature(result) -> dict[str, float]:
    """The fitted values with sigma_AL taken on the fitted line at the truth's T_L (the estimate moves T_L)."""
    values = dict(result.values)
    shift = TRUTH["low_temperature"] - result.parameters["low_temperature"]
    values["transformation_stress_low"] += values["stress_temperature_slope"] * shift
    return values


def test_estimate_from_transformation_temperatures():
    from sma_opt.identify.initial import estimate_constant_stress

    logs = [cvodes(s) for s in (100e6, 150e6, 200e6)]
    start = TRUTH.with_values(**{n: TRUTH[n] * f for n, f in zip(FRONT_CONSTANTS, (1.3, 0.7, 1.3, 0.7))})
    estimate = estimate_constant_stress(logs, start, low_temperature="keep")
    # measured: sigma_AL -6.2 %, slope -0.035 %, width -4.8 %, eps_T 3e-10 (thermal activation puts
    # the mid-stroke temperatures 1-2 K off the transformation temperatures; 1 K samples)
    for name, tolerance in zip(FRONT_CONSTANTS, (0.093, 5e-4, 0.072, 1e-8)):
        assert estimate[name] == pytest.approx(TRUTH[name], rel=tolerance), name



def test_noise_free_recovery_from_30_percent_off():
    logs = [cvodes(s) for s in (100e6, 150e6, 200e6)]
    start = TRUTH.with_values(**{n: TRUTH[n] * f for n, f in zip(FRONT_CONSTANTS, (1.3, 0.7, 1.3, 0.7))})
    result = fit(logs, "constant_stress", start, FRONT_CONSTANTS,
                 settings=FitSettings(fit_initial_state=False, estimate_start=True))
    values = at_truth_low_temperature(result)
    # measured: -0.028, +0.020, +0.006, -0.122 % (the discretisation's bias)
    for name, tolerance in zip(FRONT_CONSTANTS, (4.2e-4, 3e-4, 1e-4, 1.83e-3)):
        assert values[name] == pytest.approx(TRUTH[name], rel=tolerance), name
    assert result.verdict.grade == "good", result.verdict.describe()


def test_noisy_recovery_of_all_front_constants_within_three_standard_errors():
    # 2e-3 strain noise: the discretisation's bias (at most 10 standard errors at 1e-4 noise) is
    # then at most half a standard error, so this checks the standard errors
    noise = 2e-3
    logs = [cvodes(s, noise, i) for i, s in enumerate((100e6, 200e6))]
    start = TRUTH.with_values(**{n: TRUTH[n] * f for n, f in zip(FRONT_CONSTANTS, (0.7, 1.3, 0.7, 1.3))})
    result = fit(logs, "constant_stress", start, FRONT_CONSTANTS,
                 settings=FitSettings(fit_initial_state=False, estimate_start=True, noise={"strain": noise}))
    values = at_truth_low_temperature(result)
    for name in FRONT_CONSTANTS:  # measured: -1.6, +1.7, +1.2, -0.5 standard errors
        assert abs(values[name] - TRUTH[name]) < 3 * result.stderr[name], name


SPRING = load_parameters("furst2012_single_spring")
SPRING_CONSTANTS = ["convection_coefficient", "transformation_strain", "resistivity_austenite", "resistivity_martensite",
                    "hysteresis_width"]


def test_single_spring_noise_free_recovery_from_10_percent_off():
    """Shooting from 10 % off on the CVODES log.

    (Collocation reached the same point in 30 Ipopt iterations from one start trajectory and ran
    out of 1000 iterations from the same trajectory solved to another rounding: its Ipopt path
    is a lottery on this log, so the recovery test uses the shooting method, which minimises the
    same cost on the same discretisation.)
    """
    start = SPRING.with_values(**{n: SPRING[n] * (1.1 if i % 2 == 0 else 0.9) for i, n in enumerate(SPRING_CONSTANTS)})
    result = fit([simulated.single_spring_log(SPRING)], "single_spring", start, SPRING_CONSTANTS,
                 settings=FitSettings(fit_initial_state=False, method="shooting"))
    # measured: at most 1.9e-5 relative (convection), the others under 7e-6
    for name, tolerance in zip(SPRING_CONSTANTS, (2.8e-5, 1e-5, 2e-6, 2e-6, 9e-6)):
        assert result.values[name] == pytest.approx(SPRING[name], rel=tolerance), name


OPPOSING = load_parameters("furst2012_opposing")
def test_opposing_model_predicts_its_own_log_and_moves_both_wires():
    """Forward model of the locked opposing pair (its fit: tests/identify/test_shooting.py)."""
    log = opposing_log(OPPOSING)
    assert np.ptp(log["displacement_m"]) > 5e-4  # both wires actuate in turn
    result = predict(log, "opposing", OPPOSING)
    assert max(result["rms"][log.name].values()) < 1e-12
