"""The shared discretisation layer: one Radau IIA step for prediction, shooting, observer and MPC."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from sma_opt.identify.fit import FORWARD_TOLERANCE, FitSettings, predict
from sma_opt.identify.shooting import ShootingProblem
from sma_opt.identify.synthetic import single_spring_log
from sma_opt.parameters import load_parameters
from sma_opt.statespace.locked import SingleSpringModel
from sma_opt.statespace.radau import RadauProblem, radau_coefficients
from sma_opt.statespace.step import StepKernel, held_rollout, integrate

SPRING = load_parameters("furst2012_single_spring")
LOCK = {"stress_Pa": 150e6, "initial_state": [1.0, 0.0, 295.0]}


def test_predict_and_the_shooting_integration_give_the_same_states():
    """predict steps the log through the same kernel and integrate() as the shooting fit.

    Compiled or not, at predict's Newton tolerance the states agree to 1e-10; the shooting fit's own
    kernel (compiled, symbolic constants, its looser default tolerance) agrees to that tolerance.
    """
    log = single_spring_log(SPRING, duration_s=4.0)
    settings = FitSettings()
    predicted = predict(log, "single_spring", SPRING, settings)["states"]
    assert np.ptp(predicted[2]) > 20.0  # the triangle heats the wire (K)
    model = SingleSpringModel(SPRING, settings.smoothing, dict(log.metadata))
    kernel = StepKernel(RadauProblem(model, ca.SX.sym("theta", 0), settings.degree), tolerance=FORWARD_TOLERANCE)
    states, _, _ = integrate(kernel, model.input_matrix(log), log.time, np.zeros(0), model.initial_guess(log))
    np.testing.assert_allclose(states, predicted, rtol=0, atol=1e-10)

    names = ["convection_coefficient", "transformation_strain"]
    problem = ShootingProblem([log], "single_spring", SPRING, names, None,
                              FitSettings(method="shooting", fit_initial_state=False))
    block = problem.blocks[0]
    shot, _, _ = integrate(block.kernel, block.inputs, log.time, *problem.unpack(problem.q0, 0))
    np.testing.assert_allclose(shot, predicted, rtol=0, atol=1e-7)  # seen 6e-9 K


def test_held_rollout_matches_the_kernel_where_newton_converges():
    """The symbolic rollout (fixed full Newton steps) and the damped kernel agree on a gentle plan."""
    model = SingleSpringModel(SPRING, None, LOCK)
    problem = RadauProblem(model, ca.SX.sym("theta", 0), 2)
    h, horizon, power = 0.05, 10, 0.1
    X, Z = (np.array(v) for v in held_rollout(problem, horizon, h)(np.array(LOCK["initial_state"]),
                                                                    np.full((1, horizon), power), np.zeros(0)))
    times = h * np.arange(horizon + 1)
    states, stages, _ = integrate(StepKernel(problem, compile=False), np.full((1, horizon + 1), power), times,
                                  np.zeros(0), np.array(LOCK["initial_state"]))
    assert X.shape == (3, horizon + 1) and Z.shape == (6, horizon)
    np.testing.assert_allclose(X, states, rtol=0, atol=1e-8)
    np.testing.assert_allclose(Z, stages, rtol=0, atol=1e-8)


def test_radau_coefficients_differentiate_polynomials_exactly():
    tau, c = radau_coefficients(3)
    assert tau[0] == 0.0 and tau[-1] == pytest.approx(1.0)
    values = tau ** 4  # degree 3 interpolates up to cubics exactly: check with t^3
    cubic = tau ** 3
    np.testing.assert_allclose(c.T @ cubic, 3 * tau ** 2, atol=1e-12)
    assert not np.allclose(c.T @ values, 4 * tau ** 3)
    with pytest.raises(ValueError, match="degree must lie in"):
        radau_coefficients(0)


def test_inputs_are_checked_with_the_field_named():
    model = SingleSpringModel(SPRING, None, LOCK)
    with pytest.raises(TypeError, match="theta must be a casadi.SX"):
        RadauProblem(model, np.zeros(0), 2)
    problem = RadauProblem(model, ca.SX.sym("theta", 0), 2)
    with pytest.raises(ValueError, match="tolerance must lie in"):
        StepKernel(problem, compile=False, tolerance=0.0)
    with pytest.raises(ValueError, match="horizon >= 1"):
        held_rollout(problem, 0, 0.05)
    log = single_spring_log(SPRING, duration_s=1.0)
    bare = type(log)(log.path, {"time_s": log.time}, dict(log.metadata))
    with pytest.raises(ValueError, match="needs input column"):
        model.input_matrix(bare)
