"""Fits of a polycrystalline wire at a prescribed temperature: each sub-population stepped on its own.

Under a constant stress with the temperature as the input (the ``constant_stress`` model), the
sub-populations of a polycrystal (:mod:`sma_opt.model.polycrystal`) do not interact: each is a
single crystal whose transformation-stress line is shifted by its offset ``d_k``, and the
measured strain is their weighted mean. So the ``2 n``-state problem splits into ``n``
two-state problems that share every constant but one. Each is stepped through the same Radau
IIA interval equations as every other fit (the single crystal's ``constant_stress`` model,
:class:`sma_opt.statespace.radau.RadauProblem`); a log's ``n`` sub-populations are solved together,
interval by interval, by one compiled batch kernel (:mod:`sma_opt.statespace.batch_step`: the step
kernel's damped Newton, vectorised over the sub-populations), and the Jacobian of the residuals
comes by forward sensitivities through the converged intervals (implicit-function theorem).
Coupling all ``2 n`` states in one dense step, as the general shooting kernel does, would cost
``n^3`` per Newton iteration and a compile measured in minutes at ``n = 32``.

A step whose Newton solve does not converge raises StepFailure; at a trial point the residuals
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
from sma_opt.statespace.batch_step import BatchStepKernel, BatchTrajectory, batch_sensitivities, integrate_batch
from sma_opt.statespace.radau import RadauProblem
from sma_opt.statespace.step import NEWTON_TOLERANCE, StepFailure

#: Newton tolerance of each interval's collocation equations (fractions, dimensionless): the step kernel's. 1e-12
#: stalls at the rounding floor on the long (40 s) intervals of the Flexinol logs, where ``h f`` is large.
STEP_TOLERANCE = NEWTON_TOLERANCE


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
    and its exact derivative. ``names`` may be empty (a prediction). Each log's sub-populations are
    stepped together by one compiled :class:`~sma_opt.statespace.batch_step.BatchStepKernel`;
    :meth:`residuals` keeps the converged intervals of its last point, so :meth:`jacobian` at that
    point (where scipy asks for it) only propagates the sensitivities.
    """

    def __init__(self, logs: list[LoggedTest], start: ParameterSet, names: list[str], scales: np.ndarray, settings,
                 compile: bool = True):
        if "grain_count" in names:
            raise FitError("grain_count fixes the model's size and cannot be fitted; set it in the start values")
        self.logs, self.names = list(logs), list(names)
        q = ca.SX.sym("q", len(names))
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
        constants = ca.horzcat(*[ca.vertcat(current("transformation_stress_low") + d, *shared) for d in offsets])
        # q -> every sub-population's constants (m, count) and their derivative (m count, nq), column-major
        self._constants = ca.Function("grain_constants", [q], [ca.densify(constants),
                                                                ca.densify(ca.jacobian(ca.vec(constants), q))])
        self.count, self.m, self.weights = count, own.numel(), np.asarray(weights, float)
        self.noise = float(settings.noise.get("strain", 1.0))
        self._logs, self.sizes = [], []
        for log in self.logs:
            if not log.has("temperature_K") or not log.has("strain"):
                raise FitError(f"{log.path}: the constant_stress model needs the columns temperature_K and strain")
            if log.time.size < 2:
                raise FitError(f"{log.path}: a log needs at least two samples to fit")
            model = SubPopulationModel(view, settings.smoothing, dict(log.metadata))
            problem = RadauProblem(model, own, settings.degree)
            self._logs.append(_LogGrains(problem, model, log, own, count, compile))
            self.sizes.append(log.time.size)
        self._last: tuple[bytes | None, list | None, np.ndarray | None] = (None, None, None)
        #: Why the last integration failed (the interval and the sub-populations), None if it did not.
        self.last_failure: str | None = None

    def _integrate(self, q: np.ndarray) -> list | None:
        """Every log's batch trajectory at ``q`` (kept for :meth:`jacobian`); None if a step fails."""
        q = np.asarray(q, dtype=float)
        key = q.tobytes()
        if self._last[0] == key:
            return self._last[1]
        constants = np.array(self._constants(q)[0])
        self.last_failure = None
        try:
            trajectories = [steps.integrate(constants) for steps in self._logs]
        except StepFailure as failure:
            trajectories, self.last_failure = None, str(failure)
        self._last = (key, trajectories, constants)
        return trajectories

    def residuals(self, q: np.ndarray) -> np.ndarray:
        """Weighted residuals at ``q``; NaN where a step's Newton solve fails."""
        trajectories = self._integrate(q)
        if trajectories is None:
            return np.full(sum(self.sizes), np.nan)
        constants = self._last[2]
        blocks = [(steps.strain(trajectory, constants) @ self.weights - log["strain"]) / self.noise
                  for steps, trajectory, log in zip(self._logs, trajectories, self.logs)]
        return np.concatenate(blocks)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Exact ``d residuals / d q`` by forward sensitivities of the steps (only asked for where the residuals
        converged)."""
        trajectories = self._integrate(q)
        if trajectories is None:
            raise FitError("the polycrystal Jacobian was asked for where a Radau step fails")
        constants = self._last[2]
        by_q = np.array(self._constants(q)[1]).reshape(self.count, self.m, -1).transpose(1, 0, 2)  # (m, count, nq)
        blocks = []
        for steps, trajectory in zip(self._logs, trajectories):
            by_constants = steps.strain_by_constants(trajectory, constants)  # (n, count, m)
            blocks.append(np.einsum("b,nbm,mbq->nq", self.weights, by_constants, by_q) / self.noise)
        return np.vstack(blocks)


class _LogGrains:
    """One log's sub-populations stepped together, their strain and its derivative by their own constants."""

    def __init__(self, problem: RadauProblem, model: SubPopulationModel, log: LoggedTest, own: ca.SX, count: int,
                 compile: bool):
        self.kernel = BatchStepKernel(problem, count, compile=compile, tolerance=STEP_TOLERANCE)
        n, ns = log.time.size, problem.ns
        self.times, self.temperature = log.time, log["temperature_K"][None, :]
        x0 = start_state_function(model, log, own)(own)
        self._start = ca.Function("grain_start_batch", [own], [x0, ca.densify(ca.jacobian(x0, own))]).map(count)
        x, u = ca.SX.sym("x", ns), ca.SX.sym("u", 1)
        y = problem.output(x, u, own)
        output = ca.Function("grain_strain", [x, u, own], [y, ca.densify(ca.jacobian(y, x)),
                                                          ca.densify(ca.jacobian(y, own))])
        self._output = output.map(n * count)
        self.n, self.ns, self.count = n, ns, count

    def integrate(self, constants: np.ndarray) -> tuple[BatchTrajectory, np.ndarray]:
        """The batch trajectory for the sub-populations' constants ``(m, count)`` and ``d x0 / d c`` ``(count, ns,
        m)``; StepFailure if a step fails."""
        x0, start_jacobian = (np.array(v) for v in self._start(constants))
        trajectory = integrate_batch(self.kernel, self.temperature, self.times, constants, x0)
        return trajectory, start_jacobian.reshape(self.ns, self.count, -1).transpose(1, 0, 2)

    def _outputs(self, trajectory: tuple[BatchTrajectory, np.ndarray], constants: np.ndarray) -> list[np.ndarray]:
        n, count = self.n, self.count
        states = trajectory[0].states.transpose(1, 0, 2).reshape(self.ns, n * count)  # column n_i count + b
        temperature = np.repeat(self.temperature, count, axis=1)
        return [np.array(v) for v in self._output(states, temperature, np.tile(constants, (1, n)))]

    def strain(self, trajectory: tuple[BatchTrajectory, np.ndarray], constants: np.ndarray) -> np.ndarray:
        """Each sub-population's strain at the samples, ``(n, count)``."""
        return self._outputs(trajectory, constants)[0].reshape(self.n, self.count)

    def strain_by_constants(self, trajectory: tuple[BatchTrajectory, np.ndarray], constants: np.ndarray) -> np.ndarray:
        """``d strain / d c`` of each sub-population at the samples, ``(n, count, m)``: the output's partials through
        the state sensitivities (the start state's dependence on ``c`` included)."""
        n, count, ns = self.n, self.count, self.ns
        _, by_x, by_c = self._outputs(trajectory, constants)
        m = by_c.shape[1] // (n * count)
        dstates = batch_sensitivities(self.kernel, trajectory[0])  # (n, count, ns, m + ns)
        start = trajectory[1]  # (count, ns, m)
        dx_dc = dstates[..., :m] + dstates[..., m:] @ start[None]
        by_x = by_x.reshape(n, count, ns)
        by_c = by_c.reshape(n, count, m)
        return np.einsum("nbs,nbsm->nbm", by_x, dx_dc) + by_c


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
        raise FitError(f"simulating the logs with the start values failed: {problem.last_failure}")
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
        raise FitError(f"{log.path}: simulating the log failed: {problem.last_failure}")
    model_strain = log["strain"] + weighted * problem.noise
    rms = float(np.sqrt(np.mean((model_strain - log["strain"]) ** 2)))
    return {"rms": {log.name: {"strain": rms}},
            "signals": {"time_s": log.time, "measured_strain": log["strain"], "predicted_strain": model_strain},
            "states": None}
