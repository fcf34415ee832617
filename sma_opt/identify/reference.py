"""Reference solutions by scipy's integrators, independent of the fits' Radau discretisation.

A fit minimises the residuals of its own discretisation (fixed Radau IIA steps between the
log's samples). Whether the fitted constants describe the data as the model's ODE does is a
separate question, answered here with scipy's adaptive Radau at tight tolerances: the report of
a fit states both RMS values, and their difference is the fit's discretisation error.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from sma_opt.identify.logs import LoggedTest
from sma_opt.model.law import wire_law
from sma_opt.model.polycrystal import is_polycrystal
from sma_opt.model.rates import RateSmoothing
from sma_opt.parameters import ParameterSet
from sma_opt.statespace.locked import ConstantStressModel


class ReferenceError(RuntimeError):
    """The reference integration failed."""


def constant_stress_strain(log: LoggedTest, params: ParameterSet, smoothing: RateSmoothing | None = RateSmoothing(),
                           rtol: float = 1e-8, atol: float = 1e-10) -> np.ndarray:
    """Strain of the ``constant_stress`` model (single crystal or polycrystal) on the log's temperature path.

    The temperature is linear between samples (as in the fit), the stress the sidecar's
    ``stress_Pa``, the strain referred to the hot austenite at that stress. Every
    sub-population starts as the fit model's initial guess (the log's first strain, all in M+)
    and, at a prescribed temperature, evolves on its own: all of them are integrated together
    by scipy's Radau with the exact (block-diagonal) Jacobian, the step limited to the sample
    spacing so that no temperature kink is stepped over, and the strains are averaged with the
    law's weights.
    """
    law = wire_law(params, smoothing)
    poly = is_polycrystal(params)
    weights = law.weights if poly else [1.0]
    sigma = float(log.metadata["stress_Pa"])
    times, path = log.time, log["temperature_K"]
    e_a = params["modulus_austenite"]
    x_plus = ConstantStressModel(params, smoothing, dict(log.metadata)).martensite_fraction_at_start(log)
    x0 = np.array([x_plus, 0.0])  # as the fit model starts
    x, temperature = ca.SX.sym("x", 2 * len(weights)), ca.SX.sym("T")
    crystal = law.crystal if poly else law  # every sub-population's strain relation is the crystal's
    pairs = [x[2 * k:2 * k + 2] for k in range(len(weights))]
    rates = ca.vertcat(*[ca.vertcat(*(law.sub_population_rates(k, xk[0], xk[1], sigma, temperature) if poly
                                      else law.phase_rates_of(xk, sigma, temperature))) for k, xk in enumerate(pairs)])
    f = ca.Function("rates", [x, temperature], [rates])
    jac = ca.Function("rates_jacobian", [x, temperature], [ca.densify(ca.jacobian(rates, x))])
    mean_strain = sum(w * (crystal.strain_of(xk, sigma) - sigma / e_a) for w, xk in zip(weights, pairs))
    strain = ca.Function("strain", [x], [mean_strain])
    # all sub-populations in one integration (block-diagonal Jacobian): one Python call per step for all of them
    solution = solve_ivp(lambda t, y: np.array(f(y, np.interp(t, times, path))).ravel(), (times[0], times[-1]),
                         np.tile(x0, len(weights)), method="Radau", t_eval=times,
                         jac=lambda t, y: np.array(jac(y, np.interp(t, times, path))),
                         rtol=rtol, atol=atol, max_step=float(np.min(np.diff(times))))
    if solution.status != 0:
        raise ReferenceError(f"{log.path}: the reference integration failed: {solution.message}")
    return np.array(strain.map(times.size)(solution.y)).ravel()
