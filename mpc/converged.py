"""The NMPC's problem solved to convergence every sample: Ipopt, warm-started with multipliers, compiled.

The reference of what the real-time iteration (:class:`mpc.nmpc.NonlinearMPC`, one Gauss-Newton
step per sample) gives up. The problem is :meth:`mpc.nmpc.NonlinearMPC.solve_converged`'s (the
same Radau IIA collocation, cost, bounds and slacked stress and temperature limits) built once as a
parametric NLP in the estimate, the set points and the last powers; each sample Ipopt starts from
the previous sample's primal solution and bound and constraint multipliers
(``warm_start_init_point``), its functions generated as C and compiled (gcc -O1, cached by a hash
of the code; ``compile=True``) or run in CasADi's virtual machine (``compile=False``): expanded to SX on
the single SMA-spring, kept an MX graph on the opposing pair, whose expanded C gcc does not compile in
reasonable time (:func:`system_settings`).

The NLP is not convex and has poor local minima where the plan leaves the wires inside their
hysteresis loops: the position does not respond to the powers there, and the optimum only trades
the power terms (reports/mpc/local_minima.md, ``python problems/nmpc_local_minima.py``: on the
opposing pair's first peers sample Ipopt from the constant plan stops at a plan that never moves the
junction, several times costlier than its solution from the real-time iteration's plan of the same
problem; sqpmethod and do-mpc stop there too). The real-time iteration escapes such points (its
Gauss-Newton step neglects the curvature that holds them and overshoots) and has its stall search
besides; Ipopt does not. So :class:`ConvergedMPC` also solves from the plan of a real-time iteration
run alongside when that plan is cheaper (``ConvergedSettings.rti_start``, :meth:`ConvergedMPC._from_rti`)
and keeps the RTI's stall search (``MpcSettings.recover_stalls``, :meth:`ConvergedMPC._recover_stall`):
when the solution predicts an error above ``stall_error_m`` at the end of the horizon, constant-power
candidate plans are rolled out and priced by the NLP's objective, and the NLP is solved again from the
cheapest. The solution of lowest objective is kept.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from mpc.nmpc import SLACK_LINEAR, SLACK_QUADRATIC, STALL_CHECK_EVERY, MpcError, MpcSettings, OcpData, \
    candidate_plans, checked_state, default_settings, preview_references


@dataclass(frozen=True)
class ConvergedSettings:
    """Ipopt's settings for the converged NMPC.

    ``method``: ``"ipopt"`` (to convergence) or ``"sqp1"`` (CasADi's ``sqpmethod``, one SQP iteration
    per sample with the exact Hessian, regularised convex, and its ``qrqp`` QP solver: the peer of the
    real-time iteration; CasADi's sqpmethod has no Gauss-Newton Hessian). ``tolerance``: Ipopt's ``tol``
    (and ``acceptable_tol`` ten times it); ``max_iter`` per sample (Ipopt); ``warm_start``: start each
    sample from the previous solution with its multipliers (``warm_start_init_point``; False: from the
    previous primal solution only, Ipopt estimating the multipliers); ``compile``: generate the NLP's
    functions as C and compile them (gcc ``-O1``, :func:`compiled_nlp`); ``mu_init``: the barrier parameter
    Ipopt begins with; ``expand``: the NLP's functions as SX (scalar) graphs, expanded from the MX
    build (measured 5.7 times faster per sample in the virtual machine on the single SMA-spring when the MX
    graph still called the interval's function with the RTI's Jacobian outputs, :func:`_outputs_only`); the
    generated C is then the SX code, every interval written out (False: the MX graph's C, the mapped
    interval's function and derivatives once with a loop; N times smaller, what makes the opposing pair's
    NLP compile, :func:`system_settings`); ``ipopt_options``: further Ipopt options, ``(name, value)`` pairs;
    ``compile_missing=False``: use a compiled library only if the cache has it (else the virtual machine;
    ``compiled`` says which; the RTI alongside and the rollouts of the restarts are compiled as the RTI's,
    by ``MpcSettings.compile``); ``rti_start``: each sample also solve from the plan of a real-time iteration
    run alongside when that plan is cheaper, keeping the better solution (:meth:`ConvergedMPC._from_rti`).
    :func:`system_settings` has each system's measured best.
    """

    method: str = "ipopt"
    tolerance: float = 1e-6
    max_iter: int = 100
    warm_start: bool = True
    compile: bool = True
    mu_init: float = 1e-4
    expand: bool = True
    ipopt_options: tuple[tuple[str, object], ...] = ()
    compile_missing: bool = True
    rti_start: bool = True

    def __post_init__(self) -> None:
        if self.method not in ("ipopt", "sqp1"):
            raise MpcError(f"ConvergedSettings.method must be 'ipopt' or 'sqp1', got '{self.method}'")
        if not 1e-12 <= self.tolerance <= 1e-2:
            raise MpcError(f"ConvergedSettings.tolerance must lie in [1e-12, 1e-2], got {self.tolerance}")
        if not (isinstance(self.max_iter, int) and 1 <= self.max_iter <= 10000):
            raise MpcError(f"ConvergedSettings.max_iter must be an integer in [1, 10000], got {self.max_iter!r}")
        if not 1e-12 <= self.mu_init <= 1.0:
            raise MpcError(f"ConvergedSettings.mu_init must lie in [1e-12, 1], got {self.mu_init}")


def system_settings(system: str, **changes) -> ConvergedSettings:
    """The converged NMPC's settings of ``system`` at their measured best (docs/mpc.md, "The converged NMPC").

    The single SMA-spring (and the nozzle, not measured) warm-start with multipliers: 5 Ipopt iterations
    per sample (median) against 10 to 40 from the primal solution alone. On the opposing pair the
    multiplier warm start costs 30 or more iterations per sample and a third of the samples hit the
    iteration limit; from the previous primal solution with Ipopt's own multipliers and ``mu_init``
    1e-3 it converges in 11 to 13. (Measured before the escapes from poor local minima, on a run that sat in
    one: reports/mpc/converged_timing.md is to be regenerated; with the escapes the opposing pair's run
    tracks and needs more iterations per sample.)

    The opposing pair's NLP stays an MX graph (``expand=False``) so that it can be compiled: its generated C
    holds the interval's equations and their derivatives once, looped over the mapped intervals, 2.7 MB
    against 30.6 MB expanded to SX (horizon 20), and gcc ``-O1`` compiles it in 10 s where it had not
    finished the expanded code in ten CPU minutes (``-O0`` compiles the expanded code in 77 s and 4.5 GB
    but runs no faster than the virtual machine). Measured on the known plant (2026-12-17, the nominal task,
    sequences of 40 to 120 samples of the 2 Hz, 1 Hz and step set points, recorded once and replayed to each
    variant; median per sample in Ipopt): compiled MX 83, 76 and 227 ms against 257, 200 and 509 ms for the
    expanded NLP in the virtual machine (2.7 against 6.6 ms per Ipopt iteration; the MX graph in the virtual
    machine as the expanded one; the expanded one compiled at ``-O0`` 239 ms on 2 Hz); ``-O2``/``-O3`` are
    no faster than ``-O1``. The same Ipopt call from the same start gives the same solution (on the 1 Hz
    replay 106 of the 110 calls both solve agree within 3e-7 in every variable, all within 7e-5 in the
    objective, relative, one of them at another point of that objective; the applied powers along the 2 Hz
    replay within 3.3e-5 W) except where Ipopt needs 50 to 100 iterations
    and rounding takes it elsewhere (4 of 155 calls converge in one and reach the iteration limit in the other).
    The single SMA-spring keeps the expanded NLP (compiled as before). The nozzle's stays an MX graph too (its warm
    start the default): gcc -O1 had not compiled its expanded NLP after 15 minutes and 10 GB (session 23's peers).
    """
    base = (ConvergedSettings(warm_start=False, mu_init=1e-3, expand=False) if system == "opposing"
            else ConvergedSettings(expand=False) if system == "nozzle" else ConvergedSettings())
    return replace(base, **changes)


def _outputs_only(function: ca.Function, outputs: tuple[int, ...]) -> ca.Function:
    """``function`` (an SX Function) with only its ``outputs``: MX derivatives of a call are taken of all the
    called function's outputs, so the interval's Jacobian outputs (the RTI's) would bring second and third
    derivatives of the model into the NLP's derivative functions."""
    inputs = function.sx_in()
    results = function.call(inputs)
    return ca.Function(f"{function.name()}_{'_'.join(map(str, outputs))}", inputs, [results[i] for i in outputs],
                       function.name_in(), [function.name_out(i) for i in outputs])


def compiled_nlp(solver: ca.Function, flags: tuple[str, ...] = ("-O1",), build: bool = True) -> str | None:
    """The C code of ``solver``'s NLP functions compiled to a shared library (path), kept in the codegen cache.

    The library's name holds a hash of the generated code: an unchanged problem compiles once per machine
    (gcc ``-O1`` on the exact-Hessian code takes minutes). ``build=False``: the cached library or None.
    """
    import os
    import tempfile
    from pathlib import Path

    from sma_opt.codegen import compile_source, flush_denormals_in

    with tempfile.TemporaryDirectory() as scratch:
        source = Path(scratch) / "nlp.c"
        cwd = os.getcwd()
        try:  # generate_dependencies writes into the working directory
            os.chdir(scratch)
            solver.generate_dependencies("nlp.c")
        finally:
            os.chdir(cwd)
        source.write_text(flush_denormals_in(source.read_text()))  # every NLP function (sma_opt.codegen)
        # named by the code alone: the same NLP under another solver shares it
        library = compile_source(source, "nlp", flags, build=build)
    return None if library is None else str(library)


class ConvergedMPC:
    """NMPC solved to convergence by Ipopt every sample; a controller for :mod:`mpc.harness`.

    Parameters as :class:`mpc.nmpc.NonlinearMPC` (``params``, ``system``, ``metadata``,
    ``power_limits_W``, ``observer``, ``settings``), plus ``solver`` (:class:`ConvergedSettings`).
    ``iterations`` and ``failures`` count Ipopt's iterations and the samples it did not solve (the
    minimum powers are applied then, and the next sample starts cold); ``reseeds`` the samples whose
    solution came from a stall search's restart (:meth:`_recover_stall`).
    """

    def __init__(self, params, system: str, metadata: dict, power_limits_W, observer=None,
                 settings: MpcSettings | None = None, solver: ConvergedSettings | None = None) -> None:
        from sma_opt.statespace.locked import model_class

        self.settings = settings or default_settings(system)
        self.solver_settings = solver or ConvergedSettings()
        self.model = model_class(system)(params, None, dict(metadata))
        self.data = OcpData(self.model, self.settings, power_limits_W)
        self.observer = observer
        self._preview = None
        self.failures = 0
        self.steps = 0
        self.iterations: list[int] = []
        self.params, self.system, self.metadata = params, system, dict(metadata)
        self.reseeds = 0
        self.rti_restarts = 0
        self._rti = None  # the real-time iteration alongside (rti_start), built on the first sample
        self._sample_iterations = 0
        self._since_stall_check = STALL_CHECK_EVERY
        self._candidates = candidate_plans(self.data)
        self._rollout = None  # built on the first stall search (compiled as the RTI's, cached by its code)
        self._build()
        self.reset(np.asarray(self.model.initial_guess(None), dtype=float))

    @property
    def n_wires(self) -> int:
        return self.data.nu

    def _build(self) -> None:
        data, s = self.data, self.settings
        ns, nu, N, d, ny = data.ns, data.nu, s.horizon, s.degree, data.ny
        # MX over the intervals mapped: each interval's equations appear once in the graph (and in the
        # generated code), not N times expanded
        X, Z, U = ca.MX.sym("X", ns, N + 1), ca.MX.sym("Z", ns * d, N), ca.MX.sym("U", nu, N)
        slack = ca.MX.sym("slack", 2)
        x_hat, refs, u_prev = ca.MX.sym("x_hat", ns), ca.MX.sym("refs", ny, N), ca.MX.sym("u_prev", nu)
        t = data.temperature_rows
        residuals = _outputs_only(data.interval, (0,)).map(N)(Z, X[:, :N], U, ca.DM(s.interval_lengths_s).T)
        sigma = _outputs_only(data.state_outputs, (2,)).map(N)(X[:, 1:])
        continuity = Z[ns * (d - 1):, :] - X[:, 1:]
        stress = sigma / 1e8 - slack[0]
        heat = X[t, 1:] / 100.0 - slack[1]
        g = [X[:, 0] - x_hat, ca.vec(residuals), ca.vec(continuity), ca.vec(stress), ca.vec(heat)]
        lbg = [np.zeros(ns), np.zeros(ns * d * N), np.zeros(ns * N), np.full(data.nw * N, -np.inf),
               np.full(len(t) * N, -np.inf)]
        ubg = [np.zeros(ns), np.zeros(ns * d * N), np.zeros(ns * N), np.full(data.nw * N, s.stress_bound_Pa / 1e8),
               np.full(len(t) * N, s.temperature_bound_K / 100.0)]
        w = ca.vertcat(ca.vec(X), ca.vec(Z), ca.vec(U), slack)
        p = ca.vertcat(x_hat, ca.vec(refs), u_prev)
        positions = _outputs_only(data.state_outputs, (0,))
        objective = data.cost(X, U, refs, u_prev, positions) + SLACK_LINEAR * ca.sum1(slack) \
            + 0.5 * SLACK_QUADRATIC * ca.sumsqr(slack)
        c = self.solver_settings
        if c.method == "ipopt":
            options = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": c.tolerance,
                       "ipopt.acceptable_tol": 10 * c.tolerance, "ipopt.max_iter": c.max_iter}
            options["ipopt.mu_init"] = c.mu_init
            if c.warm_start:
                options.update({"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                                "ipopt.warm_start_bound_frac": 1e-9, "ipopt.warm_start_slack_bound_frac": 1e-9,
                                "ipopt.warm_start_slack_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9})
            options.update({f"ipopt.{k}": v for k, v in c.ipopt_options})
        else:
            options = {"max_iter": 1, "qpsol": "qrqp", "convexify_strategy": "regularize", "print_time": False,
                       "print_header": False, "print_iteration": False, "print_status": False, "error_on_fail": False,
                       "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                                         "error_on_fail": False}}
        plugin = "ipopt" if c.method == "ipopt" else "sqpmethod"
        self._solver = ca.nlpsol("nmpc_" + c.method, plugin, {"x": w, "f": objective, "g": ca.vertcat(*g), "p": p},
                                 {**options, "expand": c.expand})
        self.compiled = False
        library = compiled_nlp(self._solver, build=c.compile_missing) if c.compile else None
        if library is not None:
            self._solver = ca.nlpsol("nmpc_" + c.method, plugin, library, options)
            self.compiled = True
        self._n_x, self._n_z = ns * (N + 1), ns * d * N
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._lbw = np.concatenate([np.full(self._n_x + self._n_z, -np.inf), np.tile(data.power_min, N), np.zeros(2)])
        self._ubw = np.concatenate([np.full(self._n_x + self._n_z, np.inf), np.tile(data.power_max, N),
                                    np.full(2, np.inf)])

    def reset(self, state: np.ndarray, powers=None) -> None:
        """Start from a constant plan at ``state`` with ``powers`` (default mid-range); multipliers dropped."""
        N, d = self.settings.horizon, self.settings.degree
        u = 0.5 * (self.data.power_min + self.data.power_max) if powers is None else np.asarray(powers, dtype=float)
        state = np.asarray(state, dtype=float)
        self._w = np.concatenate([np.tile(state, N + 1), np.tile(state, d * N), np.tile(u, N), np.zeros(2)])
        self._lam_x = self._lam_g = None
        self.u_prev = u.copy()
        if getattr(self, "_rti", None) is not None:
            self._rti.reset(state, u)

    def attach(self, observer) -> None:
        """Read the state from ``observer`` from now on and restart at its estimate."""
        self.observer = observer
        self.reset(observer.x[: self.data.ns])

    def set_preview(self, reference_ahead) -> None:
        self._preview = reference_ahead

    def control(self, state: np.ndarray, target) -> np.ndarray:
        """Solve to convergence from ``state``; the first powers (W), remembered as the last applied.

        From the previous solution; then, with ``ConvergedSettings.rti_start``, again from the real-time
        iteration's plan when that is cheaper (:meth:`_from_rti`), and with ``MpcSettings.recover_stalls``
        from a constant-power plan when the solution is stuck (:meth:`_recover_stall`). The solution of
        lowest objective is applied and starts the next sample.
        """
        state = checked_state(state, self.data.ns)
        refs = preview_references(self._preview, target, self.settings)
        p = np.concatenate([state, refs.ravel("F"), self.u_prev])
        args = {"x0": self._w, "p": p, "lbx": self._lbw, "ubx": self._ubw, "lbg": self._lbg, "ubg": self._ubg}
        if self.solver_settings.warm_start and self._lam_x is not None:
            args.update(lam_x0=self._lam_x, lam_g0=self._lam_g)
        self._sample_iterations = 0
        solution = self._solve(args)
        cold = {k: v for k, v in args.items() if k not in ("lam_x0", "lam_g0")}
        if self.solver_settings.rti_start:
            solution = self._from_rti(state, target, refs, cold, solution)
        if self.settings.recover_stalls and solution is not None:
            solution = self._recover_stall(state, refs, cold, solution)
        self.steps += 1
        self.iterations.append(self._sample_iterations)
        if solution is None:
            self.failures += 1
            rti, self._rti = self._rti, None
            self.reset(state)  # the real-time iteration alongside keeps its plan
            self._rti = rti
            powers = self.data.power_min.copy()
        else:
            self._w, self._lam_x, self._lam_g, _ = solution
            nu = self.data.nu
            first = self._n_x + self._n_z
            powers = np.clip(self._w[first:first + nu], self.data.power_min, self.data.power_max)
        self.u_prev = powers.copy()
        return powers

    def _solve(self, args: dict):
        """One call of the NLP solver: ``(w, lam_x, lam_g, objective)``, or None if it did not solve."""
        sol = self._solver(**args)
        stats = self._solver.stats()
        self._sample_iterations += int(stats["iter_count"])
        w = np.array(sol["x"]).ravel()
        solved = stats["success"] or (self.solver_settings.method == "sqp1"
                                      and stats.get("return_status") == "Maximum_Iterations_Exceeded")
        if not solved or not np.all(np.isfinite(w)):
            return None
        return w, np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel(), float(sol["f"])

    def _from_rti(self, state, target, refs, args: dict, solution):
        """The better of ``solution`` (None: not solved) and a solve from the real-time iteration's plan.

        A :class:`mpc.nmpc.NonlinearMPC` on the same problem runs alongside (one Gauss-Newton step per
        sample from its own plan, with its stall search, told the powers this controller applied). Its
        plan's powers are rolled out from ``state`` and priced by the NLP's objective; if that is below
        the solution's (by 0.1 % plus 1e-3, the rollout's accuracy) or the solve from the previous
        solution failed, the NLP is solved again from the rollout and the lower objective is kept
        (``rti_restarts`` counts the restarts kept).
        """
        from mpc.nmpc import NonlinearMPC

        if self._rti is None:
            self._rti = NonlinearMPC(self.params, self.system, self.metadata,
                                     np.column_stack([self.data.power_min, self.data.power_max]),
                                     settings=replace(self.settings, compile=self._compile_helpers()))
            self._rti.reset(self._w[:self.data.ns], self.u_prev)
        rti = self._rti
        rti.u_prev = self.u_prev.copy()
        rti.set_preview(self._preview)
        rti.iterate(state, target)
        start, objective = self._priced_rollout(state, rti.U, refs)
        current = np.inf if solution is None else solution[3]
        if start is None or not (solution is None or objective < current - 1e-3 * (abs(current) + 1.0)):
            return solution
        candidate = self._solve({**args, "x0": start})
        if candidate is None or not candidate[3] < current:
            return solution
        self.rti_restarts += 1
        return candidate

    def _compile_helpers(self) -> bool:
        """Whether the RTI alongside and the rollout are compiled: as the RTI's own (``MpcSettings.compile``, the
        same code and so the same cached libraries as a :class:`mpc.nmpc.NonlinearMPC` of the problem);
        ``ConvergedSettings.compile`` is the NLP's."""
        return bool(self.settings.compile)

    def _priced_rollout(self, state, U, refs):
        """The plan holding ``U`` from ``state``: ``(start w, objective)``, the NLP's objective with the slacks
        its stress and temperature limits need (inf if the rollout is not finite)."""
        from mpc.nmpc import rollout_function
        from sma_opt.codegen import BufferedFunction, compile_function

        data, s = self.data, self.settings
        if self._rollout is None:
            rollout = rollout_function(data)
            self._rollout = BufferedFunction(compile_function(rollout, ("-O2",)) if self._compile_helpers() else rollout)
        X, Z, cost = self._rollout(state, U, refs, self.u_prev)
        X, Z, cost = np.array(X), np.array(Z), float(np.ravel(cost)[0])
        if not (np.isfinite(cost) and np.all(np.isfinite(X)) and np.all(np.isfinite(Z))):
            return None, np.inf
        N = s.horizon
        sigma = np.column_stack([np.array(data.state_outputs(X[:, k + 1])[2]).ravel() for k in range(N)])
        heat = X[data.temperature_rows, 1:]
        slack = np.array([max(0.0, (float(sigma.max()) - s.stress_bound_Pa) / 1e8),
                          max(0.0, (float(heat.max()) - s.temperature_bound_K) / 100.0)])
        objective = cost + SLACK_LINEAR * float(slack.sum()) + 0.5 * SLACK_QUADRATIC * float(slack @ slack)
        return np.concatenate([X.ravel("F"), Z.ravel("F"), U.ravel("F"), slack]), objective

    def _recover_stall(self, state, refs, args: dict, solution):
        """The better of ``solution`` and a restart from a constant-power plan, if the solution is stuck.

        Checked at most every STALL_CHECK_EVERY samples (as the RTI's search): when the solution's plan
        predicts an error above ``stall_error_m`` at the end of the horizon, every candidate of
        :func:`mpc.nmpc.candidate_plans` is rolled out from ``state`` and priced by the NLP's objective
        (the tracking cost plus the slacks its limits need: a hot candidate beyond the limits leads
        Ipopt into a slacked local minimum). If the cheapest is at least 10 % cheaper than the solution,
        the NLP is solved again from it (without multipliers) and the lower objective is kept
        (``reseeds`` counts the restarts kept). All in one sample: this controller is a reference, not
        bounded by the period.
        """
        self._since_stall_check += 1
        if self._since_stall_check < STALL_CHECK_EVERY:
            return solution
        data, N, ns = self.data, self.settings.horizon, self.data.ns
        end = np.array(data.state_outputs(solution[0][ns * N: ns * (N + 1)])[0]).ravel()
        if float(np.linalg.norm(end - refs[:, -1])) <= self.settings.stall_error_m:
            return solution
        self._since_stall_check = 0
        best, best_objective = None, np.inf
        for U in self._candidates:
            start, objective = self._priced_rollout(state, U, refs)
            if objective < best_objective:
                best, best_objective = start, objective
        if best is None or not best_objective < 0.9 * solution[3]:
            return solution
        candidate = self._solve({**args, "x0": best})
        if candidate is None or not candidate[3] < solution[3]:
            return solution
        self.reseeds += 1
        return candidate

    def plan(self) -> dict[str, np.ndarray]:
        """The last solution: ``X`` (ns x N+1), ``U`` (nu x N)."""
        ns, nu, N = self.data.ns, self.data.nu, self.settings.horizon
        first = self._n_x + self._n_z
        return {"X": self._w[: self._n_x].reshape(N + 1, ns).T, "U": self._w[first:first + nu * N].reshape(N, nu).T}

    def __call__(self, target, measured) -> np.ndarray:
        """The harness's controller: the observer's state, the set point (``measured`` is not used)."""
        if self.observer is None:
            raise MpcError("ConvergedMPC needs an observer to read the state from (or call control(state, target))")
        return self.control(self.observer.x[: self.data.ns], target)
