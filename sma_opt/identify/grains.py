"""Fits of a polycrystalline wire at a prescribed temperature: each sub-population stepped on its own.

Under a constant stress with the temperature as the input (the ``constant_stress`` model), the
sub-populations of a polycrystal (:mod:`sma_opt.model.polycrystal`) do not interact: each is a
single crystal whose transformation-stress line is shifted by its offset ``d_k``, and the
measured strain is their weighted mean. So the ``2 n``-state problem splits into ``n``
two-state problems that share every constant but one. Each is stepped through the same Radau
IIA interval equations as every other fit (the single crystal's ``constant_stress`` model,
:class:`sma_opt.statespace.radau.RadauProblem`), solved per interval by CasADi's Newton rootfinder
inside a ``mapaccum`` over the samples; the Jacobian of the residuals comes by automatic
differentiation through the rootfinder (implicit-function theorem). Coupling all ``2 n``
states in one dense step, as the general shooting kernel does, would cost ``n^3`` per Newton
iteration and a compile measured in minutes at ``n = 32``.

A step whose Newton solve does not converge raises inside CasADi; at a trial point the residuals
are then NaN, which makes the trust-region solver shrink its step (as the shooting fit does).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from sma_opt.identify.logs import LoggedTest
from sma_opt.identify.result import FitError, assemble_result, scaled_bounds, standard_errors
from sma_opt.identify.verdict import attach_verdict
from sma_opt.model.wire import WireModel
from sma_opt.model.polycrystal import DISTRIBUTION_KEYS, POLYCRYSTAL_KEYS, is_polycrystal, polycrystal_value, quadrature_nodes, stress_offsets
from sma_opt.parameters import ParameterSet, ParameterView
from sma_opt.statespace.locked import ConstantStressModel
from sma_opt.statespace.radau import RadauProblem

#: Newton tolerance of each interval's collocation equations (fractions, dimensionless).
STEP_TOLERANCE = 1e-12


class SubPopulationModel(ConstantStressModel):
    """One sub-population of a polycrystal under constant stress: the single crystal, whatever the set says."""

    name = "constant_stress_sub_population"

    def wire(self) -> WireModel:
        return WireModel(self.params, self.smoothing)


def separable(system: str, params) -> bool:
    """Whether a fit of ``system`` with ``params`` splits into independent sub-populations."""
    return system == "constant_stress" and is_polycrystal(params)


class GrainProblem:
    """Weighted strain residuals of constant-stress logs of a polycrystal, as functions of the scaled constants.

    ``q`` holds the fitted constants divided by their scales (``scales``); :meth:`residuals`
    and :meth:`jacobian` evaluate ``(model - measured) / noise`` (log by log, sample by sample)
    and its exact derivative. ``names`` may be empty (a prediction).
    """

    def __init__(self, logs: list[LoggedTest], start: ParameterSet, names: list[str], scales: np.ndarray, settings):

        if "grain_count" in names:
            raise FitError("grain_count fixes the model's size and cannot be fitted; set it in the start values")
        self.logs, self.names = list(logs), list(names)
        q = ca.MX.sym("q", len(names))
        value = {name: q[i] * float(scales[i]) for i, name in enumerate(names)}

        def current(key):
            if key in value:
                return value[key]
            return polycrystal_value(start, key) if key in POLYCRYSTAL_KEYS else start[key]

        count = int(current("grain_count"))
        nodes, weights = quadrature_nodes(count)
        offsets = stress_offsets(nodes, *(current(k) for k in DISTRIBUTION_KEYS))
        # one sub-population's own constants: its transformation stress, then the fitted crystal constants
        crystal = [n for n in names if n not in DISTRIBUTION_KEYS and n != "transformation_stress_low"]
        own = ca.SX.sym("own", 1 + len(crystal))
        view = ParameterView(start, {"transformation_stress_low": own[0], **{n: own[1 + i] for i, n in enumerate(crystal)}})
        shared = [current(n) for n in crystal]
        sigma_low = current("transformation_stress_low")
        self.noise = float(settings.noise.get("strain", 1.0))
        residuals, self.sizes = [], []
        for log in self.logs:
            if not log.has("temperature_K") or not log.has("strain"):
                raise FitError(f"{log.path}: the constant_stress model needs the columns temperature_K and strain")
            if log.time.size < 2:
                raise FitError(f"{log.path}: a log needs at least two samples to fit")
            model = SubPopulationModel(view, settings.smoothing, dict(log.metadata))
            problem = RadauProblem(model, own, settings.degree)
            solver = ca.rootfinder(f"grain_step_{len(residuals)}", "newton", problem.step_equations(),
                                   {"abstol": STEP_TOLERANCE, "max_iter": 60, "error_on_fail": True})
            ns, d, n = problem.ns, problem.degree, log.time.size
            x, interval, constants = ca.MX.sym("x", ns), ca.MX.sym("interval", 3), ca.MX.sym("c", own.numel())
            stages = solver(ca.repmat(x, d, 1), ca.vertcat(x, interval, constants))
            step = ca.Function("grain_step", [x, interval, constants], [stages[ns * (d - 1):]])
            stepper = step.mapaccum("grain_steps", n - 1)
            temperature = log["temperature_K"]
            intervals = np.vstack([temperature[:-1], temperature[1:], np.diff(log.time)])
            x0 = model.initial_guess(log)
            output = problem.output.map(n)
            strain = 0
            for weight, offset in zip(weights, offsets):
                constants_k = ca.vertcat(sigma_low + offset, *shared)
                states = ca.horzcat(ca.DM(x0), stepper(x0, intervals, ca.repmat(constants_k, 1, n - 1)))
                strain = strain + weight * output(states, temperature[None, :], ca.repmat(constants_k, 1, n))
            residuals.append(((strain - log["strain"][None, :]) / self.noise).T)
            self.sizes.append(n)
        r = ca.vertcat(*residuals)
        self._residuals = ca.Function("grain_residuals", [q], [r])
        self._jacobian = ca.Function("grain_jacobian", [q], [ca.jacobian(r, q)]) if names else None

    def residuals(self, q: np.ndarray) -> np.ndarray:
        """Weighted residuals at ``q``; NaN where a step's Newton solve fails."""
        try:
            return np.array(self._residuals(q)).ravel()
        except RuntimeError:
            return np.full(sum(self.sizes), np.nan)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Exact ``d residuals / d q`` (only asked for where the residuals converged)."""
        return np.array(self._jacobian(q))


def _blocks(problem: GrainProblem, residual: np.ndarray) -> list[dict]:
    """The bookkeeping assemble_result needs, one dict per log."""
    return [{"log": log, "channels": ["strain"], "missing": [], "n": log.time.size, "measured": log["strain"][None, :],
             "sigma": np.array([[problem.noise]])} for log in problem.logs]


def fit_grains(logs: list[LoggedTest], start: ParameterSet, names: list[str],
               bounds: dict[str, tuple[float, float]] | None, settings, original_start: ParameterSet | None = None):
    """Fit the constants ``names`` of a polycrystal to constant-stress logs (see the module docstring).

    Returns a :class:`~sma_opt.identify.fit.FitResult`; scipy's trust-region reflective least
    squares takes the steps with the exact Jacobian.
    """
    from scipy.optimize import least_squares


    if not logs:
        raise FitError("fit needs at least one log")
    scales, lower, upper = scaled_bounds(start, names, bounds)
    problem = GrainProblem(logs, start, names, scales, settings)
    q0 = np.ones(len(names))
    q0 = np.where(np.array([start[n] for n in names]) < 0, -1.0, q0)
    if not np.all(np.isfinite(problem.residuals(q0))):
        raise FitError("simulating the logs with the start values failed (a Newton step did not converge)")
    bar = None
    if settings.progress:
        from tqdm import tqdm

        bar = tqdm(desc="fit (polycrystal evaluations)", unit="eval")

    def residuals(q: np.ndarray) -> np.ndarray:
        if bar is not None:
            bar.update(1)
        return problem.residuals(q)

    begin = time.perf_counter()
    try:
        solution = least_squares(residuals, q0, jac=problem.jacobian, bounds=(lower, upper), method="trf",
                                 x_scale="jac", ftol=1e-8, xtol=1e-8, gtol=settings.tol, max_nfev=settings.max_iter)
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - begin
    if solution.status <= 0 or not np.all(np.isfinite(solution.fun)):
        raise FitError(f"the polycrystal fit did not converge: {solution.message} after {solution.nfev} evaluations")
    values = {n: float(solution.x[i] * scales[i]) for i, n in enumerate(names)}
    stderr, correlation, warnings = standard_errors(problem.jacobian(solution.x), names, scales, solution.x, lower, upper)
    result = assemble_result(_blocks(problem, solution.fun), solution.fun, logs, names, values, stderr, correlation,
                             warnings, original_start or start, solution.message, int(solution.nfev),
                             float(solution.cost), elapsed)
    return attach_verdict(result, settings.noise, lower * scales, upper * scales)


def predict_grains(log: LoggedTest, params: ParameterSet, settings) -> dict:
    """:func:`sma_opt.identify.fit.predict` for a polycrystal's constant-stress log."""
    problem = GrainProblem([log], params, [], np.zeros(0), settings)
    weighted = problem.residuals(np.zeros(0))
    if not np.all(np.isfinite(weighted)):
        raise FitError(f"{log.path}: simulating the log failed (a Newton step did not converge)")
    model_strain = log["strain"] + weighted * problem.noise
    rms = float(np.sqrt(np.mean((model_strain - log["strain"]) ** 2)))
    return {"rms": {log.name: {"strain": rms}},
            "signals": {"time_s": log.time, "measured_strain": log["strain"], "predicted_strain": model_strain},
            "states": None}
