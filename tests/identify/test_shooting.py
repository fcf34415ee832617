"""Single-shooting fits (sma_opt.identify.shooting): exact Jacobian, same optimum as collocation, recovery.

The recovery tests fit CVODES runs (:mod:`sma_opt.identify.simulated`), the fit model's own
Radau logs only the Jacobian and same-optimum checks: the fit model reproduces the CVODES logs at
the true constants to 3.4e-5 (single spring, 10 Hz) and 4.2e-5 (opposing pair, 10 Hz) of each
channel's range RMS, so a noise-free recovery is good to about 1e-5 relative on well-determined
constants; each tolerance is about 1.5x the error measured.
"""

from __future__ import annotations

import numpy as np
import pytest

import sma_opt.statespace.step as step
from sma_opt.identify import simulated
from sma_opt.identify.fit import FitError, FitSettings, fit
from sma_opt.identify.shooting import ShootingProblem
from sma_opt.identify.synthetic import opposing_log, single_spring_log
from sma_opt.parameters import load_parameters
from sma_opt.statespace.step import StepFailure

SPRING = load_parameters("furst2012_single_spring")
OPPOSING = load_parameters("furst2012_opposing")
NOISE = {"resistance_ohm": 0.05, "displacement_m": 1e-6, "force_N": 1e-3}
OPPOSING_NOISE = {"resistance_ohm_1": 0.05, "resistance_ohm_2": 0.05, "displacement_m": 1e-6, "force_N_2": 1e-3}
CONSTANTS = ["convection_coefficient", "transformation_strain", "resistivity_austenite", "resistivity_martensite",
             "hysteresis_width"]
SHOOTING = FitSettings(fit_initial_state=False, method="shooting")


def off_by_30_percent(params, names, first=1.3):
    """Alternately 30 % high and 30 % low (starting with ``first``)."""
    return params.with_values(**{n: params[n] * (first if i % 2 == 0 else 2 - first) for i, n in enumerate(names)})


def test_jacobian_matches_central_differences():
    """The implicit-function-theorem sensitivities against central differences of the residuals (opposing pair)."""
    log = opposing_log(OPPOSING, duration_s=8.0)
    names = ["convection_coefficient", "transformation_strain", "hysteresis_width"]
    settings = FitSettings(method="shooting", fit_initial_state=True)
    problem = ShootingProblem([log], "opposing", off_by_30_percent(OPPOSING, names), names, None, settings)
    q = problem.q0.copy()
    q[len(names) + 2] = 2.97  # an initial temperature off 295 K, so its column is exercised too
    J = problem.jacobian(q)
    assert J.shape == (problem.size, len(names) + 6)
    for j in [0, 1, 2, len(names) + 2]:
        step = 1e-6 * max(1.0, abs(q[j]))
        plus, minus = q.copy(), q.copy()
        plus[j] += step
        minus[j] -= step
        fd = (problem.residuals(plus) - problem.residuals(minus)) / (2 * step)
        assert np.max(np.abs(J[:, j] - fd)) < 1e-5 * np.max(np.abs(fd)), j


def test_shooting_and_collocation_reach_the_same_optimum():
    """Both methods minimise the same discretised cost: same constants on the same noisy log."""
    log = single_spring_log(SPRING, NOISE, seed=4)
    names = ["convection_coefficient", "transformation_strain"]
    start = off_by_30_percent(SPRING, names)
    ours = fit([log], "single_spring", start, names, settings=FitSettings(fit_initial_state=False, method="shooting",
                                                                           noise=NOISE))
    other = fit([log], "single_spring", start, names, settings=FitSettings(fit_initial_state=False, noise=NOISE))
    for name in names:
        assert abs(ours.values[name] - other.values[name]) < 1e-3 * ours.stderr[name], name
        assert ours.stderr[name] == pytest.approx(other.stderr[name], rel=1e-3)
    assert ours.cost == pytest.approx(other.cost, rel=1e-6)


def test_opposing_fit_model_against_cvodes():
    errors = simulated.discretisation_error(simulated.opposing_log(OPPOSING), "opposing", OPPOSING)
    # measured: resistances 3.8e-5 and 3.6e-5, force 4.2e-5, displacement 2.2e-5 of their ranges
    for channel, tolerance in {"resistance_ohm_1": 5.7e-5, "resistance_ohm_2": 5.4e-5, "force_N_2": 6.3e-5,
                               "displacement_m": 3.3e-5}.items():
        assert errors[channel] < tolerance, (channel, errors)


def test_opposing_pair_noise_free_recovery_from_30_percent_off():
    start = off_by_30_percent(OPPOSING, CONSTANTS)
    result = fit([simulated.opposing_log(OPPOSING)], "opposing", start, CONSTANTS, settings=SHOOTING)
    # measured: -2.1e-5, 6e-7, -1.5e-6, 4e-7, 4.7e-5 relative
    for name, tolerance in zip(CONSTANTS, (3.1e-5, 1e-6, 2.3e-6, 1e-6, 7e-5)):
        assert result.values[name] == pytest.approx(OPPOSING[name], rel=tolerance), name
    assert result.verdict.grade == "good", result.verdict.describe()


