"""Single-shooting fits (sma_opt.identify.shooting): exact Jacobian, same optimum as collocation, recovery."""

from __future__ import annotations

import numpy as np
import pytest

import sma_opt.statespace.step as step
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


def test_opposing_pair_noise_free_recovery_from_30_percent_off():
    start = off_by_30_percent(OPPOSING, CONSTANTS)
    result = fit([opposing_log(OPPOSING)], "opposing", start, CONSTANTS, settings=SHOOTING)
    for name in CONSTANTS:
        assert result.values[name] == pytest.approx(OPPOSING[name], rel=1e-4), name


def test_opposing_pair_noisy_recovery_within_three_standard_errors():
    # seeds 0, 1, 2 put the constants at most 2.5 standard errors from the truth
    start = off_by_30_percent(OPPOSING, CONSTANTS, first=0.7)
    settings = FitSettings(fit_initial_state=False, method="shooting", noise=OPPOSING_NOISE)
    result = fit([opposing_log(OPPOSING, OPPOSING_NOISE, seed=0)], "opposing", start, CONSTANTS, settings=settings)
    for name in CONSTANTS:
        assert abs(result.values[name] - OPPOSING[name]) < 3 * result.stderr[name], name
    assert set(result.rms["opposing_synthetic"]) == set(OPPOSING_NOISE)
    for channel, sigma in OPPOSING_NOISE.items():  # residuals at the noise level
        assert result.rms["opposing_synthetic"][channel] == pytest.approx(sigma, rel=0.25), channel


def test_transformation_line_recovered_with_the_others_from_30_percent_off():
    """sigma_AL and its slope with five more constants; the single-stress log cannot tell them apart well."""
    names = CONSTANTS + ["transformation_stress_low", "stress_temperature_slope"]
    result = fit([single_spring_log(SPRING)], "single_spring", off_by_30_percent(SPRING, names), names, settings=SHOOTING)
    for name in names:
        assert result.values[name] == pytest.approx(SPRING[name], rel=1e-4), name
    assert any("'transformation_stress_low' and 'stress_temperature_slope' are strongly correlated" in w
               for w in result.warnings)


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
    result = fit([single_spring_log(SPRING)], "single_spring", start, CONSTANTS, settings=FitSettings(method="shooting"))
    for name in CONSTANTS:
        assert result.values[name] == pytest.approx(SPRING[name], rel=1e-4), name
    assert not any("not physical" in w for w in result.warnings)
