"""Linear MPC: the wire model linearised once at an operating point, a QP per step through cvxpy and OSQP.

The middle baseline between the dissertation's PID and the NMPC (:mod:`mpc.nmpc`). The operating
point is the model's steady state at constant powers ``operating_powers_W``, reached from the lock
by the same Radau IIA discretisation the NMPC uses (20 s of simulated time). By default the powers
are the level (a fraction 0.2, 0.4, ..., 1 of each wire's range, the same on every wire) whose
steady state has the largest gain from powers held over the horizon to the position: below the
transformation temperatures a linearisation sees no gain at all (the nozzle's three equally heated
wires at mid-range do not transform). There the discrete model over one interval ``h`` is linearised exactly
(implicit-function theorem on the collocation equations), ``dx+ = A dx + B du`` with
``y = y_op + C dx``, ``sigma = sigma_op + S dx``; the problem is the NMPC's (same horizon, weights,
power bounds; stress and temperature limits on the linear predictions, softened by one slack each),
written once as a cvxpy problem with parameters (DPP) and solved each step by OSQP, warm-started.
The hysteresis makes the linearisation good only near its operating point: that is the point of
this baseline.
"""

from __future__ import annotations

import warnings

import numpy as np

from mpc.nmpc import (SLACK_LINEAR, SLACK_QUADRATIC, MpcError, MpcSettings, OcpData, default_settings,
                      checked_state, preview_references)
from sma_opt.statespace.locked import model_class
from sma_opt.statespace.step import StepFailure, StepKernel, integrate


#: Candidate operating levels, as fractions of each wire's power range.
OPERATING_FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)
#: Step (s) of the simulation to each level's steady state.
STEADY_STATE_STEP_S = 0.005


