"""The Radau IIA step of :mod:`sma_opt.statespace.step` on many independent intervals at once.

A polycrystal under a prescribed temperature is ``n`` single crystals that do not interact
(:mod:`sma_opt.identify.grains`): at every sample interval each sub-population solves the same
collocation equations with its own constants. :class:`BatchStepKernel` solves ``batch`` such
intervals together: one compiled evaluation of the equations and their Jacobians for every
column (``newton_function`` mapped over the batch), one batched LAPACK solve, and the same damped
Newton iteration as :class:`~sma_opt.statespace.step.StepKernel` (backtracking line search,
convergence per column at :data:`~sma_opt.statespace.step.NEWTON_TOLERANCE` times the state
scale, a stalled line search within 100 times that accepted as the rounding floor). Columns
converge and fail independently; a column that fails from one guess is retried from the next.

:func:`integrate_batch` steps a sampled input through every interval and keeps each interval's
converged stages and Jacobian, so :func:`batch_sensitivities` propagates ``d x / d (theta, x0)``
afterwards without another Newton solve (implicit-function theorem, as
:func:`~sma_opt.statespace.step.integrate` does for one column).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from sma_opt.codegen import BufferedFunction, compile_functions
from sma_opt.statespace.radau import RadauProblem
from sma_opt.statespace.step import KERNEL_FLAGS, NEWTON_MAX_ITER, NEWTON_TOLERANCE, StepFailure, newton_function

#: Smallest line-search step before a column's Newton iteration is declared stalled.
MIN_DAMPING = 1e-6


@dataclass
class BatchTrajectory:
    """Every interval of a batch of integrations, as :func:`integrate_batch` leaves it.

    Attributes
    ----------
    states : ndarray, (n, ns, batch)
        States at the samples (SI).
    stages : ndarray, (n - 1, ns * degree, batch)
        Each interval's converged stages (interior, then the end state).
    jacobians : ndarray, (n - 1, batch, ns * degree, ns * degree)
        ``dg/dz`` at those stages.
    parameters : ndarray, (n - 1, n_p, batch)
        Each interval's ``p`` (start state, inputs at both ends, step, constants).
    """

    states: np.ndarray
    stages: np.ndarray
    jacobians: np.ndarray
    parameters: np.ndarray


class BatchStepKernel:
    """Damped Newton solves of ``batch`` independent Radau IIA intervals of one model, compiled.

    Parameters
    ----------
    problem : RadauProblem
        The model's interval equations; its constants ``theta`` are per column.
    batch : int
        Columns solved together (at least 1).
    compile : bool
        Compile the mapped equations and their Jacobians to C (cached on disk by code hash, as
        :class:`~sma_opt.statespace.step.StepKernel`); without, CasADi's virtual machine.
    tolerance : float
        Converged when every equation residual is below this times its state's scale.
    """

    def __init__(self, problem: RadauProblem, batch: int, compile: bool = True,
                 tolerance: float = NEWTON_TOLERANCE) -> None:
        if batch < 1:
            raise ValueError(f"BatchStepKernel batch must be at least 1, got {batch}")
        if not 0 < tolerance < 1:
            raise ValueError(f"BatchStepKernel tolerance must lie in (0, 1), got {tolerance}")
        newton = newton_function(problem)
        z, p = ca.SX.sym("z", newton.size1_in(0)), ca.SX.sym("p", newton.size1_in(1))
        g = newton(z, p)[0]
        sensitivity = ca.Function(f"{newton.name()}_dp", [z, p], [ca.densify(ca.jacobian(g, p))])
        functions = [newton.map(batch, "serial"), sensitivity.map(batch, "serial")]
        if compile:
            functions = compile_functions(functions, KERNEL_FLAGS)
        self._newton, self._sensitivity = BufferedFunction(functions[0]), BufferedFunction(functions[1])
        self.ns, self.nu, self.degree, self.batch = problem.ns, problem.nu, problem.degree, batch
        self.nz, self.n_p = newton.size1_in(0), newton.size1_in(1)
        self._tolerance = (tolerance * np.tile(problem.model.state_scale(), problem.degree))[:, None]

    def evaluate(self, z: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``g`` ``(nz, batch)`` and ``dg/dz`` ``(batch, nz, nz)`` at the columns of ``z`` and ``p``."""
        g, jac = self._newton(z, p)
        nz = self.nz
        return g.copy(), jac.reshape(nz, self.batch, nz).transpose(1, 0, 2).copy()

    def sensitivity(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``dg/dp`` ``(batch, nz, n_p)`` at the columns' solutions."""
        dp = self._sensitivity(z, p)[0]
        return dp.reshape(self.nz, self.batch, self.n_p).transpose(1, 0, 2).copy()

    def newton(self, guess: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Damped Newton from ``guess`` ``(nz, batch)``: stages, ``dg/dz`` there, and which columns converged."""
        z = guess.copy()
        g, jac = self.evaluate(z, p)
        merit = np.sum((g / self._tolerance) ** 2, axis=0)
        converged = np.all(np.abs(g) <= self._tolerance, axis=0)
        failed = ~np.isfinite(merit)
        for _ in range(NEWTON_MAX_ITER):
            active = np.flatnonzero(~converged & ~failed)
            if active.size == 0:
                break
            try:
                step = np.linalg.solve(jac[active], -g[:, active].T[:, :, None])[:, :, 0].T
            except np.linalg.LinAlgError:  # one singular column: solve them one by one and fail that one
                step = np.zeros((self.nz, active.size))
                for i, column in enumerate(active):
                    try:
                        step[:, i] = np.linalg.solve(jac[column], -g[:, column])
                    except np.linalg.LinAlgError:
                        failed[column] = True
            alpha = np.ones(active.size)
            pending = ~failed[active]
            while pending.any():
                trial = z.copy()
                trial[:, active[pending]] += alpha[pending] * step[:, pending]
                g_trial, jac_trial = self.evaluate(trial, p)
                merit_trial = np.sum((g_trial / self._tolerance) ** 2, axis=0)
                columns = active[pending]
                accepted = merit_trial[columns] <= (1.0 - 1e-4 * alpha[pending]) * merit[columns]  # False for NaN
                take = columns[accepted]
                z[:, take], g[:, take], jac[take], merit[take] = trial[:, take], g_trial[:, take], jac_trial[take], \
                    merit_trial[take]
                still = np.flatnonzero(pending)[~accepted]
                pending[np.flatnonzero(pending)[accepted]] = False
                alpha[still] *= 0.5
                stalled = still[alpha[still] < MIN_DAMPING]
                for i in stalled:
                    column = active[i]
                    at_floor = np.all(np.abs(g[:, column]) <= 100.0 * self._tolerance[:, 0])
                    converged[column], failed[column] = at_floor, not at_floor
                    pending[i] = False
            converged |= np.all(np.abs(g) <= self._tolerance, axis=0)
            failed |= ~np.isfinite(merit)
        return z, jac, converged & ~failed

    def solve(self, guesses: list[np.ndarray], p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Stages with ``g(z, p) = 0`` for every column and ``dg/dz`` there, each guess in turn for the columns the
        earlier ones left unconverged; StepFailure naming the columns if one never converges."""
        z, jac, done = self.newton(guesses[0], p)
        for guess in guesses[1:]:
            if done.all():
                break
            retry, retry_jac, retry_done = self.newton(np.where(done[None, :], z, guess), p)
            z[:, ~done], jac[~done] = retry[:, ~done], retry_jac[~done]
            done |= retry_done
        if not done.all():
            raise StepFailure(f"Newton did not converge for column(s) {np.flatnonzero(~done).tolist()}")
        return z, jac


def integrate_batch(kernel: BatchStepKernel, inputs: np.ndarray, times: np.ndarray, theta: np.ndarray,
                    x0: np.ndarray) -> BatchTrajectory:
    """Step every column through the intervals of one sampled input sequence (the inputs shared, SI, linear between
    the samples; ``times`` in s). ``theta`` ``(n_theta, batch)`` and ``x0`` ``(ns, batch)``: each column's constants
    and start state. StepFailure naming the interval if a column's Newton solve fails there."""
    ns, d, nu, batch = kernel.ns, kernel.degree, kernel.nu, kernel.batch
    n = times.size
    if inputs.shape != (nu, n):
        raise ValueError(f"integrate_batch needs inputs of shape ({nu}, {n}), got {inputs.shape}")
    if theta.shape[1:] != (batch,) or x0.shape != (ns, batch):
        raise ValueError(f"integrate_batch needs theta (n_theta, {batch}) and x0 ({ns}, {batch}), got {theta.shape} "
                         f"and {x0.shape}")
    states = np.empty((n, ns, batch))
    stages = np.empty((max(n - 1, 0), kernel.nz, batch))
    jacobians = np.empty((max(n - 1, 0), batch, kernel.nz, kernel.nz))
    parameters = np.empty((max(n - 1, 0), kernel.n_p, batch))
    states[0] = x0
    z = np.tile(x0, (d, 1))
    for k in range(n - 1):
        h = times[k + 1] - times[k]
        p = np.vstack([states[k], np.repeat(inputs[:, k:k + 1], batch, 1), np.repeat(inputs[:, k + 1:k + 2], batch, 1),
                       np.full((1, batch), h), theta])
        held = np.tile(states[k], (d, 1))
        guesses = [z + np.tile(states[k] - states[k - 1], (d, 1)), held] if k > 0 else [held]
        try:
            z, jac = kernel.solve(guesses, p)
        except StepFailure as exc:
            raise StepFailure(f"the Radau step from t = {times[k]:g} s to {times[k + 1]:g} s failed ({exc})") from None
        states[k + 1] = z[ns * (d - 1):]
        stages[k], jacobians[k], parameters[k] = z, jac, p
    return BatchTrajectory(states, stages, jacobians, parameters)


def batch_sensitivities(kernel: BatchStepKernel, trajectory: BatchTrajectory) -> np.ndarray:
    """``d state_k / d (theta, x0)`` of every column, ``(n, batch, ns, n_theta + ns)``, from the stored intervals."""
    ns, d, nu, batch = kernel.ns, kernel.degree, kernel.nu, kernel.batch
    n = trajectory.states.shape[0]
    n_theta = kernel.n_p - (ns + 2 * nu + 1)
    dstates = np.zeros((n, batch, ns, n_theta + ns))
    dstates[0, :, :, n_theta:] = np.eye(ns)
    for k in range(n - 1):
        dg_dp = kernel.sensitivity(trajectory.stages[k], trajectory.parameters[k])
        rhs = dg_dp[:, :, :ns] @ dstates[k]
        rhs[:, :, :n_theta] += dg_dp[:, :, ns + 2 * nu + 1:]
        dz = np.linalg.solve(trajectory.jacobians[k], -rhs)
        dstates[k + 1] = dz[:, ns * (d - 1):, :]
    return dstates
