"""``sma-opt bench design``: the bat problem, Ipopt with exact derivatives against scipy SLSQP with finite differences.

Both solve the same discretised formulation (:class:`sma_opt.design.bat.BatDesignNLP`), compiled
to C, from the same seeded starts; SLSQP gets the objective and constraints as plain functions
and differentiates them by finite differences (scipy's default). Ipopt's build (JIT compile and
a first solve) is reported separately. Timed per start (median over the
starts); the agreement figure is the largest difference in the optimal bending angle.

The details also say where Ipopt's time goes: iterations per start, the share spent in
the (compiled) NLP functions, and what one Ipopt call costs on a problem it solves in a
single iteration (a 13-variable convex quadratic): the fixed price of a solve.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from sma_opt.bench import BenchResult, machine_info, median_time
from sma_opt.codegen import BufferedFunction, compile_function
from sma_opt.design.bat import BatDesignNLP, BatDesignProblem


def _one_iteration_solve_s(variables: int, repeats: int = 20) -> float:
    """Median wall time (s) of Ipopt, through CasADi, on a convex quadratic in ``variables`` unknowns
    (solved in one iteration): what every solve pays before its iterations."""
    x = ca.SX.sym("x", variables)
    solver = ca.nlpsol("one_iteration", "ipopt", {"x": x, "f": ca.sumsqr(x - 1)},
                       {"ipopt": {"print_level": 0, "sb": "yes"}, "print_time": False})
    return median_time(lambda: solver(x0=np.zeros(variables)), repeats)


def run(repeats: int = 5, seed: int = 1) -> BenchResult:
    begin = time.perf_counter()
    nlp = BatDesignNLP(BatDesignProblem(), compiled=True)
    nlp.solve_one(nlp.starts(1, seed + 1)[0])  # first solve compiles
    build_s = time.perf_counter() - begin
    starts = nlp.starts(repeats, seed)
    functions = BufferedFunction(compile_function(nlp.functions))  # the same compiled formulation for SLSQP

    def objective(z):
        return float(functions(z)[0][0, 0])

    def constraints(z):
        return functions(z)[1].ravel().copy()

    equality = np.isfinite(nlp.lbg) & (nlp.lbg == nlp.ubg)
    scipy_constraints = [
        {"type": "eq", "fun": lambda z: constraints(z)[equality] - nlp.ubg[equality]},
        {"type": "ineq", "fun": lambda z: nlp.ubg[~equality] - constraints(z)[~equality]},
    ]
    bounds = list(zip(nlp.lbx, nlp.ubx))
    ours_times, base_times, ours_theta, base_theta, base_ok = [], [], [], [], []
    iterations, evaluation_times, slsqp_iterations = [], [], []
    for start in starts:
        run_ = nlp.solve_one(start)
        ours_times.append(run_["time"])
        iterations.append(run_["iterations"])
        evaluation_times.append(run_["evaluation_time"])
        ours_theta.append(math.degrees(run_["z"][-1]) if run_["success"] else float("nan"))
        begin = time.perf_counter()
        solution = minimize(objective, start, method="SLSQP", bounds=bounds, constraints=scipy_constraints,
                            options={"maxiter": 1000, "ftol": 1e-10})
        base_times.append(time.perf_counter() - begin)
        slsqp_iterations.append(int(solution.nit))
        g = constraints(solution.x)
        violation = max(0.0, float(np.max(np.concatenate([g - nlp.ubg, nlp.lbg - g]))))
        base_ok.append(bool(solution.success and violation < 1e-6))
        base_theta.append(math.degrees(solution.x[-1]))
    # The same SLSQP fed by CasADi's interpreter instead of compiled code (how a model is often handed to scipy).
    interpreted = nlp.functions
    interp_cons = [
        {"type": "eq", "fun": lambda z: np.array(interpreted(z)[1]).ravel()[equality] - nlp.ubg[equality]},
        {"type": "ineq", "fun": lambda z: nlp.ubg[~equality] - np.array(interpreted(z)[1]).ravel()[~equality]},
    ]
    interp_times = []
    for start in starts:
        begin = time.perf_counter()
        minimize(lambda z: float(interpreted(z)[0]), start, method="SLSQP", bounds=bounds, constraints=interp_cons,
                 options={"maxiter": 1000, "ftol": 1e-10})
        interp_times.append(time.perf_counter() - begin)
    ours_best, base_best = np.nanmax(ours_theta), max(t for t, ok in zip(base_theta, base_ok) if ok) if any(base_ok) else float("nan")
    rows = [{"start": i, "ipopt_s": o, "slsqp_s": b, "ipopt_theta_deg": to, "slsqp_theta_deg": tb, "slsqp_feasible": ok}
            for i, (o, b, to, tb, ok) in enumerate(zip(ours_times, base_times, ours_theta, base_theta, base_ok))]
    return BenchResult(
        name="design",
        ours_s=float(np.median(ours_times)),
        baseline="scipy SLSQP with finite-difference derivatives, same formulation and starts",
        baseline_s=float(np.median(base_times)),
        agreement={"best_theta_diff_deg": abs(ours_best - base_best),
                   "max_theta_diff_deg_per_start": float(np.nanmax(np.abs(np.array(ours_theta) - np.array(base_theta))))},
        rows=rows,
        details={"ipopt_build_and_first_solve_s": build_s,
                 "ipopt_iterations": iterations, "slsqp_iterations": slsqp_iterations,
                 "ipopt_function_evaluations_median_s": float(np.median(evaluation_times)),
                 "ipopt_one_iteration_solve_s": _one_iteration_solve_s(nlp.z.numel()),
                 "slsqp_with_interpreted_functions_median_s": float(np.median(interp_times)),
                 "speedup_vs_slsqp_with_interpreted_functions": float(np.median(interp_times) / np.median(ours_times)), "ipopt_best_theta_deg": ours_best, "slsqp_best_theta_deg": base_best,
                 "slsqp_feasible_starts": int(sum(base_ok)), "starts": len(starts),
                 "targets": {"speedup_at_least": 10.0, "same_optimum": True}, "machine": machine_info()},
    )