class LinearMPC:
    """Linear MPC on a locked fit model, fed by an observer's state; a controller for :mod:`mpc.harness`.

    Same arguments as :class:`mpc.nmpc.NonlinearMPC`, plus ``operating_powers_W`` (one per wire, W).
    """

    def __init__(self, params, system: str, metadata: dict, power_limits_W, observer=None,
                 settings: MpcSettings | None = None, operating_powers_W=None) -> None:
        self.settings = settings or default_settings(system)
        if not self.settings.uniform_grid:  # one discretisation (A, B) for every interval
            raise MpcError(f"LinearMPC needs a uniform prediction grid (MpcSettings.fine_intervals 0), got "
                           f"{self.settings.fine_intervals} fine intervals")
        self.model = model_class(system)(params, None, dict(metadata))
        self.data = OcpData(self.model, self.settings, power_limits_W)
        self.observer = observer
        data = self.data
        if operating_powers_W is None:
            candidates = [data.power_min + f * (data.power_max - data.power_min) for f in OPERATING_FRACTIONS]
        else:
            candidates = [np.asarray(operating_powers_W, dtype=float)]
            if candidates[0].shape != (data.nu,) or np.any(candidates[0] < data.power_min) \
                    or np.any(candidates[0] > data.power_max):
                raise MpcError(f"operating_powers_W must be {data.nu} powers within the limits "
                               f"{list(zip(data.power_min, data.power_max))}, got {operating_powers_W}")
        best, self._kernel = None, None
        for u in candidates:
            try:
                x = self._steady_state(u)
            except StepFailure:  # a level whose heating transient the fixed-step model cannot follow: not a candidate
                if operating_powers_W is not None:
                    raise MpcError(f"no steady state at operating_powers_W = {operating_powers_W} W: the model's "
                                   "Radau steps failed on the way") from None
                continue
            A, B = self._linearisation(x, u)
            C = np.array(data.state_outputs(x)[1])
            response, power = np.zeros_like(B), np.eye(data.ns)
            for _ in range(self.settings.horizon):  # position change at the horizon's end per W held
                response, power = response + power @ B, A @ power
            gain = np.linalg.norm(C @ response)
            if best is None or gain > best[0]:
                best = (gain, u, x, A, B)
        if best is None:
            raise MpcError(f"no operating point: the model's Radau steps failed at every level {OPERATING_FRACTIONS} "
                           "of the power range")
        self.gain_m_per_W, self.u_op, self.x_op, self.A, self.B = best
        y, C, sigma, S = (np.array(v) for v in data.state_outputs(self.x_op))
        self.y_op, self.C, self.sigma_op, self.S = y.ravel(), C, sigma.ravel(), S
        self._build_problem()
        self.failures = 0
        self.inaccurate = 0  # solves OSQP ended as "optimal_inaccurate" (used)
        self.steps = 0
        self._preview = None
        self.u_prev = data.power_min.copy()

    def _steady_state(self, u_op: np.ndarray) -> np.ndarray:
        # A steady state of the discrete model is the ODE's (every stage at x_op), whatever the step: a step
        # finer than the horizon's lets the Newton iterations follow the heating transient.
        times = np.arange(0.0, 20.0 + 1e-9, min(self.settings.interval_s, STEADY_STATE_STEP_S))
        inputs = np.tile(u_op[:, None], (1, times.size))
        states, _, _ = integrate(self._step_kernel(), inputs, times, np.zeros(0),
                                 np.asarray(self.model.initial_guess(None), float))
        return states[:, -1]

    def _step_kernel(self):
        """The Radau step kernel of the steady-state runs, built (and compiled) once for all levels."""
        if self._kernel is None:
            self._kernel = StepKernel(self.data.problem, compile=self.settings.compile)
        return self._kernel

    def _linearisation(self, x_op: np.ndarray, u_op: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        data, d, ns = self.data, self.settings.degree, self.data.ns
        z = np.tile(x_op, d)  # at a steady state every stage sits at x_op
        _, Gz, Gx, Gu = (np.array(v) for v in data.interval(z, x_op, u_op, self.settings.interval_s))
        sensitivity = -np.linalg.solve(Gz, np.hstack([Gx, Gu]))
        end = sensitivity[ns * (d - 1):]
        return end[:, :ns], end[:, ns:]

    def _build_problem(self) -> None:
        import cvxpy as cp

        data, s = self.data, self.settings
        ns, nu, ny, N = data.ns, data.nu, data.ny, s.horizon
        wy, wdu, wu = data.weights()
        self._x0 = cp.Parameter(ns)
        self._refs = cp.Parameter((ny, N))
        self._u_prev = cp.Parameter(nu)
        dx = cp.Variable((ns, N + 1))
        u = cp.Variable((nu, N))
        slack = cp.Variable(2, nonneg=True)
        t = data.temperature_rows
        column = lambda v: np.asarray(v, dtype=float).reshape(-1, 1)  # noqa: E731 (broadcast over the horizon)
        # whole-horizon expressions: a few cvxpy objects instead of a few per interval (cvxpy's per-solve
        # overhead grows with their number)
        previous = cp.hstack([cp.reshape(self._u_prev, (nu, 1), order="F"), u[:, :-1]])
        constraints = [dx[:, 0] == self._x0 - self.x_op,
                       dx[:, 1:] == self.A @ dx[:, :-1] + self.B @ (u - column(self.u_op)),
                       u >= column(data.power_min), u <= column(data.power_max),
                       (column(self.sigma_op) + self.S @ dx[:, 1:]) / 1e8 <= s.stress_bound_Pa / 1e8 + slack[0],
                       (column(self.x_op[t]) + dx[t, 1:]) / 100.0 <= s.temperature_bound_K / 100.0 + slack[1]]
        cost = (SLACK_LINEAR * cp.sum(slack) + 0.5 * SLACK_QUADRATIC * cp.sum_squares(slack)
                + 0.5 * (wy * cp.sum_squares(column(self.y_op) + self.C @ dx[:, 1:] - self._refs)
                         + wdu * cp.sum_squares(u - previous) + wu * cp.sum_squares(u)))
        self._u = u
        self._problem = cp.Problem(cp.Minimize(cost), constraints)

    def attach(self, observer) -> None:
        self.observer = observer
        self.u_prev = self.data.power_min.copy()

    def set_preview(self, reference_ahead) -> None:
        self._preview = reference_ahead

    def control(self, state: np.ndarray, target) -> np.ndarray:
        """The powers (W) to apply now from the state estimate ``state``."""
        state = checked_state(state, self.data.ns)
        self._x0.value = state
        self._refs.value = preview_references(self._preview, target, self.settings)
        self._u_prev.value = self.u_prev
        import cvxpy as cp

        self.steps += 1
        try:
            with warnings.catch_warnings():  # an inaccurate solve is used and counted, not warned about per step
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                self._problem.solve(solver="OSQP", warm_start=True, eps_abs=1e-6, eps_rel=1e-6, max_iter=20000)
            solved = self._problem.status in ("optimal", "optimal_inaccurate") and self._u.value is not None
            self.inaccurate += int(solved and self._problem.status == "optimal_inaccurate")
        except cp.error.SolverError:
            solved = False
        if not solved:  # degrade gracefully: the minimum powers
            self.failures += 1
            return self.data.power_min.copy()
        powers = np.clip(self._u.value[:, 0], self.data.power_min, self.data.power_max)
        self.u_prev = powers
        return powers

    def __call__(self, target, measured) -> np.ndarray:
        if self.observer is None:
            raise MpcError("LinearMPC needs an observer to read the state from (or call control(state, target))")
        return self.control(self.observer.x[: self.data.ns], target)
