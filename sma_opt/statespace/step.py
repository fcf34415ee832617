"""The one Radau IIA step: a compiled damped Newton solve of an interval's equations, and its sensitivities.

Each interval's collocation equations ``g(z, p) = 0`` (:meth:`RadauProblem.step_equations
<sma_opt.statespace.radau.RadauProblem.step_equations>`) are solved by Newton's method with a
backtracking line search (:class:`StepKernel`); the sensitivities of the stages to ``p`` (start
state, inputs, constants) follow exactly from the implicit-function theorem, ``dz/dp = -(dg/dz)^-1
dg/dp``. :func:`integrate` steps a sampled input sequence and propagates the sensitivities of the
states to the constants and the initial state interval by interval. The fit (both methods), the
observer and the MPCs all step through this kernel.

Why not CasADi's own rootfinder: its ``newton`` plugin (which has the line search these stiff steps
need) cannot be code-generated, and evaluated by CasADi's virtual machine it costs five times more
per evaluation; ``fast_newton`` can be code-generated but has no line search and diverges on the
opposing pair's switching intervals. So the per-interval equations and their Jacobians are
compiled to C (one small library per model structure, cached on disk by a hash of the code) and
the Newton loop runs in numpy.

A step that does not converge within :data:`NEWTON_MAX_ITER` iterations is never accepted: it
raises :class:`StepFailure`.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy.linalg.lapack import dgesv

from sma_opt.codegen import BufferedFunction, compile_functions
from sma_opt.errors import SmaOptError
from sma_opt.statespace.radau import RadauProblem, step_parameters

NEWTON_MAX_ITER = 60
#: Converged when every equation residual is below this times its state's scale (fractions: 1,
#: kelvin: 100). Rounding leaves residuals of about 1e-13 in the fraction rows, so tighter would
#: stall; a line search that stalls within 100 times this is accepted as converged.
NEWTON_TOLERANCE = 1e-10
#: Optimisation flags of the compiled kernels (-O1 compiles twice as fast as -O2 and runs as fast).
KERNEL_FLAGS = ("-O1", "-fno-math-errno")


class StepFailure(SmaOptError, RuntimeError):
    """Newton's method did not converge on one interval (callers turn it into their own error)."""


def newton_function(problem: RadauProblem) -> ca.Function:
    """``(z, p) -> (g, dg/dz)``: one interval's equations and their dense Jacobian in the stages.

    What every Newton iteration on a step evaluates, the kernel's (compiled, damped) and the
    rollout's (symbolic, full steps) alike.
    """
    equations = problem.step_equations()
    z, p = ca.SX.sym("z", equations.size1_in(0)), ca.SX.sym("p", equations.size1_in(1))
    g = equations(z, p)
    return ca.Function(f"radau_{problem.model.name}_newton", [z, p], [g, ca.densify(ca.jacobian(g, z))])


class StepKernel:
    """The collocation equations of one interval, their Jacobians, and a damped Newton solve.

    Parameters
    ----------
    problem : RadauProblem
        The model's interval equations and outputs.
    compile : bool
        Compile the equations, their Jacobians and the outputs to C (gcc, cached on disk by code
        hash; the first kernel of a model structure and its constants pays the compile, about a
        second). Without, CasADi's virtual machine evaluates them.
    tolerance : float
        Converged when every equation residual is below this times its state's scale
        (default :data:`NEWTON_TOLERANCE`).

    Notes
    -----
    ``p`` stacks the interval's start state, inputs at both ends, step (s) and the constants
    ``theta``, as :func:`~sma_opt.statespace.radau.step_parameters` builds it. :attr:`outputs` is
    ``(x, u, theta) -> (y, dy/dx, dy/dtheta)`` (a CasADi Function: mappable); :attr:`buffered_outputs` the same
    as a :class:`~sma_opt.codegen.BufferedFunction` for one state at a time (a few us against tens through DMs;
    its arrays are overwritten by the next call: copy what you keep).
    """

    def __init__(self, problem: RadauProblem, compile: bool = True, tolerance: float = NEWTON_TOLERANCE) -> None:
        if not 0 < tolerance < 1:
            raise ValueError(f"StepKernel tolerance must lie in (0, 1), got {tolerance}")
        equations = problem.step_equations()
        z, p = ca.SX.sym("z", equations.size1_in(0)), ca.SX.sym("p", equations.size1_in(1))
        g = equations(z, p)
        name = f"radau_{problem.model.name}"
        newton = newton_function(problem)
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
        self.buffered_outputs = BufferedFunction(functions[2])
        self.ns, self.nu, self.degree = problem.ns, problem.nu, problem.degree
        self._tolerance = tolerance * np.tile(problem.model.state_scale(), problem.degree)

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


