"""Single shooting on the fit's Radau IIA discretisation: exact sensitivities, scipy least_squares.

The states are not decision variables here: each log is stepped sample interval by sample
interval through the same Radau IIA collocation equations as the collocation fit
(:class:`sma_opt.statespace.radau.RadauProblem`), so both methods minimise the same cost and share
its optimum. Each interval is one step of the shared kernel (:mod:`sma_opt.statespace.step`:
compiled damped Newton); the sensitivities of the states to the constants (and initial states)
follow exactly from the implicit-function theorem, propagated interval by interval
(:func:`~sma_opt.statespace.step.integrate`). scipy's trust-region reflective least-squares solver
(``least_squares(method="trf")``, bounds on every variable) takes the steps with that exact
Jacobian.

A step that does not converge is never accepted: at the start point it raises FitError naming the
log and time; at a trial point of the solver it answers non-finite residuals, which makes the
trust-region solver shrink its step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from sma_opt.identify.logs import LoggedTest
from sma_opt.identify.result import FitError, assemble_result, scaled_bounds, standard_errors
from sma_opt.parameters import ParameterSet, ParameterView
from sma_opt.statespace.locked import model_class
from sma_opt.statespace.radau import RadauProblem
from sma_opt.statespace.step import StepFailure, StepKernel, integrate


@dataclass
class _ShootingLog:
    """One log: its kernel, data and bookkeeping for the result."""

    log: LoggedTest
    kernel: StepKernel
    rows: list[int]
    channels: list[str]
    missing: list[str]
    inputs: np.ndarray
    measured: np.ndarray
    sigma: np.ndarray
    x0: np.ndarray
    state_scale: np.ndarray
    state_lower: np.ndarray
    state_upper: np.ndarray

    @property
    def n(self) -> int:
        return self.log.time.size


def shoot(block: _ShootingLog, theta: np.ndarray, x0: np.ndarray, sensitivities: bool
          ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Weighted residuals of one log and, if asked, their derivatives by theta and by x0.

    Returns ``(r, dr/dtheta, dr/dx0)`` with ``r`` sample by sample, channels fastest. Raises
    StepFailure (with the interval's start time) if an interval does not converge.
    """
    kernel, ns = block.kernel, block.kernel.ns
    n, n_theta = block.n, theta.size
    states, _, dstates = integrate(kernel, block.inputs, block.log.time, theta, x0, sensitivities)
    y, dy_dx, dy_dtheta = (np.array(a) for a in kernel.outputs.map(n)(states, block.inputs, np.tile(theta[:, None], n)))
    weight = 1.0 / block.sigma
    r = ((y[block.rows] - block.measured) * weight).T.ravel()
    if not sensitivities:
        return r, None, None
    ny = y.shape[0]
    # the mapped Jacobians come as n blocks side by side: (ny, ns * n) -> (n, ny, ns)
    dy_dx = dy_dx.reshape(ny, ns, n, order="F").transpose(2, 0, 1)
    dy_dtheta = dy_dtheta.reshape(ny, n_theta, n, order="F").transpose(2, 0, 1)
    total = np.einsum("kys,ksq->kyq", dy_dx, dstates)
    total[:, :, :n_theta] += dy_dtheta
    total = total[:, block.rows, :] * weight.ravel()[None, :, None]
    total = total.reshape(n * len(block.rows), n_theta + ns)
    return r, total[:, :n_theta], total[:, n_theta:]


