"""Nonlinear MPC of the wire systems: real-time iteration on the lifted Radau IIA model, and Ipopt for reference.

The optimal control problem (one per locked system, :mod:`sma_opt.statespace.locked`): over ``N``
intervals of ``h`` seconds (defaults 20 x 20 ms, a 0.4 s preview), powers held per interval,

    min  sum_k ||y(x_k) - r_k||^2_Wy + ||u_k - u_{k-1}||^2_Wdu + ||u_k||^2_Wu       (k = 1..N / 0..N-1)
    s.t. x_0 = x_hat (the observer's estimate)
         x_{k+1} = the end of Radau IIA collocation over interval k (degree 2, stiffly accurate, L-stable)
         P_min <= u_k <= P_max,   sigma_i(x_k) <= sigma_max,   T_i(x_k) <= T_max

``y`` is the position (the displacement from the lock, or the nozzle's tip [x, y]). Multiple
shooting with the collocation stages lifted: each interval's stage states ``z_k`` are variables of
the nonlinear problem, but not of the QP: the linearised collocation equations are solved for the
stage steps interval by interval (``dz = a + P dx + Q du``; a small dense solve), which leaves the
standard multiple-shooting QP in ``(dx, du)`` (lifted Newton; Quirynen's lifted collocation). There
is no Newton loop inside the integrator, so nothing can fail silently there: an inexact stage is
just the next iteration's residual.

Real-time iteration (:class:`NonlinearMPC`, the default): one Gauss-Newton SQP step per control
sample from the previous solution; the QP data (linearisation, condensing of the stages) is one
CasADi Function compiled to C, the condensed QP goes to daqp (dense dual active set; OSQP or
CasADi's ``qrqp`` as options). A QP that fails (infeasible after a model-plant mismatch, not
converged) makes the controller hold the minimum powers and count it. A plan that stalls far from
the set point (a cold plan sees no gain) is replaced by a better constant-power candidate judged by
a rollout (:meth:`NonlinearMPC._stall_search_step`). The
fully converged variant (:meth:`NonlinearMPC.solve_converged`) solves the same problem with Ipopt
and exact Hessians.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import casadi as ca
import numpy as np

from sma_opt.errors import SmaOptError
from sma_opt.statespace.locked import model_class
from sma_opt.statespace.radau import RadauProblem
from sma_opt.statespace.step import held_rollout


class MpcError(SmaOptError, ValueError):
    """Settings or inputs an MPC cannot work with."""


@dataclass(frozen=True)
class MpcSettings:
    """The optimal control problem's constants (SI).

    Weights are per squared unit of the scales beside them, so the defaults read as: 0.1 mm of
    position error costs as much as 40 mW of power change between intervals.

    ``recover_stalls``: when the plan stops moving while it predicts an error above
    ``stall_error_m`` at the end of the horizon, judge constant-power candidate plans by a rollout
    and restart the iteration from a better one (see :meth:`NonlinearMPC._stall_search_step`): one
    whose tracking cost is lower by at least the share ``reseed_improvement`` (0 by default: any cheaper one;
    the 0.1 of the benchmark runs before session 16 answered a set-point step on a cold plan 0.1 s later on the
    median opposing wire, and changed nothing on the single spring, reports/mpc/step_reseed.md).

    ``stress_max_Pa`` and ``temperature_max_K`` are the wire's limits; the controller plans to them less a back-off,
    ``stress_backoff_Pa`` (Pa, at most half the limit) and ``temperature_backoff_K`` (K, at most a quarter of the
    limit's distance from 273 K): the margin for what its model and estimate get wrong about a real wire (its
    constraints are on the predicted state; the plant's own temperature and stress are what must stay within the
    limits). ``stress_bound_Pa`` and ``temperature_bound_K`` are the planned bounds. Zero by default;
    :mod:`mpc.backoff` measures the back-off a wire population needs.

    ``tracking_integral_per_s`` (1/s, 0 = off): offset-free tracking. The controller's model is not
    the plant (a polycrystal, other constants), so a plan that is optimal for the model can leave the
    estimate ``y(x_hat)`` off its set point; the controller integrates that error of its own
    estimate, ``q += k T (r - y(x_hat))`` (m; ``T`` = ``sample_period_s`` (s), the period it is
    called at), and asks the plan for ``r + q`` along the whole horizon. The shift stops growing
    while the plan has a power at one of its limits anywhere along the horizon (anti-windup) and is
    held within +-``tracking_integral_max_m`` (m); it integrates only errors within
    ``tracking_integral_band_m`` (m): the large errors of a fast set point (the lag at a reversal, the
    transient after a step) are not an offset, and integrating them winds the shift up against the
    next half-cycle (the default, 10 mm, integrates every error). :meth:`NonlinearMPC.reset` sets the
    shift back to zero. Off by default: measured in reports/mpc/rti_tracking_gap.md (written by
    problems/rti_tracking_gap_study.py), it removes the single spring's 0.2 Hz offset but makes its
    1 Hz and the opposing pair's 0.2 Hz worse.

    ``fine_intervals`` (0 = off) of ``fine_interval_s`` (s, shorter than ``interval_s``) first, the other intervals
    sharing what is left of the horizon (:attr:`coarse_interval_s`): a prediction grid fine where the plan's first
    powers are decided and coarser further out, with the same number of intervals (the QP's size) and the same horizon
    ``horizon`` x ``interval_s`` (s). The powers applied at every sample are the first interval's, held over it in the
    plan: with a 50 ms first interval they are the mean the next 50 ms need, a lag of about half of it. The horizon's
    length matters too: 10 x 10 ms then 10 x 50 ms (0.6 s) lost the single spring's 0.2 Hz set point on its own
    nominal rig (the Gauss-Newton step saw no gain from heating a cold wire within 0.6 s), 10 x 10 ms then 10 x 90 ms
    did not. The cost weighs every interval's end alike, so on a fine grid the first intervals carry more of the
    tracking weight and of the power-change terms; a probe weighting each end by its interval's length tracked 1 Hz
    worse (0.010 against 0.0045 mm on the single spring's known plant) and was not kept. Measured in
    reports/mpc/prediction_grid.md (problems/prediction_grid_study.py). The linear MPC and the do-mpc peer take a
    uniform grid only.

    ``iterations_per_sample`` (default 1, the real-time iteration): Gauss-Newton steps per control call, each
    linearised along the plan the one before left, from the same estimate; more of them bring the plan closer to the
    converged NMPC's at about that many times the controller's time per sample. Measured in
    reports/mpc/iteration_scheme.md (problems/iteration_scheme_study.py).
    """

    horizon: int = 20
    interval_s: float = 0.05
    degree: int = 2
    position_scale_m: float = 1e-4
    power_change_scale_W: float = 0.2
    power_scale_W: float = 1.0
    power_weight: float = 1e-3
    stress_max_Pa: float = 600e6
    temperature_max_K: float = 423.0
    stress_backoff_Pa: float = 0.0
    temperature_backoff_K: float = 0.0
    qp_tolerance: float = 1e-6
    qp_max_iter: int = 100
    qp_solver: str = "daqp"
    compile: bool = True
    recover_stalls: bool = True
    stall_error_m: float = 2e-4
    reseed_improvement: float = 0.0
    tracking_integral_per_s: float = 0.0
    tracking_integral_max_m: float = 1e-4
    tracking_integral_band_m: float = 1e-2
    sample_period_s: float = 1.0 / 400.0
    fine_intervals: int = 0
    fine_interval_s: float = 0.01
    iterations_per_sample: int = 1

    def __post_init__(self) -> None:
        checks = {"horizon": (self.horizon, 1, 500), "interval_s": (self.interval_s, 1e-4, 1.0),
                  "degree": (self.degree, 1, 4), "position_scale_m": (self.position_scale_m, 1e-9, 1.0),
                  "power_change_scale_W": (self.power_change_scale_W, 1e-6, 10.0),
                  "power_scale_W": (self.power_scale_W, 1e-6, 1e3), "power_weight": (self.power_weight, 0.0, 1e6),
                  "stress_max_Pa": (self.stress_max_Pa, 1e6, 5e9), "temperature_max_K": (self.temperature_max_K, 273.0, 1500.0),
                  "stress_backoff_Pa": (self.stress_backoff_Pa, 0.0, self.stress_backoff_max_Pa),
                  "temperature_backoff_K": (self.temperature_backoff_K, 0.0, self.temperature_backoff_max_K),
                  "qp_tolerance": (self.qp_tolerance, 1e-12, 1e-2), "qp_max_iter": (self.qp_max_iter, 1, 100000),
                  "stall_error_m": (self.stall_error_m, 1e-9, 1.0),
                  "reseed_improvement": (self.reseed_improvement, 0.0, 0.9),
                  "tracking_integral_per_s": (self.tracking_integral_per_s, 0.0, 1e3),
                  "tracking_integral_max_m": (self.tracking_integral_max_m, 0.0, 1e-2),
                  "tracking_integral_band_m": (self.tracking_integral_band_m, 0.0, 1e-2),
                  "sample_period_s": (self.sample_period_s, 1e-5, 1.0),
                  "fine_intervals": (self.fine_intervals, 0, self.horizon - 1),
                  "fine_interval_s": (self.fine_interval_s, 1e-4, 1.0),
                  "iterations_per_sample": (self.iterations_per_sample, 1, 50)}
        for name, (value, lo, hi) in checks.items():
            if not lo <= value <= hi:
                raise MpcError(f"MpcSettings.{name} must lie in [{lo:g}, {hi:g}], got {value}")
        if self.qp_solver not in QP_SOLVERS:
            raise MpcError(f"MpcSettings.qp_solver must be one of {', '.join(QP_SOLVERS)}, got '{self.qp_solver}'")
        for name in ("fine_intervals", "iterations_per_sample"):
            value = getattr(self, name)
            if int(value) != value:
                raise MpcError(f"MpcSettings.{name} must be a whole number, got {value}")
            object.__setattr__(self, name, int(value))  # 10.0 from a JSON file: 10
        if self.fine_intervals and not self.fine_interval_s < self.interval_s:
            raise MpcError(f"MpcSettings.fine_interval_s must be shorter than interval_s ({self.interval_s} s) for "
                           f"fine intervals, got {self.fine_interval_s}")

    @property
    def horizon_s(self) -> float:
        """The prediction horizon (s): ``horizon`` x ``interval_s``, on any grid."""
        return self.horizon * self.interval_s

    @property
    def coarse_interval_s(self) -> float:
        """The length (s) of the intervals after the fine ones: ``interval_s`` on a uniform grid, else what is left of
        the horizon shared among them."""
        fine = self.fine_intervals
        if fine == 0:
            return self.interval_s
        return (self.horizon_s - fine * self.fine_interval_s) / (self.horizon - fine)

    @property
    def interval_lengths_s(self) -> np.ndarray:
        """Each prediction interval's length (s), ``horizon`` of them: ``fine_intervals`` of ``fine_interval_s``
        first, then :attr:`coarse_interval_s`."""
        fine = self.fine_intervals
        return np.array([self.fine_interval_s] * fine + [self.coarse_interval_s] * (self.horizon - fine))

    @property
    def interval_ends_s(self) -> np.ndarray:
        """The times (s from now) of the intervals' ends, where the plan's positions are compared with the set point."""
        fine = self.fine_intervals
        return np.concatenate([self.fine_interval_s * np.arange(1, fine + 1),
                               fine * self.fine_interval_s + self.coarse_interval_s * np.arange(1, self.horizon - fine + 1)])

    @property
    def uniform_grid(self) -> bool:
        """Every interval ``interval_s`` long (no fine intervals first)."""
        return self.fine_intervals == 0

    @property
    def stress_backoff_max_Pa(self) -> float:
        """The largest stress back-off allowed (Pa): half the limit."""
        return 0.5 * self.stress_max_Pa

    @property
    def temperature_backoff_max_K(self) -> float:
        """The largest temperature back-off allowed (K): a quarter of the limit's distance from 273 K."""
        return 0.25 * (self.temperature_max_K - 273.0)

    @property
    def stress_bound_Pa(self) -> float:
        """The stress the controller plans to (Pa): the wire's limit ``stress_max_Pa`` less the back-off."""
        return self.stress_max_Pa - self.stress_backoff_Pa

    @property
    def temperature_bound_K(self) -> float:
        """The temperature the controller plans to (K): the wire's limit ``temperature_max_K`` less the back-off."""
        return self.temperature_max_K - self.temperature_backoff_K


#: Prediction intervals per system (s): the opposing pair's two wires drive the junction both ways and
#: need the finer grid to follow 2 Hz; a single wire only cools passively and needs the longer preview,
#: and the nozzle's slow x-y paths a still longer one (2 s).
DEFAULT_INTERVALS_S = {"single_spring": 0.05, "opposing": 0.02, "nozzle": 0.1}


def default_settings(system: str) -> MpcSettings:
    """The settings used for ``system`` when none are given (:data:`DEFAULT_INTERVALS_S`)."""
    from dataclasses import replace

    return replace(MpcSettings(), interval_s=DEFAULT_INTERVALS_S.get(system, MpcSettings.interval_s))


def _interval_linearisation(problem: RadauProblem) -> ca.Function:
    """``(z, x, u, h) -> (G, dG/dz, dG/dx, dG/du)``: one interval's Radau IIA equations and Jacobians, powers held."""
    equations = problem.step_equations()
    ns, nu, degree = problem.ns, problem.nu, problem.degree
    z, x, u, h = ca.SX.sym("z", ns * degree), ca.SX.sym("x", ns), ca.SX.sym("u", nu), ca.SX.sym("h")
    g = equations(z, ca.vertcat(x, u, u, h))
    jacobians = [ca.densify(ca.jacobian(g, v)) for v in (z, x, u)]
    return ca.Function("interval", [z, x, u, h], [g, *jacobians])


def _state_functions(model) -> ca.Function:
    """``x -> (y, dy/dx, sigma, dsigma/dx)``: positions from the lock (m, the observer's frame) and wire stresses."""
    x = ca.SX.sym("x", len(model.state_names))
    u = ca.SX.zeros(len(model.input_columns))
    outputs = model.outputs(x, u)
    y = ca.vertcat(*[outputs[c] for c in model.position_columns])
    origin = ca.Function("position", [x], [y])(np.asarray(model.initial_guess(None), dtype=float))
    y = y - origin
    sigma = ca.vertcat(*model.wire_stresses(x))
    return ca.Function("state_outputs", [x], [y, ca.jacobian(y, x), sigma, ca.jacobian(sigma, x)])


class OcpData:
    """The shapes and symbolic pieces of one system's optimal control problem."""

    def __init__(self, model, settings: MpcSettings, power_limits_W) -> None:
        self.model, self.settings = model, settings
        self.problem = RadauProblem(model, ca.SX.sym("theta", 0), settings.degree)
        self.interval, self.ns, self.nu = _interval_linearisation(self.problem), self.problem.ns, self.problem.nu
        self.state_outputs = _state_functions(model)
        self.ny = self.state_outputs.size1_out(0)
        self.nw = self.state_outputs.size1_out(2)
        limits = np.asarray(power_limits_W, dtype=float).reshape(-1, 2) if np.ndim(power_limits_W) > 1 else \
            np.tile(np.asarray(power_limits_W, dtype=float), (self.nu, 1))
        if limits.shape != (self.nu, 2) or not np.all(np.isfinite(limits)) or np.any(limits[:, 0] < 0) \
                or np.any(limits[:, 1] <= limits[:, 0]):
            raise MpcError(f"power_limits_W must give 0 <= P_min < P_max (W) for each of the {self.nu} wires, "
                           f"got {power_limits_W!r}")
        self.power_min, self.power_max = limits[:, 0], limits[:, 1]
        self.temperature_rows = [i for i, n in enumerate(model.state_names) if n.startswith("temperature")]
        self.scale = np.asarray(model.state_scale(), dtype=float)

    def weights(self) -> tuple[float, float, float]:
        s = self.settings
        return 1.0 / s.position_scale_m ** 2, 1.0 / s.power_change_scale_W ** 2, s.power_weight / s.power_scale_W ** 2

    def cost(self, X, U, refs, u_prev, positions: ca.Function | None = None):
        """The objective (symbolic or numeric) on the states ``X`` (ns x N+1) and powers ``U`` (nu x N).

        ``positions``: ``x -> y`` (default: the first output of ``state_outputs``; an MX graph's derivatives
        of that call take in its Jacobian outputs too)."""
        wy, wdu, wu = self.weights()
        total = 0
        for k in range(self.settings.horizon):
            y = positions(X[:, k + 1]) if positions is not None else self.state_outputs(X[:, k + 1])[0]
            e = y - refs[:, k]
            du = U[:, k] - (u_prev if k == 0 else U[:, k - 1])
            total = total + wy * ca.sumsqr(e) + wdu * ca.sumsqr(du) + wu * ca.sumsqr(U[:, k])
        return 0.5 * total


def _qp_data_function(data: OcpData) -> ca.Function:
    """The real-time iteration's QP and the pieces of its update, as one CasADi Function (compiled to C).

    ``(x_hat, X, Z, U, refs, u_prev) -> (H, g, A, lba, uba, lbx, ubx, Phi, phi, a, P, Q)``.

    The QP is condensed into the power steps ``du`` (``N nu`` variables) and two slacks. Each
    interval's linearised collocation equations give ``dz_k = a_k + P_k dx_k + Q_k du_k``; with
    ``dx_0 = x_hat - X_0`` fixed, the state steps follow forward, ``dx_{k+1} = A_k dx_k + B_k du_k +
    c_k`` (``A, B``: the end rows of ``P, Q``; ``c``: the end rows of ``a`` plus the continuity gap),
    so ``dx_k = Phi_k du + phi_k``. The cost is the Gauss-Newton one of the module docstring; the
    stress and temperature limits are dense rows, softened by one slack each (in 100 MPa and 100 K,
    penalised linearly and quadratically) so that an estimate already beyond a limit leaves the QP
    feasible. ``Phi`` stacks the ``Phi_k`` (``(N + 1) ns x nv``), ``a, P, Q`` the intervals' stage
    updates side by side.
    """
    s, ns, nu, N, d = data.settings, data.ns, data.nu, data.settings.horizon, data.settings.degree
    sym = ca.MX
    x_hat = sym.sym("x_hat", ns)
    X, Z, U = sym.sym("X", ns, N + 1), sym.sym("Z", ns * d, N), sym.sym("U", nu, N)
    refs, u_prev = sym.sym("refs", data.ny, N), sym.sym("u_prev", nu)
    end = slice(ns * (d - 1), ns * d)
    nv = nu * N
    G, Gz, Gx, Gu = data.interval.map(N)(Z, X[:, :N], U, ca.DM(s.interval_lengths_s).T)
    stages = []
    for k in range(N):
        rhs = ca.horzcat(G[:, k], Gx[:, k * ns:(k + 1) * ns], Gu[:, k * nu:(k + 1) * nu])
        sol = -ca.solve(Gz[:, k * ns * d:(k + 1) * ns * d], rhs, "qr")
        stages.append((sol[:, 0], sol[:, 1:1 + ns], sol[:, 1 + ns:]))
    wy, wdu, wu = data.weights()
    Phi, phi = sym(ns, nv), x_hat - X[:, 0]
    H, g = sym(nv, nv), sym(nv, 1)
    stress_rows, stress_upper, heat_rows, heat_upper = [], [], [], []
    sensitivities = [(Phi, phi)]
    t = data.temperature_rows
    for k, (a, P, Q) in enumerate(stages):
        select = sym(nu, nv)
        select[:, k * nu:(k + 1) * nu] = sym.eye(nu)
        Phi = P[end, :] @ Phi + Q[end, :] @ select
        phi = P[end, :] @ phi + a[end] + Z[end, k] - X[:, k + 1]
        sensitivities.append((Phi, phi))
        y, dy, sigma, dsigma = data.state_outputs(X[:, k + 1])
        M, m = dy @ Phi, y + dy @ phi - refs[:, k]
        H = H + wy * (M.T @ M)
        g = g + wy * (M.T @ m)
        stress_rows.append(dsigma @ Phi / 1e8)
        stress_upper.append((s.stress_bound_Pa - sigma - dsigma @ phi) / 1e8)
        heat_rows.append(Phi[t, :] / 100.0)
        heat_upper.append((s.temperature_bound_K - X[t, k + 1] - phi[t]) / 100.0)
    # power changes: (U_k + du_k) - (U_{k-1} + du_{k-1}), with U_{-1} = u_prev fixed
    D = ca.DM(np.eye(nv) - np.eye(nv, k=-nu))
    previous = ca.horzcat(u_prev, U[:, :-1])
    H = H + wdu * sym(D.T @ D) + wu * sym.eye(nv)
    g = g + wdu * (D.T @ ca.vec(U - previous)) + wu * ca.vec(U)
    n_stress, n_heat = data.nw * N, len(t) * N
    slack_columns = ca.vertcat(ca.horzcat(-ca.DM.ones(n_stress, 1), ca.DM.zeros(n_stress, 1)),
                               ca.horzcat(ca.DM.zeros(n_heat, 1), -ca.DM.ones(n_heat, 1)))
    A = ca.horzcat(ca.vertcat(*stress_rows, *heat_rows), slack_columns)
    penalty = SLACK_QUADRATIC * ca.DM.eye(2)
    H = ca.diagcat(H, penalty)
    g = ca.vertcat(g, SLACK_LINEAR * ca.DM.ones(2))
    uba = ca.vertcat(*stress_upper, *heat_upper)
    lba = -ca.inf * ca.DM.ones(uba.numel())
    lbx = ca.vertcat(ca.vec(ca.repmat(ca.DM(data.power_min), 1, N) - U), ca.DM.zeros(2))
    ubx = ca.vertcat(ca.vec(ca.repmat(ca.DM(data.power_max), 1, N) - U), ca.inf * ca.DM.ones(2))
    Phi_all = ca.vertcat(*[p for p, _ in sensitivities])
    phi_all = ca.vertcat(*[q for _, q in sensitivities])
    a_all = ca.horzcat(*[st[0] for st in stages])
    P_all = ca.horzcat(*[st[1] for st in stages])
    Q_all = ca.horzcat(*[st[2] for st in stages])
    outputs = [H, g, A, lba, uba, lbx, ubx, Phi_all, phi_all, a_all, P_all, Q_all]
    return ca.Function("nmpc_qp_data", [x_hat, X, Z, U, refs, u_prev], [ca.densify(o) for o in outputs],
                       ["x_hat", "X", "Z", "U", "refs", "u_prev"],
                       ["H", "g", "A", "lba", "uba", "lbx", "ubx", "Phi", "phi", "a", "P", "Q"])


def rollout_function(data: OcpData, newton_iterations: int = 8) -> ca.Function:
    """``(x_hat, U, refs, u_prev) -> (X, Z, cost)``: the plan that holds the powers ``U``, and its cost.

    The states come from the shared layer's symbolic rollout
    (:func:`sma_opt.statespace.step.held_rollout`: a fixed number of full Newton steps per interval,
    no convergence test; the result only seeds the real-time iteration, whose next steps remove
    what is left of the residual). Used to judge candidate plans when the iteration stalls
    (:meth:`NonlinearMPC._stall_search_step`).
    """
    s, ns, nu, N = data.settings, data.ns, data.nu, data.settings.horizon
    x_hat, U = ca.MX.sym("x_hat", ns), ca.MX.sym("U", nu, N)
    refs, u_prev = ca.MX.sym("refs", data.ny, N), ca.MX.sym("u_prev", nu)
    X, Z = held_rollout(data.problem, N, s.interval_lengths_s, newton_iterations)(x_hat, U, ca.DM.zeros(0))
    return ca.Function("nmpc_rollout", [x_hat, U, refs, u_prev], [X, Z, data.cost(X, U, refs, u_prev)],
                       ["x_hat", "U", "refs", "u_prev"], ["X", "Z", "cost"])


#: Penalties of the constraint slacks (per unit of 100 MPa or 100 K): linear (exact for small
#: violations) and quadratic (keeps the QP strictly convex).
SLACK_LINEAR, SLACK_QUADRATIC = 1e4, 1e4


class QpBackend:
    """Solve the condensed QP ``min 1/2 v'Hv + g'v, lba <= Av <= uba, lbx <= v <= ubx`` with a named solver.

    ``daqp`` (default): a dual active-set solver made for small dense QPs like this one (tens of
    microseconds here), warm-started from the previous solve's active set; ``osqp``: ADMM, warm-started from the previous solution;
    ``qrqp``: CasADi's active-set solver.
    ``solve`` returns the step or None when the solver reports failure (infeasible, not converged).
    """

    def __init__(self, name: str, n: int, m: int, tolerance: float, max_iter: int) -> None:
        if name not in QP_SOLVERS:
            raise MpcError(f"qp_solver must be one of {', '.join(QP_SOLVERS)}, got '{name}'")
        self.name, self.n, self.m = name, n, m
        self.tolerance, self.max_iter = tolerance, max_iter
        self._osqp = None
        self._sense = None  # daqp's active set from the last solve
        self.iterations = 0
        if name == "qrqp":
            self._qrqp = ca.conic("nmpc_qp", "qrqp", {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(m, n)},
                                  {"print_iter": False, "print_header": False, "print_info": False,
                                   "error_on_fail": False, "max_iter": max_iter})

    def forget(self) -> None:
        """Drop the warm start (daqp's active set, OSQP's solver and its last solution): the next solve starts cold."""
        self._osqp, self._sense = None, None

    def solve(self, H, g, A, lba, uba, lbx, ubx) -> np.ndarray | None:
        if self.name == "daqp":
            return self._daqp(H, g, A, lba, uba, lbx, ubx)
        if self.name == "osqp":
            return self._solve_osqp(H, g, A, lba, uba, lbx, ubx)
        solution = self._qrqp(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        return np.array(solution["x"]).ravel() if self._qrqp.stats()["success"] else None

    def _daqp(self, H, g, A, lba, uba, lbx, ubx):
        import daqp
        from ctypes import c_int

        upper = np.minimum(np.concatenate([ubx.ravel(), uba.ravel()]), 1e30)
        lower = np.maximum(np.concatenate([lbx.ravel(), lba.ravel()]), -1e30)
        # warm start: the previous solution's active set (daqp's sense flags: 1 upper, 3 lower bound active)
        sense = self._sense if self._sense is not None and self._sense.size == upper.size \
            else np.zeros(upper.size, dtype=c_int)
        x, _, exitflag, info = daqp.solve(np.ascontiguousarray(H), g.ravel().copy(), np.ascontiguousarray(A), upper,
                                          lower, sense.copy())
        if exitflag < 1:
            self._sense = None
            return None
        lam = np.asarray(info["lam"])
        self._sense = np.where(lam > 0, 1, np.where(lam < 0, 3, 0)).astype(c_int)
        self.iterations = int(info["iterations"])
        return np.asarray(x)

    def _solve_osqp(self, H, g, A, lba, uba, lbx, ubx):
        import osqp
        import scipy.sparse as sp

        full = np.vstack([A, np.eye(self.n)])
        lower = np.maximum(np.concatenate([lba.ravel(), lbx.ravel()]), -1e30)
        upper = np.minimum(np.concatenate([uba.ravel(), ubx.ravel()]), 1e30)
        P = sp.csc_matrix(np.triu(H) + np.triu(np.full(H.shape, 1e-300)))  # keep the full upper pattern
        Afull = sp.csc_matrix(full + np.where(full == 0, 1e-300, 0.0))
        if self._osqp is None:
            self._osqp = osqp.OSQP()
            self._osqp.setup(P, g.ravel(), Afull, lower, upper, verbose=False, eps_abs=self.tolerance,
                             eps_rel=self.tolerance, max_iter=20 * self.max_iter, polishing=True)
        else:
            self._osqp.update(Px=P.data, q=g.ravel(), Ax=Afull.data, l=lower, u=upper)
        result = self._osqp.solve(raise_error=False)
        return result.x if result.info.status_val == 1 else None


QP_SOLVERS = ("daqp", "osqp", "qrqp")
#: Stall recovery: checked at most every this many samples, when no power of the plan moved by more
#: than STALL_STEP_W (W) in the last step.
STALL_CHECK_EVERY, STALL_STEP_W = 10, 1e-3


def candidate_plans(data: OcpData) -> list[np.ndarray]:
    """Constant-power plans (``nu x N`` each) for the stall searches: every wire at 0, 25, 50 or 75 % of
    its range, and every corner of the power box with its upper side at 50, 75 or 100 % of the range
    (with several wires, any subset heated together: a tip between two wires needs both)."""
    lo, hi, N = data.power_min, data.power_max, data.settings.horizon
    fractions = [np.full(data.nu, f) for f in (0.0, 0.25, 0.5, 0.75)]
    fractions += [f * np.array(corner, dtype=float) for f in (0.5, 0.75, 1.0)
                  for corner in product((0, 1), repeat=data.nu) if any(corner)]
    unique = {tuple(np.round(f, 6)): f for f in fractions}
    return [np.tile((lo + f * (hi - lo))[:, None], (1, N)) for f in unique.values()]


def checked_state(state, ns: int) -> np.ndarray:
    """``state`` as a float array, or MpcError unless it is ``ns`` finite values (a controller's state estimate)."""
    state = np.asarray(state, dtype=float)
    if state.shape != (ns,) or not np.all(np.isfinite(state)):
        raise MpcError(f"the state estimate must be {ns} finite values, got {state}")
    return state


def preview_references(preview, target, settings: MpcSettings) -> np.ndarray:
    """Set points at the ends of the horizon's intervals (``ny x N``): from ``preview(ahead)``, else ``target`` held."""
    ends, N = settings.interval_ends_s, settings.horizon
    if preview is None:
        return np.tile(np.atleast_1d(np.asarray(target, dtype=float))[:, None], (1, N))
    ny = np.atleast_1d(np.asarray(target, dtype=float)).size
    try:  # a set point written with numpy (a sinusoid, a circle) takes all the times at once: one call, not N
        refs = np.asarray(preview(ends), dtype=float)
        if refs.shape == (ny, N) or (ny == 1 and refs.shape == (N,)):
            return refs.reshape(ny, N)
    except (TypeError, ValueError, IndexError):  # written for one time (int(), if, indexing): one call per time
        pass
    return np.column_stack([np.atleast_1d(np.asarray(preview(float(ends[k])), dtype=float)) for k in range(N)])


class NonlinearMPC:
    """NMPC by real-time iteration, fed by an observer's state estimate; a controller for :mod:`mpc.harness`.

    Parameters
    ----------
    params : ParameterSet
        The controller's model constants (may differ from the plant's).
    system : str
        Fit model name (``single_spring``, ``opposing``, ``nozzle``).
    metadata : dict
        The lock, as for the observer (``stress_Pa`` or ``lock``, ``initial_state``).
    power_limits_W : (P_min, P_max) or one pair per wire
        Power bounds (W).
    observer : ResistanceObserver, optional
        Whose state estimate is read at every call (its ``state_for`` this model's states if it has one, a
        polycrystalline observer's collapsed to the single crystal's; else its ``x``); without one, pass the state to
        :meth:`control`.
    settings : MpcSettings
    """

    def __init__(self, params, system: str, metadata: dict, power_limits_W, observer=None,
                 settings: MpcSettings | None = None) -> None:
        self.settings = settings or default_settings(system)
        self.model = model_class(system)(params, None, dict(metadata))
        self.data = OcpData(self.model, self.settings, power_limits_W)
        self.observer = observer
        from sma_opt.codegen import BufferedFunction, compile_function

        qp_data = _qp_data_function(self.data)
        self._qp_data = BufferedFunction(compile_function(qp_data, ("-O2",)) if self.settings.compile else qp_data)
        self._qp = QpBackend(self.settings.qp_solver, qp_data.size1_out(0), qp_data.size1_out(2),
                             self.settings.qp_tolerance, self.settings.qp_max_iter)
        self._rollout = BufferedFunction(compile_function(rollout_function(self.data), ("-O2",))
                                         if self.settings.compile else rollout_function(self.data))
        self.failures = 0
        self.steps = 0
        self.reseeds = 0
        self._since_stall_check = STALL_CHECK_EVERY
        self._search = None  # a stall search in progress (see _stall_search_step)
        self._candidates = self._candidate_plans()  # fixed by the power limits and the horizon
        self.last_slack = np.zeros(2)
        self._preview = None
        self.reset(np.asarray(self.model.initial_guess(None), dtype=float))

    @property
    def n_wires(self) -> int:
        return self.data.nu

    def reset(self, state: np.ndarray, powers=None) -> None:
        """Start the iteration from a constant trajectory at ``state`` with ``powers`` (default: mid-range).

        Not at the minimum: along a cold plan the wire does not transform, the position's
        sensitivity to the powers vanishes (the transformation rates are exponentially small below
        the transformation temperatures) and the Gauss-Newton step would never leave it.
        """
        N, d = self.settings.horizon, self.settings.degree
        u = 0.5 * (self.data.power_min + self.data.power_max) if powers is None else np.asarray(powers, dtype=float)
        self.X = np.tile(np.asarray(state, dtype=float)[:, None], (1, N + 1))
        self.Z = np.tile(np.asarray(state, dtype=float)[:, None], (d, N))
        self.U = np.tile(u[:, None], (1, N))
        self.u_prev = u.copy()
        self._search = None
        # nothing of a previous run carries over (a run's result must not depend on the runs before it)
        self._qp.forget()
        self._since_stall_check = STALL_CHECK_EVERY
        self.last_slack = np.zeros(2)
        self.reference_shift = np.zeros(self.data.ny)  # the offset-free integral (m)
        self._saturated = False

    def attach(self, observer) -> None:
        """Read the state from ``observer`` from now on and restart the iteration at its estimate."""
        self.observer = observer
        self.reset(self._estimate())

    def set_preview(self, reference_ahead) -> None:
        """``reference_ahead(s)``: the set point ``s`` seconds from now (the harness sets it every step)."""
        self._preview = reference_ahead

    def _references(self, target) -> np.ndarray:
        return preview_references(self._preview, target, self.settings) + self.reference_shift[:, None]

    def _integrate_tracking_error(self, state: np.ndarray, target) -> None:
        """Offset-free tracking: add the estimate's tracking error to the reference shift (``tracking_integral_per_s``)."""
        s = self.settings
        if s.tracking_integral_per_s <= 0.0 or self._saturated:
            return
        estimate = np.array(self.data.state_outputs(state)[0]).ravel()
        error = np.atleast_1d(np.asarray(target, dtype=float)) - estimate
        if float(np.linalg.norm(error)) > s.tracking_integral_band_m:
            return
        self.reference_shift = np.clip(self.reference_shift + s.tracking_integral_per_s * s.sample_period_s * error,
                                       -s.tracking_integral_max_m, s.tracking_integral_max_m)

    def control(self, state: np.ndarray, target) -> np.ndarray:
        """One real-time iteration from ``state``; the powers (W) to apply now (remembered as the last applied)."""
        state = checked_state(state, self.data.ns)
        self._integrate_tracking_error(state, target)
        powers = self.iterate(state, target, self.settings.iterations_per_sample)
        self.u_prev = powers.copy()
        # anti-windup: the shift is held while the plan has a power at a limit anywhere along the horizon (holding
        # it only while the first powers were saturated let it wind up at 1-2 Hz: in a 3-wire pilot the 2 Hz errors
        # were larger still)
        margin = 1e-6 * (self.data.power_max - self.data.power_min)
        lo, hi = (self.data.power_min + margin)[:, None], (self.data.power_max - margin)[:, None]
        self._saturated = bool(np.any((self.U <= lo) | (self.U >= hi)))
        return powers

    def iterate(self, state: np.ndarray, target, iterations: int = 1) -> np.ndarray:
        """``iterations`` Gauss-Newton SQP steps on the problem at ``state``, each linearised along the plan the one
        before left (the plan is updated, the last applied powers are not), then the stall search
        (:meth:`_stall_search_step`, judging the plan still by its change over all of them); returns the first powers
        of the plan, or the minimum powers if a QP failed."""
        state = checked_state(state, self.data.ns)
        refs = self._references(target)
        start = self.U.copy()
        for _ in range(iterations):
            if not self._gauss_newton_step(state, refs):
                return self.data.power_min.copy()
        if self.settings.recover_stalls:
            self._stall_search_step(state, refs, float(np.max(np.abs(self.U - start))) < STALL_STEP_W)
        return np.clip(self.U[:, 0], self.data.power_min, self.data.power_max)  # the QP's bound tolerance only

    def _gauss_newton_step(self, state: np.ndarray, refs: np.ndarray) -> bool:
        """One Gauss-Newton step of the plan (X, Z, U) towards ``refs`` from ``state``; False (the plan restarted at
        the estimate, :attr:`failures` counted) if its QP failed."""
        H, g, A, lba, uba, lbx, ubx, Phi, phi, a, P, Q = self._qp_data(state, self.X, self.Z, self.U, refs,
                                                                      self.u_prev)
        step = self._qp.solve(H, g, A, lba, uba, lbx, ubx)
        self.steps += 1
        if step is None or not np.all(np.isfinite(step)):
            # degrade gracefully: the minimum powers, and restart the iteration from the estimate
            self.failures += 1
            self.reset(state)
            return False
        ns, nu, N = self.data.ns, self.data.nu, self.settings.horizon
        du = step[: nu * N]
        self.last_slack = step[nu * N:].copy()
        dX = (Phi @ du + phi.ravel()).reshape(N + 1, ns).T
        dU = du.reshape(N, nu).T
        # stage steps of every interval: a_k + P_k dx_k + Q_k du_k
        dZ = a + np.einsum("ikj,jk->ik", P.reshape(-1, N, ns), dX[:, :N]) + np.einsum("ikj,jk->ik", Q.reshape(-1, N, nu), dU)
        self.X, self.Z, self.U = self.X + dX, self.Z + dZ, self.U + dU
        return True

    def _candidate_plans(self) -> list[np.ndarray]:
        return candidate_plans(self.data)

    def _rollout_cost(self, state: np.ndarray, U: np.ndarray, refs: np.ndarray):
        X, Z, cost = self._rollout(state, U, refs, self.u_prev)
        cost = float(np.ravel(cost)[0])
        return (X.copy(), Z.copy(), U.copy()), cost if np.isfinite(cost) and np.all(np.isfinite(X)) else np.inf

    def _stall_search_step(self, state: np.ndarray, refs: np.ndarray, still: bool) -> None:
        """Restart from a better plan if the iteration is stuck far from the set point.

        Gauss-Newton is local: along a cold plan the transformation rates, and with them the
        position's sensitivity to the powers, are exponentially small, so the QP sees no gain and
        the plan stays cold however far the set point moves. When the plan has stopped moving
        (``still``: no power moved by more than STALL_STEP_W) and predicts an error above
        ``stall_error_m`` at the end of the horizon (checked at most every STALL_CHECK_EVERY
        samples), a search starts: the current plan is rolled out from the estimate and priced by the
        same cost, then one constant-power candidate per sample (so a sample pays for one rollout at
        most). At the end a candidate cheaper by at least ``settings.reseed_improvement`` (default 0: any
        cheaper one) becomes the plan (``reseeds`` counts them); the search is dropped if the plan starts moving by itself. The powers applied are
        always the QP's, and the comparison uses the tracking cost alone: the stress and
        temperature limits stay with the QP, which linearises them along the new plan (with the
        same slack penalties) before any of its powers is applied.
        """
        search = self._search
        if search is None:
            self._since_stall_check += 1
            if not still or self._since_stall_check < STALL_CHECK_EVERY:
                return
            self._since_stall_check = 0
            end = np.array(self.data.state_outputs(self.X[:, -1])[0]).ravel()
            if float(np.linalg.norm(end - refs[:, -1])) <= self.settings.stall_error_m:
                return
            _, current = self._rollout_cost(state, self.U, refs)
            self._search = {"current": current, "pending": list(self._candidates), "best": None, "best_cost": current}
            return
        if not still:
            self._search = None
            return
        plan, cost = self._rollout_cost(state, search["pending"].pop(), refs)
        if cost < search["best_cost"]:
            search["best"], search["best_cost"] = plan, cost
        if not search["pending"]:
            self._search = None
            if search["best"] is not None and \
                    search["best_cost"] < (1.0 - self.settings.reseed_improvement) * search["current"]:
                self.X, self.Z, self.U = search["best"]
                self.reseeds += 1

    def __call__(self, target, measured) -> np.ndarray:
        """The harness's controller: the observer's state, the set point (``measured`` is not used)."""
        if self.observer is None:
            raise MpcError("NonlinearMPC needs an observer to read the state from (or call control(state, target))")
        return self.control(self._estimate(), target)

    def _estimate(self) -> np.ndarray:
        """The observer's state in the model's layout (a polycrystalline observer's collapsed to a single crystal's:
        :meth:`~sma_opt.sensing.observer.ResistanceObserver.state_for`)."""
        if hasattr(self.observer, "state_for"):
            return self.observer.state_for(self.model.state_names)
        return self.observer.x[: self.data.ns]

    def predicted_positions(self) -> np.ndarray:
        """Positions (m) along the current plan, one column per interval end."""
        return np.column_stack([np.array(self.data.state_outputs(self.X[:, k + 1])[0]).ravel()
                                for k in range(self.settings.horizon)])

    def solve_converged(self, state: np.ndarray, target, **ipopt_options) -> dict:
        """The same problem solved to convergence by Ipopt (exact Hessian), from the current plan.

        Returns ``{"X", "Z", "U", "cost", "status", "iterations"}``.
        """
        data, s = self.data, self.settings
        ns, nu, N, d = data.ns, data.nu, s.horizon, s.degree
        X, Z, U = ca.SX.sym("X", ns, N + 1), ca.SX.sym("Z", ns * d, N), ca.SX.sym("U", nu, N)
        slack = ca.SX.sym("slack", 2)  # the RTI's two constraint slacks, the same penalties
        refs = self._references(target)
        g, lbg, ubg = [X[:, 0] - state], [np.zeros(ns)], [np.zeros(ns)]
        t = data.temperature_rows
        lengths = s.interval_lengths_s
        for k in range(N):
            residual = data.interval(Z[:, k], X[:, k], U[:, k], float(lengths[k]))[0]
            g += [residual, Z[ns * (d - 1):, k] - X[:, k + 1]]
            lbg += [np.zeros(ns * d), np.zeros(ns)]
            ubg += [np.zeros(ns * d), np.zeros(ns)]
            sigma = data.state_outputs(X[:, k + 1])[2]
            g += [sigma / 1e8 - slack[0], X[t, k + 1] / 100.0 - slack[1]]
            lbg += [np.full(data.nw, -np.inf), np.full(len(t), -np.inf)]
            ubg += [np.full(data.nw, s.stress_bound_Pa / 1e8), np.full(len(t), s.temperature_bound_K / 100.0)]
        w = ca.vertcat(ca.vec(X), ca.vec(Z), ca.vec(U), slack)
        n_x, n_z = ns * (N + 1), ns * d * N
        lbw = np.concatenate([np.full(n_x + n_z, -np.inf), np.tile(data.power_min, N), np.zeros(2)])
        ubw = np.concatenate([np.full(n_x + n_z, np.inf), np.tile(data.power_max, N), np.full(2, np.inf)])
        objective = data.cost(X, U, ca.DM(refs), ca.DM(self.u_prev)) + SLACK_LINEAR * ca.sum1(slack) \
            + 0.5 * SLACK_QUADRATIC * ca.sumsqr(slack)
        options = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-10,
                   "ipopt.max_iter": 500, **{f"ipopt.{k}": v for k, v in ipopt_options.items()}}
        solver = ca.nlpsol("nmpc_converged", "ipopt", {"x": w, "f": objective, "g": ca.vertcat(*g)}, options)
        x0 = np.concatenate([self.X.ravel("F"), self.Z.ravel("F"), self.U.ravel("F"), np.zeros(2)])
        sol = solver(x0=x0, lbx=lbw, ubx=ubw, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
        values = np.array(sol["x"]).ravel()
        stats = solver.stats()
        return {"X": values[:n_x].reshape(N + 1, ns).T, "Z": values[n_x:n_x + n_z].reshape(N, ns * d).T,
                "U": values[n_x + n_z:n_x + n_z + nu * N].reshape(N, nu).T, "slack": values[-2:],
                "cost": float(sol["f"]), "status": stats["return_status"],
                "iterations": stats["iter_count"]}
