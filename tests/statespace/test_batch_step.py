"""The batched Radau IIA step (sma_opt.statespace.batch_step) against the single-column kernel it vectorises."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from sma_opt.identify.grains import SubPopulationModel
from sma_opt.parameters import ParameterView, load_parameters
from sma_opt.statespace.batch_step import BatchStepKernel, batch_sensitivities, integrate_batch
from sma_opt.statespace.radau import RadauProblem
from sma_opt.statespace.step import StepFailure, StepKernel, integrate

WIRE = load_parameters("furst2012_single_spring")
METADATA = {"stress_Pa": 150e6}


def _problem(degree: int = 3):
    own = ca.SX.sym("own", 2)  # the sub-population's sigma_AL and eps_T
    view = ParameterView(WIRE, {"transformation_stress_low": own[0], "transformation_strain": own[1]})
    return RadauProblem(SubPopulationModel(view, None, METADATA), own, degree)


def _cycle(n: int = 60):
    """A heating and cooling ramp through both transformations (K), 2 s samples."""
    times = 2.0 * np.arange(n)
    temperature = 300.0 + 70.0 * np.sin(np.pi * np.arange(n) / (n - 1))
    return times, temperature[None, :]


def test_every_column_equals_the_single_kernel_with_its_sensitivities():
    problem = _problem()
    times, temperature = _cycle()
    theta = np.array([[WIRE["transformation_stress_low"] + d for d in (-20e6, 0.0, 25e6)],
                      [WIRE["transformation_strain"] * f for f in (0.9, 1.0, 1.1)]])
    x0 = np.array([[1.0 - 1e-6] * 3, [0.0] * 3])
    kernel = BatchStepKernel(problem, 3, compile=False)
    trajectory = integrate_batch(kernel, temperature, times, theta, x0)
    dstates = batch_sensitivities(kernel, trajectory)
    single = StepKernel(problem, compile=False)
    for b in range(3):
        states, _, sens = integrate(single, temperature, times, theta[:, b], x0[:, b], sensitivities=True)
        assert np.ptp(states[0]) > 0.5  # the column transforms: the comparison covers the fronts
        np.testing.assert_allclose(trajectory.states[:, :, b], states.T, rtol=0, atol=1e-9)
        scale = np.max(np.abs(sens), axis=(0, 1))
        np.testing.assert_array_less(np.max(np.abs(dstates[:, b] - sens), axis=(0, 1)), 1e-7 * scale + 1e-300)


def test_a_column_that_cannot_converge_raises_naming_the_interval():
    problem = _problem()
    times, temperature = _cycle(5)
    kernel = BatchStepKernel(problem, 2, compile=False)
    theta = np.array([[WIRE["transformation_stress_low"]] * 2, [WIRE["transformation_strain"]] * 2])
    x0 = np.array([[1.0 - 1e-6, np.nan], [0.0, 0.0]])
    with pytest.raises(StepFailure, match=r"from t = 0 s.*column\(s\) \[1\]"):
        integrate_batch(kernel, temperature, times, theta, x0)


@pytest.mark.parametrize("batch", [0, -3])
def test_batch_must_be_positive(batch):
    with pytest.raises(ValueError, match="batch must be at least 1"):
        BatchStepKernel(_problem(), batch, compile=False)


def test_shapes_are_checked():
    kernel = BatchStepKernel(_problem(), 2, compile=False)
    times, temperature = _cycle(5)
    with pytest.raises(ValueError, match="theta"):
        integrate_batch(kernel, temperature, times, np.zeros((2, 3)), np.zeros((2, 2)))