def integrate(kernel: StepKernel, inputs: np.ndarray, times: np.ndarray, theta: np.ndarray, x0: np.ndarray,
              sensitivities: bool = False, progress: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Step the Radau IIA discretisation through the intervals of a sampled input sequence.

    Parameters
    ----------
    kernel : StepKernel
    inputs : ndarray, (nu, n)
        Inputs at the samples (SI: W, K), linear between them.
    times : ndarray, (n,)
        Sample times (s), increasing.
    theta : ndarray
        Values of the kernel's symbolic constants (SI; empty for none).
    x0 : ndarray, (ns,)
        State at ``times[0]``.
    sensitivities : bool
        Also propagate ``d state_k / d(theta, x0)``.
    progress : str, optional
        Show a progress bar over the intervals (with the estimate of the time left) labelled so.

    Returns
    -------
    states : ndarray, (ns, n)
        States at the samples.
    stages : ndarray, (ns * degree, n - 1)
        Every interval's stages (interior, then the end state).
    dstates : ndarray, (n, ns, n_theta + ns) or None
        The sensitivities if asked.

    Raises StepFailure naming the interval if its Newton solve fails.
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
    from sma_opt.progress import progress as bar

    for k in bar(range(n - 1), progress or "", "interval", progress is not None):
        p = step_parameters(states[:, k], inputs[:, k], inputs[:, k + 1], times[k + 1] - times[k], theta)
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


def held_rollout(problem: RadauProblem, horizon: int, h, newton_iterations: int = 8) -> ca.Function:
    """``(x0, U, theta) -> (X, Z)``: the states and stages of ``horizon`` steps of ``h`` seconds (one length for
    every step, or one per step), inputs held.

    A symbolic graph for code generation, to price candidate input plans cheaply: each interval's
    equations get a fixed number of full Newton steps (the same :func:`newton_function`) from the
    interval's start state, with no convergence test, so the result is only as good as a seed
    (the MPC's next iterations remove what is left of the residual). Compiled, a 20-interval
    single-spring rollout costs about 0.4 ms; :class:`StepKernel` stepped from Python costs 2-3x
    that and raises StepFailure on some hot candidate plans of the pair and the nozzle, which this
    rollout still prices (roughly: it is not converged there either). ``U`` is ``(nu, horizon)``,
    one input per interval (SI); ``X`` is ``(ns, horizon + 1)`` from ``x0``; ``Z`` is
    ``(ns * degree, horizon)``.
    """
    if horizon < 1 or newton_iterations < 1:
        raise ValueError(f"held_rollout needs horizon >= 1 and newton_iterations >= 1, got {horizon} and "
                         f"{newton_iterations}")
    lengths = np.broadcast_to(np.asarray(h, dtype=float), (horizon,)) if np.ndim(h) == 0 else np.asarray(h, float)
    if lengths.shape != (horizon,) or not np.all(lengths > 0):
        raise ValueError(f"held_rollout needs a step h > 0 s, or {horizon} of them, got {h}")
    newton = newton_function(problem)
    ns, nu, d = problem.ns, problem.nu, problem.degree
    x0, U = ca.MX.sym("x0", ns), ca.MX.sym("U", nu, horizon)
    theta = ca.MX.sym("theta", problem.theta.numel())
    x, states, stages = x0, [x0], []
    for k in range(horizon):
        z = ca.repmat(x, d, 1)
        p = ca.vertcat(x, U[:, k], U[:, k], float(lengths[k]), theta)
        for _ in range(newton_iterations):  # full Newton: simplified Newton diverges on hot 100 ms intervals
            g, J = newton(z, p)
            z = z - ca.solve(J, g, "qr")
        x = z[ns * (d - 1):]
        states.append(x)
        stages.append(z)
    return ca.Function("radau_held_rollout", [x0, U, theta], [ca.horzcat(*states), ca.horzcat(*stages)],
                       ["x0", "U", "theta"], ["X", "Z"])
