"""The fit verdict (sma_opt.identify.verdict) on arrays, on fits, and in the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sma_opt.identify.verdict import (BOUND_TOLERANCE, CORRELATION_QUESTIONABLE, RELATIVE_RMS_POOR,
                                      STROKE_RATIO_POOR, bound_distance, judge_fit)

TIME = np.linspace(0.0, 100.0, 201)
#: A thermal cycle's strain: transformed (0.04) for the middle half of the log, else 0.
STROKE = np.where((TIME > 25) & (TIME < 75), 0.04, 0.0)
NOISE = {"strain": 1e-4}
NAMES = ["transformation_strain", "hysteresis_width"]
VALUES = {"transformation_strain": 0.04, "hysteresis_width": 2e8}
STDERR = {"transformation_strain": 1e-5, "hysteresis_width": 1e6}
LOWER, UPPER = np.array([0.01, 5e7]), np.array([0.16, 8e8])


def signals(fitted: np.ndarray) -> dict:
    return {"log": {"time_s": TIME, "measured_strain": STROKE, "fitted_strain": fitted}}


def test_a_flat_fit_is_poor_with_its_stroke_ratio_and_rms():
    flat = np.full_like(STROKE, STROKE.mean())
    verdict = judge_fit(signals(flat), NOISE, NAMES, VALUES, STDERR, np.eye(2), LOWER, UPPER)
    assert verdict.grade == "poor"
    criteria = {r.criterion: r for r in verdict.reasons}
    assert criteria["stroke_ratio"].value == 0.0 and criteria["stroke_ratio"].threshold == STROKE_RATIO_POOR
    # a flat line through a log transformed half of the time: RMS = half the range
    assert criteria["relative_rms"].value == pytest.approx(0.5, abs=0.01)
    assert criteria["relative_rms"].threshold == RELATIVE_RMS_POOR
    assert verdict.describe().startswith("poor fit: log: strain: the model reproduces 0 % of the measured strain range")


def test_a_close_fit_is_good():
    close = STROKE + 1e-4 * np.sin(TIME)  # residual at the noise level
    verdict = judge_fit(signals(close), NOISE, NAMES, VALUES, STDERR, np.eye(2), LOWER, UPPER)
    assert verdict.grade == "good" and verdict.reasons == ()
    assert verdict.stroke_ratio["log"]["strain"] == pytest.approx(1.0, abs=0.01)
    assert verdict.relative_rms["log"]["strain"] == pytest.approx(1e-4 / np.sqrt(2) / 0.04, rel=0.01)
    assert verdict.residual_scale == 1.0  # residuals at the stated noise: standard errors as they are
    assert verdict.describe() == "good fit"


def test_a_constant_at_its_bound_is_questionable_and_named():
    at_bound = dict(VALUES, hysteresis_width=UPPER[1] * (1 - 1e-9))
    verdict = judge_fit(signals(STROKE.copy()), NOISE, NAMES, at_bound, STDERR, np.eye(2), LOWER, UPPER)
    assert verdict.grade == "questionable"
    (reason,) = verdict.reasons
    assert reason.criterion == "at_bound" and reason.subject == "hysteresis_width"
    assert reason.threshold == BOUND_TOLERANCE and reason.value < BOUND_TOLERANCE
    assert "'hysteresis_width' ended at its upper bound 8e+08" in reason.message
    inside = dict(VALUES, hysteresis_width=UPPER[1] - 10 * BOUND_TOLERANCE * (UPPER[1] - LOWER[1]))
    assert judge_fit(signals(STROKE.copy()), NOISE, NAMES, inside, STDERR, np.eye(2), LOWER, UPPER).grade == "good"
    unbounded = np.full(2, np.inf)
    assert judge_fit(signals(STROKE.copy()), NOISE, NAMES, VALUES, STDERR, np.eye(2), -unbounded, unbounded).grade == "good"


def test_bounds_spanning_decades_are_judged_on_a_log_scale():
    """An activation volume of 4.7e-25 m^3 in [1e-26, 1e-20] is a fifth of the way up in decades, not at its bound
    (linearly it would be 4.6e-5 of the interval from it); 1.0001e-26 is at it on either scale."""
    lo, hi = 1e-26, 1e-20
    assert bound_distance(4.7e-25, lo, lo, hi) == pytest.approx(np.log(47) / np.log(1e6), rel=1e-12)
    assert bound_distance(4.7e-25, lo, lo, hi) > 0.2
    assert bound_distance(lo * (1 + 1e-5), lo, lo, hi) < BOUND_TOLERANCE
    assert bound_distance(hi * (1 - 1e-5), hi, lo, hi) < BOUND_TOLERANCE
    # a span of less than LOG_SPAN stays linear (the hysteresis width's [5e7, 8e8])
    assert bound_distance(6e7, 5e7, 5e7, 8e8) == pytest.approx(1e7 / 7.5e8, rel=1e-12)
    names, values = ["activation_volume"], {"activation_volume": 4.7e-25}
    verdict = judge_fit(signals(STROKE.copy()), NOISE, names, values, {"activation_volume": 1e-26}, np.eye(1),
                        np.array([lo]), np.array([hi]))
    assert verdict.grade == "good"


def test_strongly_correlated_pair_and_ill_conditioning_are_questionable():
    r = 0.999
    correlation = np.array([[1.0, r], [r, 1.0]])
    verdict = judge_fit(signals(STROKE.copy()), NOISE, NAMES, VALUES, STDERR, correlation, LOWER, UPPER)
    assert verdict.grade == "questionable"
    pair = next(x for x in verdict.reasons if x.criterion == "correlation")
    assert pair.subject == "transformation_strain, hysteresis_width"
    assert pair.value == pytest.approx(r) and pair.threshold == CORRELATION_QUESTIONABLE
    # three constants, no pair above 0.99, but one combination nearly undetermined
    # (x3 = (x1 + x2) / sqrt(2) + a little: pairwise correlations 0 and 0.707)
    eps = 1e-5
    c = 1.0 / np.sqrt(2.0 * (1.0 + eps))
    correlation = np.array([[1.0, 0.0, c], [0.0, 1.0, c], [c, c, 1.0]])
    names = NAMES + ["transformation_stress_low"]
    values, stderr = dict(VALUES, transformation_stress_low=1e8), dict(STDERR, transformation_stress_low=1e6)
    verdict = judge_fit(signals(STROKE.copy()), NOISE, names, values, stderr, correlation,
                        np.append(LOWER, 1e7), np.append(UPPER, 1e9))
    assert [x.criterion for x in verdict.reasons] == ["condition"]
    assert verdict.reasons[0].value == pytest.approx(4.0 / eps, rel=0.01)  # eigenvalues 2 and eps / 2


def test_relative_standard_errors_are_scaled_by_the_residual():
    # residual 10x the stated noise: standard errors count 10x larger
    fitted = STROKE + 1e-3 * np.where(np.arange(TIME.size) % 2 == 0, 1.0, -1.0)
    stderr = dict(STDERR, transformation_strain=0.03 * 0.04)  # 3 % as given, 30 % scaled
    verdict = judge_fit(signals(fitted), NOISE, NAMES, VALUES, stderr, np.eye(2), LOWER, UPPER)
    assert verdict.residual_scale == pytest.approx(10.0, rel=0.01)
    (reason,) = verdict.reasons
    assert reason.criterion == "relative_stderr" and reason.grade == "questionable"
    assert reason.value == pytest.approx(0.3, rel=0.01)
    undetermined = dict(STDERR, transformation_strain=np.nan)
    verdict = judge_fit(signals(STROKE.copy()), NOISE, NAMES, VALUES, undetermined, np.eye(2), LOWER, UPPER)
    assert verdict.grade == "poor" and verdict.reasons[0].subject == "transformation_strain"


def test_channels_inside_the_noise_are_not_judged_on_stroke():
    data = signals(STROKE.copy())
    data["log"]["measured_force_N"] = 1e-3 * np.cos(TIME)  # 2 noise levels peak to peak
    data["log"]["fitted_force_N"] = np.zeros_like(TIME)
    verdict = judge_fit(data, {"strain": 1e-4, "force_N": 1e-3}, NAMES, VALUES, STDERR, np.eye(2), LOWER, UPPER)
    assert verdict.grade == "good" and set(verdict.stroke_ratio["log"]) == {"strain"}


# ------------------------------------------------------------------------------------------
# On fits and in the CLI: a tiny constant-stress log whose start puts the transformation far
# outside the temperature sweep; fitting eps_T alone cannot move the fronts, so the fit converges
# (Ipopt: Solve_Succeeded) to a flat curve.


def tiny_log():
    from sma_opt.identify.synthetic import synthetic_log
    from sma_opt.parameters import load_parameters

    truth = load_parameters("furst2012_tensile_100um")
    temperature = np.concatenate([np.linspace(300, 420, 8), np.linspace(420, 300, 8)[1:]])
    time = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(temperature)) / 0.1)])
    metadata = {"system": "constant_stress", "stress_Pa": 150e6, "initial_state": [1.0, 0.0]}
    return truth, synthetic_log("constant_stress", truth, {"time_s": time, "temperature_K": temperature}, metadata,
                                path="tiny.csv")


def test_a_fit_that_cannot_transform_is_poor_and_a_good_one_is_good():
    from sma_opt.identify.fit import FitSettings, fit

    truth, log = tiny_log()
    settings = FitSettings(fit_initial_state=False)
    stuck = truth.with_values(hysteresis_width=1.5e9, transformation_strain=0.03)  # sigma_M far below: no reversion
    flat = fit([log], "constant_stress", stuck, ["transformation_strain"], settings=settings)
    assert flat.status == "Solve_Succeeded"
    assert flat.verdict.grade == "poor"
    assert flat.verdict.stroke_ratio["tiny"]["strain"] < 1e-3
    assert flat.summary()["verdict"]["grade"] == "poor"
    good = fit([log], "constant_stress", truth.with_values(transformation_strain=0.03), ["transformation_strain"],
               settings=settings)
    assert good.verdict.grade == "good", good.verdict.describe()
    assert good.verdict.stroke_ratio["tiny"]["strain"] == pytest.approx(1.0, abs=1e-6)


def test_cli_prints_poor_fit_and_strict_exits_3(tmp_path):
    from click.testing import CliRunner

    from sma_opt.cli import EXIT_POOR_FIT, main
    from sma_opt.identify.logs import write_log

    truth, log = tiny_log()
    path = str(write_log(log, tmp_path / "tiny.csv"))
    # both phases metastable over the log (sigma_M below and sigma_A above the test stress at every temperature): no
    # transformation whatever the fitted initial state, so the fit is flat
    start = truth.with_values(transformation_stress_low=1e9, hysteresis_width=1.5e9,
                              transformation_strain=0.03).save(tmp_path / "start.json")
    arguments = ["fit", path, "--system", "constant_stress", "--params", str(start), "--fit", "transformation_strain",
                 "--out", str(tmp_path / "fitted.json"), "--json", str(tmp_path / "fit.json"), "--method", "shooting"]
    # shooting: on this degenerate (flat) problem Ipopt's iteration count depends on rounding-level details of the start
    plain = CliRunner().invoke(main, arguments)
    assert plain.exit_code == 0, plain.output
    assert "solver: " in plain.output
    assert "verdict: poor fit: tiny: strain: the model reproduces 0 % of the measured strain range" in plain.output
    assert json.loads((tmp_path / "fit.json").read_text())["verdict"]["grade"] == "poor"
    strict = CliRunner().invoke(main, arguments + ["--strict"])
    assert strict.exit_code == EXIT_POOR_FIT == 3, strict.output
    assert (tmp_path / "fitted.json").exists()  # written before the exit
