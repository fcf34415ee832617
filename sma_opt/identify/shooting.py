"""Single shooting on the fit's Radau IIA discretisation: exact sensitivities, scipy least_squares.

The states are not decision variables here: each log is stepped sample interval by sample
interval through the same Radau IIA collocation equations as the collocation fit
(:meth:`sma_opt.identify.fit._LogProblem.step_equations`), so both methods minimise the same
cost and share its optimum. Each interval's equations ``g(z, p) = 0`` are solved by Newton's
method with a backtracking line search (:class:`StepKernel`); the sensitivities of the states to
the constants (and initial states) follow exactly from the implicit-function theorem,
``dz/dq = -(dg/dz)^-1 dg/dp dp/dq``, propagated interval by interval. scipy's trust-region
reflective least-squares solver (``least_squares(method="trf")``, bounds on every variable)
takes the steps with that exact Jacobian.

Why not CasADi's own rootfinder inside a mapaccum: its ``newton`` plugin (which has the line
search these stiff steps need) cannot be code-generated, and evaluated by CasADi's virtual
machine it costs five times more per evaluation; ``fast_newton`` can be code-generated but has
no line search and diverges on the opposing pair's switching intervals. So the per-interval
equations and their Jacobians are compiled to C (one small library per model structure, cached
on disk by a hash of the code) and the outer loop runs in numpy.

A step that does not converge within :data:`NEWTON_MAX_ITER` iterations is never accepted: at the
start point it raises FitError naming the log and time; at a trial point of the solver it
answers non-finite residuals, which makes the trust-region solver shrink its step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg.lapack import dgesv

from sma_opt.identify.logs import LoggedTest
from sma_opt.parameters import ParameterSet, ParameterView

NEWTON_MAX_ITER = 60
#: Converged when every equation residual is below this times its state's scale (fractions: 1,
#: kelvin: 100). Rounding leaves residuals of about 1e-13 in the fraction rows, so tighter would
#: stall; a line search that stalls within 100 times this is accepted as converged.
NEWTON_TOLERANCE = 1e-10
#: Optimisation flags of the compiled kernels (-O1 compiles twice as fast as -O2 and runs as fast).
KERNEL_FLAGS = ("-O1", "-fno-math-errno")


class StepFailure(Exception):
    """Newton's method did not converge on one interval (internal; callers turn it into FitError)."""


