"""Bat joint design optimisation (dissertation 1.2.5, eqs. 1.23-1.25, Tables 2-3), solved by Ipopt.

Maximise the bending angle theta over the Table 2 variables, subject to

* the kinematics: the wire strain at theta equals eps_SMA (eqs. 1.10-1.13, corrected frame);
* the SMA stress limit over the *whole* contraction path from eps_pre to eps_SMA (eq. 1.24, a
  semi-infinite constraint): discretised at ``theta_k = theta k / N``, k = 1..N, as
  ``M_J(theta_k) + M_G(theta_k) <= sigma_Y,SMA (pi d^2 / 4) arm(theta_k)`` (no division by the
  arm, which vanishes for a wire through the joint's end);
* the joint stress limit ``H_J E theta / (2 c) <= sigma_Y,joint`` (monotone in theta, so the end
  of the path is the worst point);
* Table 2's bounds, and eq. 1.25's fixed values as equal bounds.

The print minimises 1/theta (eq. 1.23); maximising theta has the same optimum and better
scaling. Decision variables are scaled to order one (lengths in mm, E in GPa). Exact first and
second derivatives come from CasADi; Ipopt is multi-started from seeded random points.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from sma_opt.design.forces import gravity_moment, joint_moment, joint_peak_stress, wire_moment_arm
from sma_opt.errors import SmaOptError
from sma_opt.kinematics.joint import wire_span

#: Table 2 names, in order, with the scale from design units to SI.
VARIABLES = ("a", "r_B", "b", "r_H", "c", "L0A", "d_SMA", "eps_SMA", "eps_pre", "E", "B_J", "H_J")
UNITS = {"a": "mm", "r_B": "mm", "b": "mm", "r_H": "mm", "c": "mm", "L0A": "mm", "d_SMA": "mm", "eps_SMA": "1",
         "eps_pre": "1", "E": "MPa", "B_J": "mm", "H_J": "mm"}
_TO_SI = {"mm": 1e-3, "1": 1.0, "MPa": 1e6, "GPa": 1e9}
#: Internal (scaled) unit of each variable.
_SCALED_UNIT = {**UNITS, "E": "GPa"}

#: Table 2 bounds in Table 2 units (E's upper bound "inf" is capped at 1000 GPa).
TABLE_2_BOUNDS = {"a": (0, 5), "r_B": (0, 3), "b": (0, 5), "r_H": (0, 3), "c": (0.5, 10), "L0A": (0, 60),
                  "d_SMA": (0, 0.1), "eps_SMA": (0.02, 0.04), "eps_pre": (0, 0.05), "E": (0, 1e6), "B_J": (0, 3),
                  "H_J": (0, 1)}
#: Eq. 1.25: values fixed by fabrication (Table 2 units).
EQ_1_25_FIXED = {"B_J": 3.0, "H_J": 0.075, "E": 30000.0, "d_SMA": 0.075, "eps_pre": 0.04}
#: Table 3: the dissertation's optimum and as-built values (Table 2 units; None where not given).
TABLE_3_OPTIMUM = {"a": 0, "r_B": 0, "b": 0, "r_H": 0, "c": 7.5, "B_J": 3, "H_J": 0.075, "L0A": 50, "d_SMA": 0.075,
                   "eps_SMA": 0.02, "eps_pre": 0.04, "E": 30000, "theta_deg": 114.9, "R_mm": 3.8}
TABLE_3_AS_BUILT = {"a": 0, "r_B": 0.2, "b": 0, "r_H": 1.2, "c": 8.5, "B_J": 3.5, "H_J": 0.075, "L0A": 60,
                    "d_SMA": 0.075, "eps_SMA": None, "eps_pre": 0.04, "E": 30000, "theta_deg": 80, "R_mm": 6.1}


class DesignError(SmaOptError, ValueError):
    """An ill-posed design problem (bounds, dimensions), named."""


@dataclass(frozen=True)
class BatDesignProblem:
    """The bat joint problem of 1.2.5 with its limits (SI) and options."""

    sma_stress_limit: float = 150e6  # Pa (1.2.5: for many cycles)
    joint_stress_limit: float = 300e6  # Pa
    bounds: dict = field(default_factory=lambda: dict(TABLE_2_BOUNDS))  # Table 2 units
    fixed: dict = field(default_factory=lambda: dict(EQ_1_25_FIXED))  # Table 2 units
    path_points: int = 24
    min_theta_deg: float = 1.0  # a "design" bending less than this is reported as an error
    mass: float = 0.0  # kg, moved structure (gravity term, off by default as in Table 3)
    cg_lever: float = 0.0  # m, x_cg of eq. 1.16
    #: False drops the SMA stress limit (eq. 1.24, g1) and keeps only the joint stress limit (g2): the problem
    #: whose optimum Table 3 prints (see docs/corrections.md, "Table 3").
    enforce_sma_stress: bool = True

    def __post_init__(self) -> None:
        if not self.sma_stress_limit > 0 or not self.joint_stress_limit > 0:
            raise DesignError("stress limits must be positive (Pa)")
        if self.path_points < 2:
            raise DesignError(f"path_points must be at least 2, got {self.path_points}")
        for name, (lo, hi) in self.bounds.items():
            if name not in VARIABLES:
                raise DesignError(f"unknown design variable '{name}'; variables: {', '.join(VARIABLES)}")
            if lo > hi:
                raise DesignError(f"bounds of '{name}' are empty: lower {lo} > upper {hi} {UNITS[name]}")
            if lo < 0:
                raise DesignError(f"'{name}' cannot be negative: lower bound {lo} {UNITS[name]}")
        for name, value in self.fixed.items():
            lo, hi = self.bounds[name]
            if not lo <= value <= hi:
                raise DesignError(f"fixed value {name} = {value} {UNITS[name]} lies outside its bounds [{lo}, {hi}]")
        lo, hi = self.bounds["eps_SMA"]
        pre = self.fixed.get("eps_pre", self.bounds["eps_pre"][1])
        if lo >= pre:
            raise DesignError(f"eps_SMA cannot contract below eps_pre: its lower bound {lo} is not below eps_pre = {pre}")


def _scaled_bounds(problem: BatDesignProblem) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = [], []
    for name in VARIABLES:
        lo, hi = problem.fixed.get(name, None), None
        if lo is None:
            lo, hi = problem.bounds[name]
        else:
            hi = lo
        factor = 1e-3 if name == "E" else 1.0  # MPa -> GPa
        lower.append(lo * factor)
        upper.append(min(hi * factor, 1e3))
    return np.array(lower), np.array(upper)


def _si(x) -> dict:
    """Map the scaled vector to SI values by name."""
    out = {}
    for i, name in enumerate(VARIABLES):
        out[name] = x[i] * _TO_SI[_SCALED_UNIT[name]]
    return out


@dataclass(frozen=True)
class DesignResult:
    """Outcome of a design optimisation (values in Table 2 units, angles in degrees)."""

    theta_deg: float
    R_mm: float
    variables: dict[str, float]
    active_constraints: list[dict]
    status: str
    iterations: int
    solve_time_s: float
    starts: int
    feasible_starts: int
    spread_theta_deg: tuple[float, float]
    kkt_residual: float

    def to_dict(self) -> dict:
        return {"theta_deg": self.theta_deg, "R_mm": self.R_mm, "variables": self.variables,
                "active_constraints": self.active_constraints, "status": self.status, "iterations": self.iterations,
                "solve_time_s": self.solve_time_s, "starts": self.starts, "feasible_starts": self.feasible_starts,
                "spread_theta_deg": list(self.spread_theta_deg), "kkt_residual": self.kkt_residual}


class BatDesignNLP:
    """The discretised NLP, built once; ``solve`` runs Ipopt from given starts."""

    def __init__(self, problem: BatDesignProblem, compiled: bool = False) -> None:
        """``compiled=True`` JIT-compiles the NLP's functions (about a second; pays off for repeated solves)."""
        self.problem = problem
        n = len(VARIABLES)
        x = ca.SX.sym("x", n)
        theta = ca.SX.sym("theta")
        v = _si(x)
        geometry = (v["a"], v["r_B"], v["b"], v["r_H"], v["c"])
        strain = v["eps_pre"] - (wire_span(0.0, *geometry) - wire_span(theta, *geometry)) / v["L0A"]
        constraints, names, lower, upper = [], [], [], []
        constraints.append(100.0 * (strain - v["eps_SMA"]))  # strain in %: order one
        names.append("kinematics: wire strain at theta equals eps_SMA")
        lower.append(0.0)
        upper.append(0.0)
        area = math.pi * v["d_SMA"] ** 2 / 4.0
        scale = problem.sma_stress_limit * math.pi * (0.075e-3) ** 2 / 4.0 * 1e-3  # N m for 1 mm of arm
        for k in range(1, problem.path_points + 1 if problem.enforce_sma_stress else 1):
            theta_k = theta * k / problem.path_points
            moment = joint_moment(theta_k, v["E"], v["B_J"], v["H_J"], v["c"])
            if problem.mass:
                moment = moment + gravity_moment(theta_k, problem.mass, problem.cg_lever)
            supply = problem.sma_stress_limit * area * wire_moment_arm(theta_k, *geometry)
            constraints.append((moment - supply) / scale)
            names.append(f"SMA stress <= {problem.sma_stress_limit / 1e6:g} MPa at {k}/{problem.path_points} of the path")
            lower.append(-ca.inf)
            upper.append(0.0)
        constraints.append(joint_peak_stress(theta, v["E"], v["H_J"], v["c"]) / problem.joint_stress_limit)
        names.append(f"joint stress <= {problem.joint_stress_limit / 1e6:g} MPa")
        lower.append(-ca.inf)
        upper.append(1.0)
        z = ca.vertcat(x, theta)
        g = ca.vertcat(*constraints)
        self.z, self.g, self.names = z, g, names
        self.lbg, self.ubg = np.array(lower), np.array(upper)
        lbx, ubx = _scaled_bounds(problem)
        self.lbx, self.ubx = np.append(lbx, 0.0), np.append(ubx, math.pi)
        objective = -theta
        self.f = objective
        # mu_init 1e-2: the starts are interior and well scaled, so the barrier can start small.
        options = {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10, "constr_viol_tol": 1e-10, "max_iter": 3000,
                             "mu_init": 1e-2},
                   "print_time": False}
        if compiled:
            options.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"], "verbose": False}})
        self.solver = ca.nlpsol("bat_design", "ipopt", {"x": z, "f": objective, "g": g}, options)
        lam_g, lam_x = ca.SX.sym("lam_g", g.numel()), ca.SX.sym("lam_x", z.numel())
        lagrangian_gradient = ca.gradient(objective, z) + ca.mtimes(ca.jacobian(g, z).T, lam_g) + lam_x
        self.kkt = ca.Function("kkt", [z, lam_g, lam_x], [lagrangian_gradient])
        self.functions = ca.Function("bat_functions", [z], [objective, g])
        self.strain_function = ca.Function("bat_strain", [z], [strain])

    def starts(self, count: int, seed: int) -> list[np.ndarray]:
        """Seeded random starts inside the bounds (theta starts small)."""
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(count):
            start = rng.uniform(self.lbx, self.ubx)
            start[-1] = rng.uniform(0.05, 1.0)
            out.append(start)
        return out

    def solve_one(self, start: np.ndarray) -> dict:
        begin = time.perf_counter()
        solution = self.solver(x0=start, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        stats = self.solver.stats()
        z = np.array(solution["x"]).ravel()
        g = np.array(solution["g"]).ravel()
        violation = max(0.0, float(np.max(np.concatenate([self.lbg - g, g - self.ubg, self.lbx - z, z - self.ubx]))))
        return {"z": z, "g": g, "lam_g": np.array(solution["lam_g"]).ravel(), "lam_x": np.array(solution["lam_x"]).ravel(),
                "status": stats["return_status"], "iterations": int(stats["iter_count"]), "success": bool(stats["success"]),
                "violation": violation, "time": time.perf_counter() - begin,
                "evaluation_time": sum(v for k, v in stats.items() if k.startswith("t_wall_nlp_"))}


def solve_bat(problem: BatDesignProblem | None = None, starts: int = 16, seed: int = 1,
              progress: bool = False) -> DesignResult:
    """Solve the bat problem by multi-started Ipopt; the best feasible local optimum is returned.

    ``progress``: a progress bar over the starts (with the estimate of the time left)."""
    from sma_opt.progress import progress as bar

    problem = problem or BatDesignProblem()
    nlp = BatDesignNLP(problem)
    label = "design bat" + ("" if problem.enforce_sma_stress else " (joint stress only)") + ": Ipopt starts"
    runs = [nlp.solve_one(s) for s in bar(nlp.starts(starts, seed), label, "start", progress)]
    feasible = [r for r in runs if r["success"] and r["violation"] < 1e-6]
    if not feasible:
        statuses = sorted({r["status"] for r in runs})
        worst = min(runs, key=lambda r: r["violation"])
        raise DesignError(f"no start converged to a feasible design (Ipopt: {', '.join(statuses)}); smallest violation "
                          f"{worst['violation']:.3g} in '{_most_violated(nlp, worst)}'")
    best = min(feasible, key=lambda r: -r["z"][-1])
    result = _result(nlp, best, runs, feasible)
    if result.theta_deg < problem.min_theta_deg:
        limits = "; ".join(c["constraint"] for c in result.active_constraints) or "none"
        raise DesignError(f"the limits allow no bending worth the name (theta = {result.theta_deg:.3g} deg < "
                          f"min_theta_deg = {problem.min_theta_deg:g}); active: {limits}")
    return result


def _most_violated(nlp: BatDesignNLP, run: dict) -> str:
    excess = np.maximum(nlp.lbg - run["g"], run["g"] - nlp.ubg)
    return nlp.names[int(np.argmax(excess))]


def _result(nlp: BatDesignNLP, best: dict, runs: list[dict], feasible: list[dict]) -> DesignResult:
    z, g = best["z"], best["g"]
    theta = float(z[-1])
    variables = {}
    for i, name in enumerate(VARIABLES):
        value = float(z[i]) * (1e3 if name == "E" else 1.0)
        variables[name] = value
    c_mm = variables["c"]
    active = []
    for i, name in enumerate(nlp.names):
        if i == 0:
            continue
        span = max(1.0, abs(nlp.ubg[i]))
        if abs(g[i] - nlp.ubg[i]) < 1e-6 * span:
            active.append({"constraint": name, "multiplier": float(best["lam_g"][i])})
    for i, name in enumerate(VARIABLES):
        if nlp.lbx[i] == nlp.ubx[i]:
            continue
        for side, bound in (("lower", nlp.lbx[i]), ("upper", nlp.ubx[i])):
            if abs(z[i] - bound) < 1e-7 * max(1.0, abs(bound)):
                active.append({"constraint": f"{name} at its {side} bound ({bound * (1e3 if name == 'E' else 1):g} {UNITS[name]})",
                               "multiplier": float(best["lam_x"][i])})
    kkt = float(np.max(np.abs(np.array(nlp.kkt(z, best["lam_g"], best["lam_x"])))))
    thetas = [math.degrees(r["z"][-1]) for r in feasible]
    return DesignResult(
        theta_deg=math.degrees(theta), R_mm=c_mm / theta if theta > 0 else math.inf, variables=variables,
        active_constraints=active, status=best["status"], iterations=best["iterations"],
        solve_time_s=sum(r["time"] for r in runs), starts=len(runs), feasible_starts=len(feasible),
        spread_theta_deg=(min(thetas), max(thetas)), kkt_residual=kkt)


def predict_bending(variables: dict[str, float]) -> float:
    """Bending angle (degrees) of a joint with Table 2 variables, from the kinematics alone."""
    from sma_opt.kinematics.joint import JointGeometry, bending_angle

    geometry = JointGeometry.from_mm(variables["a"], variables["r_B"], variables["b"], variables["r_H"], variables["c"],
                                     variables["L0A"], variables["eps_pre"])
    return math.degrees(bending_angle(variables["eps_SMA"], geometry))