class ShootingProblem:
    """The weighted residuals of several logs as a function of the scaled variables ``q``, with their exact Jacobian.

    ``q`` holds the constants divided by their start values, then (with
    ``settings.fit_initial_state``) each log's initial state divided by the model's state scale.
    ``q0`` is the start and ``lower``/``upper`` the bounds; :meth:`residuals` and
    :meth:`jacobian` raise StepFailure where an interval does not converge.
    """

    def __init__(self, logs: list[LoggedTest], system: str, start: ParameterSet, names: list[str],
                 bounds: dict[str, tuple[float, float]] | None, settings) -> None:
        if not logs:
            raise FitError("fit needs at least one log")
        self.names, self.settings = list(names), settings
        self.scales, self.lower_constants, self.upper_constants = scaled_bounds(start, names, bounds)
        n_param = len(names)
        theta = ca.SX.sym("theta", n_param)
        view = ParameterView(start, {n: theta[i] for i, n in enumerate(names)})
        cls = model_class(system)
        self.blocks: list[_ShootingLog] = []
        self.models = []
        for log in logs:
            model = cls(view, settings.smoothing, dict(log.metadata))
            problem = RadauProblem(model, theta, settings.degree)
            channels = [c for c in problem.channels if log.has(c)]
            if not channels:
                raise FitError(f"{log.path}: none of the {model.name} outputs ({', '.join(problem.channels)}) is in the log")
            if log.time.size < 2:
                raise FitError(f"{log.path}: a log needs at least two samples to fit")
            lo_x, hi_x = model.physical_state_bounds()
            self.models.append(model)
            self.blocks.append(_ShootingLog(
                log, StepKernel(problem, settings.compile), [problem.channels.index(c) for c in channels], channels,
                [c for c in problem.channels if not log.has(c)], model.input_matrix(log),
                np.vstack([log[c] for c in channels]), np.array([settings.noise.get(c, 1.0) for c in channels])[:, None],
                model.initial_guess(log), model.state_scale(), lo_x, hi_x))
        lower, upper, q0 = [self.lower_constants], [self.upper_constants], [np.ones(n_param)]
        if settings.fit_initial_state:
            for block in self.blocks:
                lower.append(block.state_lower / block.state_scale)
                upper.append(block.state_upper / block.state_scale)
                q0.append(np.clip(block.x0 / block.state_scale, lower[-1], upper[-1]))
        self.lower, self.upper, self.q0 = np.concatenate(lower), np.concatenate(upper), np.concatenate(q0)
        self._offsets = np.cumsum([n_param] + [b.state_scale.size for b in self.blocks])
        self._cache: dict = {}

    def unpack(self, q: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Constants (SI) and initial state of log ``i`` at ``q``."""
        block = self.blocks[i]
        if self.settings.fit_initial_state:
            x0 = q[self._offsets[i]: self._offsets[i + 1]] * block.state_scale
        else:
            x0 = block.x0
        return q[: len(self.names)] * self.scales, x0

    def _evaluate(self, q: np.ndarray, sensitivities: bool):
        key = (q.tobytes(), sensitivities)
        if not sensitivities and (q.tobytes(), True) in self._cache:  # the residuals came with the sensitivities
            return self._cache[(q.tobytes(), True)]
        if key not in self._cache:
            self._cache.clear()
            n_param = len(self.names)
            parts, jacobians = [], []
            for i, block in enumerate(self.blocks):
                r, dr_dtheta, dr_dx0 = shoot(block, *self.unpack(q, i), sensitivities)
                parts.append(r)
                if sensitivities:
                    J = np.zeros((r.size, q.size))
                    J[:, :n_param] = dr_dtheta * self.scales
                    if self.settings.fit_initial_state:
                        J[:, self._offsets[i]: self._offsets[i + 1]] = dr_dx0 * block.state_scale
                    jacobians.append(J)
            self._cache[key] = (np.concatenate(parts), np.vstack(jacobians) if sensitivities else None)
        return self._cache[key]

    def residuals(self, q: np.ndarray) -> np.ndarray:
        """Weighted residuals ``(model - measured) / noise``, log by log, sample by sample, channels fastest."""
        return self._evaluate(np.asarray(q, dtype=float), False)[0]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Exact ``d residuals / d q``."""
        return self._evaluate(np.asarray(q, dtype=float), True)[1]

    @property
    def size(self) -> int:
        return sum(b.n * len(b.rows) for b in self.blocks)


def fit_shooting(logs: list[LoggedTest], system: str, start: ParameterSet, names: list[str],
                 bounds: dict[str, tuple[float, float]] | None, settings, original_start: ParameterSet | None = None):
    """Fit by single shooting (see the module docstring); returns a :class:`~sma_opt.identify.result.FitResult`."""
    from scipy.optimize import least_squares

    from sma_opt.identify.verdict import attach_verdict

    problem = ShootingProblem(logs, system, start, names, bounds, settings)
    bar = None
    if settings.progress:
        from tqdm import tqdm

        bar = tqdm(desc="fit (shooting evaluations)", unit="eval")

    def residuals(q: np.ndarray) -> np.ndarray:
        if bar is not None:
            bar.update(1)
        try:
            return problem.residuals(q)
        except StepFailure:
            return np.full(problem.size, np.nan)

    for i, block in enumerate(problem.blocks):
        try:
            shoot(block, *problem.unpack(problem.q0, i), sensitivities=False)
        except StepFailure as exc:
            raise FitError(f"simulating {block.log.path} with the start values failed: {exc}") from None
    begin = time.perf_counter()
    try:
        solution = least_squares(residuals, problem.q0, jac=problem.jacobian, bounds=(problem.lower, problem.upper),
                                 method="trf", x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=settings.tol,
                                 max_nfev=settings.max_iter)
    except StepFailure as exc:  # a Jacobian is only asked for at points whose residuals converged
        raise FitError(f"the shooting fit failed: {exc}") from None
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - begin
    if solution.status <= 0 or not np.all(np.isfinite(solution.fun)):
        raise FitError(f"the shooting fit did not converge: {solution.message} after {solution.nfev} evaluations "
                       "(try other start values, bounds, fewer constants, or method='collocation')")
    n_param = len(names)
    z_opt = solution.x[:n_param]
    values = {nm: float(z_opt[i] * problem.scales[i]) for i, nm in enumerate(names)}
    stderr, correlation, warnings = standard_errors(problem.jacobian(solution.x), names, problem.scales, z_opt,
                                                    problem.lower_constants, problem.upper_constants)
    if settings.fit_initial_state:
        # box bounds keep each fraction in [0, 1] but not their sum
        for i, (block, model) in enumerate(zip(problem.blocks, problem.models)):
            austenite = model.austenite_fractions(problem.unpack(solution.x, i)[1])
            if min(austenite, default=0.0) < -1e-6:
                warnings.append(f"{block.log.name}: the fitted initial state has x+ + x- = {1 - min(austenite):.4f} > 1 "
                                "(not physical): hold the initial state (fit_initial_state=False) or use the "
                                "collocation method, which constrains it")
    result_blocks = [{"log": b.log, "channels": b.channels, "missing": b.missing, "n": b.n, "measured": b.measured,
                      "sigma": b.sigma} for b in problem.blocks]
    result = assemble_result(result_blocks, solution.fun, logs, names, values, stderr, correlation, warnings,
                             original_start or start, solution.message, int(solution.nfev), float(solution.cost),
                             elapsed)
    return attach_verdict(result, settings.noise, problem.lower_constants * problem.scales,
                          problem.upper_constants * problem.scales)
