"""The NMPC's optimal control problem in do-mpc, the peer toolkit (benchmark baseline only).

Same model (the locked fit model's right-hand side), horizon, interval, Radau IIA collocation of
degree 2 (one element per interval), weights, power bounds, temperature ceiling and stress
limit (do-mpc's soft nonlinear constraint) as :mod:`mpc.nmpc`; do-mpc solves it to convergence with
Ipopt every step, warm-started from its previous solution. The position cost pairs ``x_k`` with the
set point at ``k h`` for ``k = 1..N`` through a time-varying parameter, as ours does (do-mpc's
stage ``k = 0`` term is a constant). Install with ``pip install do-mpc`` (the ``bench`` extra).
"""

from __future__ import annotations

import numpy as np

from mpc.nmpc import MpcError, OcpData


class DoMpcController:
    """do-mpc's MPC on ``data`` (an :class:`mpc.nmpc.OcpData`); ``control(state, references)`` per step.

    ``best=False``: as do-mpc configures it (Ipopt to 1e-8; do-mpc passes the previous solution and
    multipliers, which Ipopt ignores without ``warm_start_init_point``; the NLP in CasADi's virtual
    machine). ``best=True``: Ipopt warm-started from them (``warm_start_init_point``), ``tolerance``
    (default 1e-6, the converged NMPC's), and with ``compile=True`` the NLP compiled by do-mpc's
    ``compile_nlp`` (gcc -O1); ``compiled`` says whether it was.
    """

    def __init__(self, data: OcpData, best: bool = False, tolerance: float = 1e-6, compile: bool = False,
                 workdir: str | None = None) -> None:
        if not data.settings.uniform_grid:
            raise MpcError("do-mpc takes one step length (t_step): the baseline needs MpcSettings.fine_intervals 0")
        try:
            import do_mpc
        except ImportError:
            raise MpcError("the do-mpc baseline needs do-mpc: pip install 'sma-opt[bench]'") from None
        import casadi as ca

        s, ns, nu, ny = data.settings, data.ns, data.nu, data.ny
        if s.degree != 2:
            raise MpcError("the do-mpc baseline is set up for Radau collocation of degree 2")
        model = do_mpc.model.Model("continuous", "SX")
        x = model.set_variable("_x", "x", (ns, 1))
        u = model.set_variable("_u", "u", (nu, 1))
        ref = model.set_variable("_tvp", "ref", (ny, 1))
        model.set_rhs("x", data.model.rhs(x, u))
        y, _, sigma, _ = data.state_outputs(x)
        model.set_expression("position_error", ca.sumsqr(y - ref))
        model.set_expression("stress", sigma / 1e8)
        model.set_expression("power", ca.sumsqr(u))
        model.setup()
        wy, wdu, wu = data.weights()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = s.horizon
        mpc.settings.t_step = s.interval_s
        mpc.settings.state_discretization = "collocation"
        mpc.settings.collocation_type = "radau"
        mpc.settings.collocation_deg = 2
        mpc.settings.collocation_ni = 1
        mpc.settings.store_full_solution = False
        options = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.tol": 1e-8}
        if best:
            options.update({"ipopt.tol": tolerance, "ipopt.acceptable_tol": 10 * tolerance,
                            "ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                            "ipopt.warm_start_bound_frac": 1e-9, "ipopt.warm_start_slack_bound_frac": 1e-9,
                            "ipopt.warm_start_slack_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9,
                            "ipopt.mu_init": 1e-4})
        mpc.settings.nlpsol_opts = options
        mpc.set_objective(lterm=0.5 * (wy * model.aux["position_error"] + wu * model.aux["power"]),
                          mterm=0.5 * wy * model.aux["position_error"])
        mpc.set_rterm(u=0.5 * wdu)
        mpc.bounds["lower", "_u", "u"] = data.power_min
        mpc.bounds["upper", "_u", "u"] = data.power_max
        upper = np.full(ns, np.inf)
        upper[data.temperature_rows] = s.temperature_bound_K
        mpc.bounds["upper", "_x", "x"] = upper
        mpc.set_nl_cons("stress", model.aux["stress"], ub=s.stress_bound_Pa / 1e8, soft_constraint=True,
                        penalty_term_cons=1e4)
        self._references = np.zeros((ny, s.horizon + 1))
        template = mpc.get_tvp_template()

        def tvp(t_now):
            for k in range(s.horizon + 1):
                template["_tvp", k, "ref"] = self._references[:, k]
            return template

        mpc.set_tvp_fun(tvp)
        mpc.setup()
        self.compiled = False
        if best and compile:
            import os
            import tempfile

            folder = workdir or tempfile.mkdtemp(prefix="dompc_nlp_")
            cwd = os.getcwd()
            import do_mpc.optimizer

            if not hasattr(do_mpc.optimizer, "nlpsol"):  # do-mpc 5.1.2's compile_nlp calls nlpsol without importing it
                do_mpc.optimizer.nlpsol = ca.nlpsol
            try:  # compile_nlp writes the C file and library into the working directory
                os.chdir(folder)
                # the library by its absolute name: a second one loaded by the same relative name ("nlp.so") would be
                # the first one again (the loader's cache), and an NLP of another size fails on its first call
                mpc.compile_nlp(overwrite=True, libname=os.path.join(os.getcwd(), "nlp.so"))
                self.compiled = True
            finally:
                os.chdir(cwd)
        self._mpc, self.data = mpc, data
        self._started = False

    def control(self, state: np.ndarray, references: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """Powers (W) now; ``references``: the set points at ``h, 2h, ..., N h`` (``ny x N``)."""
        self._references[:, 1:] = references
        self._references[:, 0] = references[:, 0]
        if not self._started:
            self._mpc.x0 = state
            self._mpc.u0 = u_prev
            self._mpc.set_initial_guess()
            self._started = True
        return np.array(self._mpc.make_step(np.asarray(state, dtype=float))).ravel()
