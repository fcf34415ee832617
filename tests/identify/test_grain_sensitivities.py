"""The polycrystal fit's Jacobian by forward step sensitivities (sma_opt.identify.grains) against finite differences.

The fit's Jacobian propagates dx/dc through each Radau step by the implicit-function theorem; central differences
of the residuals (every step re-solved by Newton to 1e-12) are the independent check.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sma_opt.identify.fit import FitSettings
from sma_opt.identify.grains import GrainProblem
from sma_opt.identify.logs import LoggedTest, read_flexinol_constant_stress
from sma_opt.identify.result import scaled_bounds
from sma_opt.data import FLEXINOL_CONSTANT_STRESS
from sma_opt.parameters import load_parameters

ROOT = Path(__file__).resolve().parents[2]
DATA = FLEXINOL_CONSTANT_STRESS
FITTED = ROOT / "reports" / "identify" / "flexinol" / "flexinol_polycrystal.json"
NAMES = ["transformation_stress_low", "stress_temperature_slope", "hysteresis_width", "transformation_strain",
         "transformation_stress_spread", "transformation_stress_skew", "transformation_stress_tail"]



def central_differences(problem, q, step=1e-6):
    """d residuals / d q by central differences of step ``step`` in the scaled constants (truncation ~step^2; smaller
    steps meet the Newton tolerance's noise)."""
    columns = []
    for i in range(q.size):
        e = np.zeros(q.size)
        e[i] = step
        columns.append((problem.residuals(q + e) - problem.residuals(q - e)) / (2 * step))
    return np.column_stack(columns)


def _problem(logs, names=NAMES):
    start = load_parameters(FITTED).with_values(source="sensitivity test", grain_count=4)
    scales, _, _ = scaled_bounds(start, names, None)
    return GrainProblem(logs, start, names, scales, FitSettings())


@pytest.fixture(scope="module")
def logs():
    return [read_flexinol_constant_stress(DATA / f"filtered_data_{s}MPa.txt").every(8) for s in (50, 150)]


def test_step_sensitivities_equal_finite_differences(logs):
    problem = _problem(logs)
    q = np.linspace(0.98, 1.02, len(NAMES))  # off the fitted point, every constant moved
    assert np.all(np.isfinite(problem.residuals(q)))
    ours = problem.jacobian(q)
    fd = central_differences(problem, q)
    assert ours.shape == (sum(log.time.size for log in logs), len(NAMES))
    # every column matters (each constant moves the strain) and agrees to the differences' error: measured 1e-8 of
    # the column at the Flexinol bench's size
    scale = np.max(np.abs(fd), axis=0)
    assert np.all(scale > 0)
    np.testing.assert_array_less(np.max(np.abs(ours - fd), axis=0) / scale, 1e-6)
    # the Jacobian asked for at the residuals' point reuses its intervals; asked for elsewhere it integrates anew
    other = problem.jacobian(np.ones(len(NAMES)))
    np.testing.assert_allclose(problem.jacobian(q), ours, rtol=1e-12, atol=0)
    assert np.max(np.abs(other - ours)) > 1e-3 * np.max(np.abs(ours))


def test_the_start_state_follows_eps_T_and_its_sensitivity_is_kept():
    """A log whose first strain is below the fully transformed strain starts at x+ < 1 set by the current eps_T:
    the first sample's residual moves with eps_T, and the step sensitivities carry that start's derivative."""
    raw = read_flexinol_constant_stress(DATA / "filtered_data_100MPa.txt").every(8)
    low = LoggedTest(raw.path, {**raw.columns, "strain": raw["strain"] * 0.8}, dict(raw.metadata))
    problem = _problem([low], ["transformation_strain"])
    # a single, weakly nonlinear constant: a larger step keeps the Newton tolerance's noise out of the differences
    ours, fd = problem.jacobian(np.ones(1)), central_differences(problem, np.ones(1), step=1e-4)
    assert abs(fd[0, 0]) > 0  # the first sample moves with eps_T through the start state alone
    np.testing.assert_allclose(ours, fd, rtol=1e-6, atol=1e-8 * np.max(np.abs(fd)))
    # the cost does not depend on the start values: the same constants from another start give the same residuals
    start = load_parameters(FITTED).with_values(source="a", grain_count=4)
    other = start.with_values(source="b", transformation_strain=1.2 * start["transformation_strain"])
    same = [GrainProblem([low], s, ["transformation_strain"], np.array([s["transformation_strain"]]), FitSettings())
            for s in (start, other)]
    r0 = same[0].residuals(np.ones(1))
    r1 = same[1].residuals(np.array([start["transformation_strain"] / other["transformation_strain"]]))
    np.testing.assert_allclose(r0, r1, rtol=1e-9, atol=1e-9)