class StepKernel:
    """The collocation equations of one interval, their Jacobians, and a damped Newton solve.

    ``p`` stacks the interval's start state, inputs at both ends, step (s) and the fitted
    constants, as :meth:`~sma_opt.identify.fit._LogProblem.step_equations` defines them.
    """

    def __init__(self, problem, compile: bool = True) -> None:
        from sma_opt.codegen import BufferedFunction, compile_functions

        equations = problem.step_equations()
        z, p = ca.SX.sym("z", equations.size1_in(0)), ca.SX.sym("p", equations.size1_in(1))
        g = equations(z, p)
        name = f"radau_{problem.model.name}"
        newton = ca.Function(f"{name}_newton", [z, p], [g, ca.densify(ca.jacobian(g, z))])
        sensitivity = ca.Function(f"{name}_sensitivity", [z, p], [ca.densify(ca.jacobian(g, p))])
        x, u = ca.SX.sym("x", problem.ns), ca.SX.sym("u", problem.nu)
        y = problem.output(x, u, problem.theta)
        outputs = ca.Function(f"{name}_outputs", [x, u, problem.theta],
                              [y, ca.densify(ca.jacobian(y, x)), ca.densify(ca.jacobian(y, problem.theta))])
        functions = [newton, sensitivity, outputs]
        if compile:
            functions = compile_functions(functions, KERNEL_FLAGS)
        self._newton, self._sensitivity = BufferedFunction(functions[0]), BufferedFunction(functions[1])
        self.outputs = functions[2]
        self.ns, self.degree = problem.ns, problem.degree
        self._tolerance = NEWTON_TOLERANCE * np.tile(problem.model.state_scale(), problem.degree)

    def solve(self, guesses: list[np.ndarray], p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stages ``z`` with ``g(z, p) = 0`` and ``dg/dz`` there, Newton from each guess in turn.

        A damped Newton iteration can stall in a local minimum of the residual norm (a trial
        state with x+ above 1, say); the next guess then gets its chance. StepFailure if none
        converges.
        """
        failures = []
        for guess in guesses:
            try:
                return self._newton_from(guess, p)
            except StepFailure as exc:
                failures.append(str(exc))
        raise StepFailure("; ".join(failures))

    def _newton_from(self, guess: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = guess.copy()
        g, J = self._evaluate(z, p)
        scaled = g / self._tolerance
        merit = float(scaled @ scaled)
        for _ in range(NEWTON_MAX_ITER):
            if not math.isfinite(merit):
                raise StepFailure("non-finite equations")
            if (np.abs(g) <= self._tolerance).all():
                return z, J
            # LAPACK dgesv directly: numpy.linalg.solve's checks cost 5x the 9x9 solve itself
            _, _, step, info = dgesv(J, -g)
            if info != 0:
                raise StepFailure("singular collocation Jacobian")
            alpha = 1.0
            while True:
                trial = z + alpha * step
                g_trial, J_trial = self._evaluate(trial, p)
                scaled = g_trial / self._tolerance
                merit_trial = float(scaled @ scaled)
                if merit_trial <= (1.0 - 1e-4 * alpha) * merit:  # False for NaN
                    break
                alpha *= 0.5
                if alpha < 1e-6:
                    if (np.abs(g) <= 100.0 * self._tolerance).all():
                        return z, J  # at the rounding floor
                    raise StepFailure("line search failed")
            z, g, J, merit = trial, g_trial, J_trial, merit_trial
        raise StepFailure(f"no convergence in {NEWTON_MAX_ITER} iterations")

    def _evaluate(self, z: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g, J = self._newton(z, p)
        return g.ravel().copy(), J.copy()

    def sensitivity(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``dg/dp`` at the solution."""
        return self._sensitivity(z, p)[0].copy()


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


def integrate(kernel: StepKernel, inputs: np.ndarray, times: np.ndarray, theta: np.ndarray, x0: np.ndarray,
              sensitivities: bool = False):
    """Step the Radau IIA discretisation through the sample intervals of a log.

    Returns ``(states, stages, dstates)``: the states at the samples ``(ns, n)``, every interval's
    stages (interior then end, ``(ns * degree, n - 1)``) and, if asked, ``d state_k / d(theta, x0)``
    as ``(n, ns, n_theta + ns)`` (else None). Inputs are linear between samples. Raises
    StepFailure naming the interval if its Newton solve fails.
    """
    ns, d = kernel.ns, kernel.degree
    n, n_theta, nu = times.size, theta.size, inputs.shape[0]
    states = np.empty((ns, n))
    stages = np.empty((ns * d, max(n - 1, 0)))
    states[:, 0] = x0
    dstates = None
    if sensitivities:
        dstates = np.zeros((n, ns, n_theta + ns))
        dstates[0, :, n_theta:] = np.eye(ns)
    z = np.tile(x0, d)
    for k in range(n - 1):
        p = np.concatenate([states[:, k], inputs[:, k], inputs[:, k + 1], [times[k + 1] - times[k]], theta])
        # guesses: the last interval's stages shifted by its change of state, the state held
        held = np.tile(states[:, k], d)
        guesses = [z + np.tile(states[:, k] - states[:, k - 1], d), held] if k > 0 else [held]
        try:
            z, J = kernel.solve(guesses, p)
        except StepFailure as exc:
            raise StepFailure(f"the Radau step from t = {times[k]:g} s to {times[k + 1]:g} s failed ({exc})") from None
        states[:, k + 1] = z[ns * (d - 1):]
        stages[:, k] = z
        if sensitivities:
            dg_dp = kernel.sensitivity(z, p)
            # p = (x_start, u0, u1, h, theta): chain x_start and theta through
            rhs = dg_dp[:, :ns] @ dstates[k]
            rhs[:, :n_theta] += dg_dp[:, ns + 2 * nu + 1:]
            _, _, dz, info = dgesv(J, -rhs)
            if info != 0:
                raise StepFailure(f"singular collocation Jacobian at t = {times[k + 1]:g} s")
            dstates[k + 1] = dz[ns * (d - 1):]
    return states, stages, dstates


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
        from sma_opt.identify.fit import FitError, _inputs, _LogProblem, scaled_bounds
        from sma_opt.identify.models import model_class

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
            problem = _LogProblem(model, theta, settings.degree)
            channels = [c for c in problem.channels if log.has(c)]
            if not channels:
                raise FitError(f"{log.path}: none of the {model.name} outputs ({', '.join(problem.channels)}) is in the log")
            if log.time.size < 2:
                raise FitError(f"{log.path}: a log needs at least two samples to fit")
            lo_x, hi_x = model.physical_state_bounds()
            self.models.append(model)
            self.blocks.append(_ShootingLog(
                log, StepKernel(problem, settings.compile), [problem.channels.index(c) for c in channels], channels,
                [c for c in problem.channels if not log.has(c)], _inputs(model, log),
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
    """Fit by single shooting (see the module docstring); returns a :class:`~sma_opt.identify.fit.FitResult`."""
    from scipy.optimize import least_squares

    from sma_opt.identify.fit import FitError, assemble_result, standard_errors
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