def test_opposing_pair_noisy_recovery_within_three_standard_errors():
    # seeds 0, 1, 2 put the constants at most 2.5 standard errors from the truth
    start = off_by_30_percent(OPPOSING, CONSTANTS, first=0.7)
    settings = FitSettings(fit_initial_state=False, method="shooting", noise=OPPOSING_NOISE)
    result = fit([simulated.opposing_log(OPPOSING, OPPOSING_NOISE, seed=0)], "opposing", start, CONSTANTS,
                 settings=settings)
    for name in CONSTANTS:  # measured: 2.5, -0.1, -0.7, -0.3, -1.4 standard errors
        assert abs(result.values[name] - OPPOSING[name]) < 3 * result.stderr[name], name
    assert set(result.rms["opposing_cvodes"]) == set(OPPOSING_NOISE)
    for channel, sigma in OPPOSING_NOISE.items():  # residuals at the noise level (measured 0.96-1.02 of it)
        assert result.rms["opposing_cvodes"][channel] == pytest.approx(sigma, rel=0.1), channel


def test_single_spring_noisy_recovery_within_three_standard_errors():
    # (collocation on this log, from 10 % off: Ipopt stops "Solve_Succeeded" after 533 iterations with
    # the convection at its bound and flat outputs, a poor verdict; shooting lands on the truth)
    start = off_by_30_percent(SPRING, CONSTANTS, first=0.7)
    result = fit([simulated.single_spring_log(SPRING, NOISE, seed=4)], "single_spring", start, CONSTANTS,
                 settings=FitSettings(fit_initial_state=False, method="shooting", noise=NOISE))
    for name in CONSTANTS:  # measured: -0.6, -0.9, 0.1, 0.5, 1.8 standard errors
        assert abs(result.values[name] - SPRING[name]) < 3 * result.stderr[name], name
    assert result.verdict.grade == "good", result.verdict.describe()


def test_transformation_line_recovered_with_the_others_from_30_percent_off():
    """sigma_AL and its slope with five more constants; the single-stress log cannot tell them apart well."""
    names = CONSTANTS + ["transformation_stress_low", "stress_temperature_slope"]
    result = fit([simulated.single_spring_log(SPRING)], "single_spring", off_by_30_percent(SPRING, names), names,
                 settings=SHOOTING)
    # measured: 3.3e-3, -2e-6, 5.3e-5, 1.0e-5, 2.2e-4, 2.0e-3, 3.3e-3 relative: the discretisation
    # error moves the fit along the poorly determined combination of h, sigma_AL and the slope
    for name, tolerance in zip(names, (5e-3, 3e-6, 8e-5, 1.5e-5, 3.3e-4, 3e-3, 5e-3)):
        assert result.values[name] == pytest.approx(SPRING[name], rel=tolerance), name
    assert any("'transformation_stress_low' and 'stress_temperature_slope' are strongly correlated" in w
               for w in result.warnings)
    assert result.verdict.grade == "questionable"  # and the verdict says so
    assert {"transformation_stress_low, stress_temperature_slope", "convection_coefficient, stress_temperature_slope"} <= {
        r.subject for r in result.verdict.reasons if r.criterion == "correlation"}


def test_failed_steps_raise_an_error_naming_log_and_time(monkeypatch):
    monkeypatch.setattr(step, "NEWTON_MAX_ITER", 0)
    with pytest.raises(FitError, match=r"single_spring_synthetic.csv.*t = 0 s"):
        fit([single_spring_log(SPRING, duration_s=1.0)], "single_spring", SPRING, ["convection_coefficient"],
            settings=SHOOTING)


def test_step_kernel_rejects_non_finite_guesses():
    from sma_opt.statespace.locked import SingleSpringModel
    from sma_opt.statespace.radau import RadauProblem

    import casadi as ca

    model = SingleSpringModel(SPRING, None, {"stress_Pa": 150e6, "initial_state": [1.0, 0.0, 295.0]})
    kernel = step.StepKernel(RadauProblem(model, ca.SX.sym("theta", 0), 3))
    p = np.array([1.0, 0.0, 295.0, 0.0, 0.0, 0.1])
    z, _ = kernel.solve([np.tile([1.0, 0.0, 295.0], 3)], p)
    assert z[-1] == pytest.approx(295.0, abs=1e-9)  # no power, room temperature: stays put
    with pytest.raises(StepFailure, match="non-finite"):
        kernel.solve([np.full(9, np.nan)], p)


def test_unknown_method_is_rejected():
    with pytest.raises(FitError, match="method must be one of collocation, shooting"):
        FitSettings(method="simplex")


def test_fitted_initial_state_stays_physical_and_recovers():
    """With the initial state free (default) the fractions are bounded to [0, 1]; the truth is found."""
    start = off_by_30_percent(SPRING, CONSTANTS)
    result = fit([simulated.single_spring_log(SPRING)], "single_spring", start, CONSTANTS,
                 settings=FitSettings(method="shooting"))
    # measured: 1.9e-5, -6.9e-6, 8.6e-7, -1.3e-6, -6.0e-6 relative
    for name, tolerance in zip(CONSTANTS, (2.8e-5, 1e-5, 1.3e-6, 2e-6, 9e-6)):
        assert result.values[name] == pytest.approx(SPRING[name], rel=tolerance), name
    assert not any("not physical" in w for w in result.warnings)
