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


def start_state_function(model: SubPopulationModel, log: LoggedTest, own: ca.SX) -> ca.Function:
    """A sub-population's first state ``[x+, x-]`` as a function of its own constants ``own`` (those ``model``'s view
    maps to ``own``): the sidecar's ``initial_state`` if it has one, else all M+ as the first strain says under the
    current eps_T and moduli, so the start follows the fit and the cost does not depend on where the fit started."""
    if "initial_state" in model.metadata:
        return ca.Function("grain_start", [own], [ca.DM(model.initial_guess(log)[:2])])
    return ca.Function("grain_start", [own], [ca.vertcat(model.martensite_fraction_at_start(log), 0.0)])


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
        residuals, jacobians, self.sizes = [], [], []
        for log in self.logs:
            if not log.has("temperature_K") or not log.has("strain"):
                raise FitError(f"{log.path}: the constant_stress model needs the columns temperature_K and strain")
            if log.time.size < 2:
                raise FitError(f"{log.path}: a log needs at least two samples to fit")
            model = SubPopulationModel(view, settings.smoothing, dict(log.metadata))
            problem = RadauProblem(model, own, settings.degree)
            steps = _LogSteps(problem, model, log, own, f"{len(residuals)}")
            strain, strain_jacobian = 0, 0
            for weight, offset in zip(weights, offsets):
                constants_k = ca.vertcat(sigma_low + offset, *shared)
                states, sensitivities = steps.states(constants_k, with_sensitivities=bool(names))
                strain = strain + weight * steps.strain(states, constants_k)
                if names:  # d strain / d q = (d strain / d c_k) (d c_k / d q): the chain through the sub-population
                    strain_jacobian = strain_jacobian + weight * ca.mtimes(
                        steps.strain_by_constants(states, sensitivities, constants_k), ca.jacobian(constants_k, q))
            residuals.append(((strain - log["strain"][None, :]) / self.noise).T)
            if names:
                jacobians.append(strain_jacobian / self.noise)
            self.sizes.append(log.time.size)
        r = ca.vertcat(*residuals)
        self._residuals = ca.Function("grain_residuals", [q], [r])
        self._jacobian = ca.Function("grain_jacobian", [q], [ca.vertcat(*jacobians)]) if names else None
        self._q, self._r, self._ad_jacobian = q, r, None  # the AD check is built when first asked for

    def residuals(self, q: np.ndarray) -> np.ndarray:
        """Weighted residuals at ``q``; NaN where a step's Newton solve fails."""
        try:
            return np.array(self._residuals(q)).ravel()
        except RuntimeError:
            return np.full(sum(self.sizes), np.nan)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Exact ``d residuals / d q`` by forward sensitivities of the steps (only asked for where the residuals
        converged)."""
        return np.array(self._jacobian(q))

    def ad_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The same by CasADi's automatic differentiation through the Newton solves (several times slower; the
        check of :meth:`jacobian`)."""
        if self._ad_jacobian is None:
            self._ad_jacobian = ca.Function("grain_ad_jacobian", [self._q], [ca.jacobian(self._r, self._q)])
        return np.array(self._ad_jacobian(q))


