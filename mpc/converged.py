"""The NMPC's problem solved to convergence every sample: Ipopt, warm-started with multipliers, compiled.

The reference of what the real-time iteration (:class:`mpc.nmpc.NonlinearMPC`, one Gauss-Newton
step per sample) gives up. The problem is :meth:`mpc.nmpc.NonlinearMPC.solve_converged`'s (the
same Radau IIA collocation, cost, bounds and slacked stress and temperature limits) built once as a
parametric NLP in the estimate, the set points and the last powers; each sample Ipopt starts from
the previous sample's primal solution and bound and constraint multipliers
(``warm_start_init_point``), its functions generated as C and compiled (gcc -O1, cached by a hash
of the code; ``compile=True``) or run in CasADi's virtual machine (``compile=False``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from mpc.nmpc import SLACK_LINEAR, SLACK_QUADRATIC, MpcError, MpcSettings, OcpData, preview_references, \
    checked_state, default_settings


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
    build (in the virtual machine 5.7 times faster per sample on the single SMA-spring; the generated
    C is the SX code); ``ipopt_options``: further Ipopt options, ``(name, value)`` pairs;
    ``compile_missing=False``: use a compiled library only if the cache has it (else the virtual machine;
    ``compiled`` says which).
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
    1e-3 it converges in 11 to 13.
    """
    base = ConvergedSettings(warm_start=False, mu_init=1e-3) if system == "opposing" else ConvergedSettings()
    return replace(base, **changes)


def compiled_nlp(solver: ca.Function, flags: tuple[str, ...] = ("-O1",), build: bool = True) -> str | None:
    """The C code of ``solver``'s NLP functions compiled to a shared library (path), kept in the codegen cache.

    The library's name holds a hash of the generated code: an unchanged problem compiles once per machine
    (gcc ``-O1`` on the exact-Hessian code takes minutes). ``build=False``: the cached library or None.
    """
    import hashlib
    import os
    import shutil
    import subprocess
    import tempfile
    from pathlib import Path

    from sma_opt.codegen import CodegenError

    compiler = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise CodegenError("no C compiler found (set CC or install gcc) to compile the NLP")
    folder = Path(tempfile.gettempdir()) / "sma_opt_codegen"
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        source = Path(scratch) / "nlp.c"
        cwd = os.getcwd()
        try:  # generate_dependencies writes into the working directory
            os.chdir(scratch)
            solver.generate_dependencies("nlp.c")
        finally:
            os.chdir(cwd)
        digest = hashlib.sha256(source.read_bytes() + " ".join(flags).encode()).hexdigest()[:16]
        library = folder / f"nlp_{digest}.so"  # by the code alone: the same NLP under another solver shares it
        if not library.exists():
            if not build:
                return None
            partial = library.with_suffix(f".{os.getpid()}.tmp")
            done = subprocess.run([compiler, *flags, "-shared", "-fPIC", str(source), "-o", str(partial), "-lm"],
                                  capture_output=True, text=True)
            if done.returncode != 0:
                raise CodegenError(f"compiling {solver.name()} failed:\n{done.stderr[-2000:]}")
            os.replace(partial, library)
    return str(library)


class ConvergedMPC:
    """NMPC solved to convergence by Ipopt every sample; a controller for :mod:`mpc.harness`.

    Parameters as :class:`mpc.nmpc.NonlinearMPC` (``params``, ``system``, ``metadata``,
    ``power_limits_W``, ``observer``, ``settings``), plus ``solver`` (:class:`ConvergedSettings`).
    ``iterations`` and ``failures`` count Ipopt's iterations and the samples it did not solve (the
    minimum powers are applied then, and the next sample starts cold).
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
        residuals = data.interval.map(N)(Z, X[:, :N], U, s.interval_s)[0]
        _, _, sigma, _ = data.state_outputs.map(N)(X[:, 1:])
        continuity = Z[ns * (d - 1):, :] - X[:, 1:]
        stress = sigma / 1e8 - slack[0]
        heat = X[t, 1:] / 100.0 - slack[1]
        g = [X[:, 0] - x_hat, ca.vec(residuals), ca.vec(continuity), ca.vec(stress), ca.vec(heat)]
        lbg = [np.zeros(ns), np.zeros(ns * d * N), np.zeros(ns * N), np.full(data.nw * N, -np.inf),
               np.full(len(t) * N, -np.inf)]
        ubg = [np.zeros(ns), np.zeros(ns * d * N), np.zeros(ns * N), np.full(data.nw * N, s.stress_max_Pa / 1e8),
               np.full(len(t) * N, s.temperature_max_K / 100.0)]
        w = ca.vertcat(ca.vec(X), ca.vec(Z), ca.vec(U), slack)
        p = ca.vertcat(x_hat, ca.vec(refs), u_prev)
        objective = data.cost(X, U, refs, u_prev) + SLACK_LINEAR * ca.sum1(slack) + 0.5 * SLACK_QUADRATIC * ca.sumsqr(slack)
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

    def attach(self, observer) -> None:
        """Read the state from ``observer`` from now on and restart at its estimate."""
        self.observer = observer
        self.reset(observer.x[: self.data.ns])

    def set_preview(self, reference_ahead) -> None:
        self._preview = reference_ahead

    def control(self, state: np.ndarray, target) -> np.ndarray:
        """Solve to convergence from ``state``; the first powers (W), remembered as the last applied."""
        state = checked_state(state, self.data.ns)
        refs = preview_references(self._preview, target, self.settings)
        p = np.concatenate([state, refs.ravel("F"), self.u_prev])
        args = {"x0": self._w, "p": p, "lbx": self._lbw, "ubx": self._ubw, "lbg": self._lbg, "ubg": self._ubg}
        if self.solver_settings.warm_start and self._lam_x is not None:
            args.update(lam_x0=self._lam_x, lam_g0=self._lam_g)
        sol = self._solver(**args)
        stats = self._solver.stats()
        self.steps += 1
        self.iterations.append(int(stats["iter_count"]))
        w = np.array(sol["x"]).ravel()
        solved = stats["success"] or (self.solver_settings.method == "sqp1"
                                      and stats.get("return_status") == "Maximum_Iterations_Exceeded")
        if not solved or not np.all(np.isfinite(w)):
            self.failures += 1
            self.reset(state)
            powers = self.data.power_min.copy()
        else:
            self._w = w
            self._lam_x, self._lam_g = np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()
            nu = self.data.nu
            first = self._n_x + self._n_z
            powers = np.clip(w[first:first + nu], self.data.power_min, self.data.power_max)
        self.u_prev = powers.copy()
        return powers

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
