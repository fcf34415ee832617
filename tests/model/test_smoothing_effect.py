"""The rate ceiling removes the stiffness but not the physics (cf. reports/model/smoothing.md)."""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from sma_opt.model.rates import RateSmoothing
from sma_opt.model.wire import WireModel
from sma_opt.parameters import load_parameters

STRESS = 150e6  # Pa, hanging-mass wire
FREQUENCY = 0.1  # Hz


def _cycle(wire: WireModel):
    """One 0.1 Hz triangle-power cycle (0 to 8 mW/mm) at constant stress; strain and max |eig(J)|."""
    state, inputs = ca.SX.sym("s", 3), ca.SX.sym("u", 2)
    rhs = wire.rhs_stress_function
    jac = ca.Function("wire_jac", [state, inputs], [ca.jacobian(rhs(state, inputs), state)])
    peak = 8.0 * wire.params["wire_length"]

    def drive(t):
        phase = (t * FREQUENCY) % 1.0
        return [STRESS, peak * (2 * phase if phase < 0.5 else 2 - 2 * phase)]

    sol = solve_ivp(lambda t, y: np.array(rhs(y, drive(t))).ravel(), (0, 1 / FREQUENCY),
                    [1.0, 0.0, wire.params["ambient_temperature"]], method="Radau", dense_output=True,
                    jac=lambda t, y: np.array(jac(y, drive(t))), rtol=1e-7, atol=1e-9, max_step=0.1)
    assert sol.success
    times = np.linspace(0, 1 / FREQUENCY, 1001)
    states = sol.sol(times)
    strain = np.array(wire.outputs_function.map(times.size)(states, np.full(times.size, STRESS)))[0]
    eig = max(np.max(np.abs(np.linalg.eigvals(np.array(jac(states[:, i], drive(t)))))) for i, t in enumerate(times[::5]))
    return strain, eig


def test_smoothing_keeps_the_stroke_and_removes_stiffness():
    params = load_parameters("furst2012_single_spring")
    smoothing = RateSmoothing()
    strain_exact, eig_exact = _cycle(WireModel(params))
    strain_smooth, eig_smooth = _cycle(WireModel(params, smoothing))
    stroke = strain_exact.max() - strain_exact.min()
    assert stroke > 0.02  # the wire does transform fully (eps_T = 2.4 %)
    assert np.max(np.abs(strain_exact - strain_smooth)) < 1e-4  # under 0.01 % strain anywhere
    assert eig_exact > 10 * smoothing.max_rate
    assert eig_smooth < 1.5 * smoothing.max_rate