class _LogSteps:
    """One log's Radau IIA steps of a sub-population, with forward sensitivities to its own constants.

    The state after a step solves the collocation equations ``g(z, p) = 0`` (Newton, CasADi's rootfinder); by the
    implicit-function theorem ``dz/dp = -g_z^-1 g_p``, so the sensitivities ``X = dx/dc`` step as
    ``X' = (dx'/dx) X + dx'/dc`` with both blocks from one small compiled function at the converged stages:
    one Newton solve and one compiled evaluation per step instead of differentiating through the solver.
    """

    def __init__(self, problem: RadauProblem, model: SubPopulationModel, log: LoggedTest, own: ca.SX, tag: str):
        ns, d, n, m = problem.ns, problem.degree, log.time.size, own.numel()
        self.ns, self.m, self.n = ns, m, n
        equations = problem.step_equations()
        solver = ca.rootfinder(f"grain_step_{tag}", "newton", equations,
                               {"abstol": STEP_TOLERANCE, "max_iter": 60, "error_on_fail": True})
        z, p = ca.SX.sym("z", ns * d), ca.SX.sym("p", equations.size1_in(1))
        g = equations(z, p)
        sensitivity = -ca.solve(ca.jacobian(g, z), ca.jacobian(g, p))[ns * (d - 1):, :]
        start_x, start_c = 0, ns + 3  # p = [x (ns), T0, T1, h, constants (m)]
        blocks = ca.Function(f"grain_step_sensitivity_{tag}", [z, p],
                             [sensitivity[:, start_x:start_x + ns], sensitivity[:, start_c:start_c + m]])
        x, interval, c = ca.MX.sym("x", ns), ca.MX.sym("interval", 3), ca.MX.sym("c", m)
        sens = ca.MX.sym("X", ns * m)
        p_mx = ca.vertcat(x, interval, c)
        stages = solver(ca.repmat(x, d, 1), p_mx)
        end = stages[ns * (d - 1):]
        self._stepper = ca.Function("grain_step", [x, interval, c], [end]).mapaccum("grain_steps", n - 1)
        by_state, by_constants = blocks(stages, p_mx)
        next_sens = ca.mtimes(by_state, ca.reshape(sens, ns, m)) + by_constants
        augmented = ca.Function("grain_step_with_sensitivities", [ca.vertcat(x, sens), interval, c],
                                [ca.vertcat(end, ca.vec(next_sens))])
        self._sens_stepper = augmented.mapaccum("grain_steps_with_sensitivities", n - 1)
        temperature = log["temperature_K"]
        self._temperature = temperature[None, :]
        self._intervals = np.vstack([temperature[:-1], temperature[1:], np.diff(log.time)])
        self._output = problem.output.map(n)
        start = start_state_function(model, log, own)
        self._start = start
        self._start_jacobian = ca.Function("grain_start_jacobian", [own], [ca.jacobian(start(own), own)])
        xs, us, xsens = ca.SX.sym("xs", ns), ca.SX.sym("us", 1), ca.SX.sym("xsens", ns * m)
        strain = problem.output(xs, us, own)
        total = ca.mtimes(ca.jacobian(strain, xs), ca.reshape(xsens, ns, m)) + ca.jacobian(strain, own)
        self._strain_by_constants = ca.Function("grain_strain_by_constants", [xs, us, own, xsens], [total.T]).map(n)

    def states(self, c: ca.MX, with_sensitivities: bool) -> tuple[ca.MX, ca.MX | None]:
        """States ``(ns, n)`` at the samples and, if asked, the sensitivities ``dx/dc`` (``(ns m, n)``, column-major)."""
        x0 = self._start(c)
        repeated = ca.repmat(c, 1, self.n - 1)
        if not with_sensitivities:
            return ca.horzcat(x0, self._stepper(x0, self._intervals, repeated)), None
        sens0 = ca.vec(self._start_jacobian(c))
        both = ca.horzcat(ca.vertcat(x0, sens0), self._sens_stepper(ca.vertcat(x0, sens0), self._intervals, repeated))
        return both[:self.ns, :], both[self.ns:, :]

    def strain(self, states: ca.MX, c: ca.MX) -> ca.MX:
        """The sub-population's strain at the samples (a row)."""
        return self._output(states, self._temperature, ca.repmat(c, 1, self.n))

    def strain_by_constants(self, states: ca.MX, sensitivities: ca.MX, c: ca.MX) -> ca.MX:
        """``d strain / d c`` at the samples, ``(n, m)``: the output's partials through the state sensitivities."""
        return self._strain_by_constants(states, self._temperature, ca.repmat(c, 1, self.n), sensitivities).T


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
