"""Smart Inhaler nozzle joint (1.2.1, Table 1, Fig. 19-20): prediction and a design problem.

Prediction: the Table 1 joint's bending for a contraction from 4 % to 1 % (uniform arc,
corrected frame): 22.2 degrees.

Design problem (ours; the dissertation sized the nozzle by the kinematics alone). Streamlining
puts both attachments on the 3.2 mm tube surface, ``r_B = r_H = 1.6 mm``. Find the shortest wire
(``L0A``; every mm of wire costs heating power) that bends the joint by the 15 degree objective
while contracting from ``eps_pre = 4 %`` to no less than ``eps_min = 2 %`` (keeping margin: the
measured wires end near 2 %, 2.1.4.3), with the wire stress over the whole path below 150 MPa.
Variables ``a, b, c, L0A``; the joint's bending stiffness is ``EI / c`` with the Viton tube's EI of
the ``furst2012_nozzle`` set (an estimate) and each actuator has two strands of 50 um wire. As in
1.2.1 the opposing wires are ignored.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from sma_opt.design.bat import DesignError
from sma_opt.design.forces import wire_moment_arm
from sma_opt.kinematics.joint import NOZZLE_TABLE_1, bending_angle, wire_span


def table1_bending_deg(strain_from: float = 0.04, strain_to: float = 0.01) -> float:
    """Bending (degrees) of the Table 1 joint when the wire contracts from ``strain_from`` to ``strain_to``."""
    geometry = NOZZLE_TABLE_1
    if strain_from != geometry.pre_strain:
        from dataclasses import replace

        geometry = replace(geometry, pre_strain=strain_from)
    return math.degrees(bending_angle(strain_to, geometry))


@dataclass(frozen=True)
class NozzleDesignProblem:
    """Limits and fixed values of the nozzle design problem (SI)."""

    objective_deg: float = 15.0
    radius: float = 1.6e-3  # m, tube surface (r_B = r_H)
    pre_strain: float = 0.04
    min_strain: float = 0.02
    sma_stress_limit: float = 150e6  # Pa
    wire_diameter: float = 50e-6  # m
    strands: int = 2
    bending_rigidity: float = 1.87e-3 * 15e-3  # N m^2 (EI of the Viton tube, furst2012_nozzle)
    bounds_mm: tuple = (("a", 0.0, 5.0), ("b", 0.0, 5.0), ("c", 5.0, 20.0), ("L0A", 5.0, 60.0))
    path_points: int = 16

    def __post_init__(self) -> None:
        if not (0 < self.objective_deg < 90):
            raise DesignError(f"objective_deg must lie in (0, 90) degrees, got {self.objective_deg}")
        if not (0 <= self.min_strain < self.pre_strain <= 0.1):
            raise DesignError(f"need 0 <= min_strain < pre_strain <= 0.1, got {self.min_strain} and {self.pre_strain}")
        for name, lo, hi in self.bounds_mm:
            if lo < 0 or lo > hi:
                raise DesignError(f"bounds of '{name}' must satisfy 0 <= lower <= upper, got [{lo}, {hi}] mm")


def solve_nozzle(problem: NozzleDesignProblem | None = None, starts: int = 12, seed: int = 3,
                 progress: bool = False) -> dict:
    """Minimise the wire length of the nozzle joint; returns a JSON-ready dict (lengths in mm).

    ``progress``: a progress bar over the Ipopt starts (with the estimate of the time left)."""
    from sma_opt.progress import progress as bar

    problem = problem or NozzleDesignProblem()
    names = [b[0] for b in problem.bounds_mm]
    lbx = np.array([b[1] for b in problem.bounds_mm])
    ubx = np.array([b[2] for b in problem.bounds_mm])
    x = ca.SX.sym("x", 4)  # mm
    a, b, c, length = (x[i] * 1e-3 for i in range(4))
    theta = math.radians(problem.objective_deg)
    r = problem.radius
    geometry = (a, r, b, r, c)
    strain = problem.pre_strain - (wire_span(0.0, *geometry) - wire_span(theta, *geometry)) / length
    area = problem.strands * math.pi * problem.wire_diameter**2 / 4.0
    g, lbg, ubg, labels = [100.0 * (strain - problem.min_strain)], [0.0], [ca.inf], [f"wire strain at {problem.objective_deg:g} degrees >= {problem.min_strain:g}"]
    scale = problem.sma_stress_limit * area * 1e-3
    for k in range(1, problem.path_points + 1):
        theta_k = theta * k / problem.path_points
        moment = problem.bending_rigidity * theta_k / c
        g.append((moment - problem.sma_stress_limit * area * wire_moment_arm(theta_k, *geometry)) / scale)
        lbg.append(-ca.inf)
        ubg.append(0.0)
        labels.append(f"SMA stress <= {problem.sma_stress_limit / 1e6:g} MPa at {k}/{problem.path_points} of the path")
    peak_stress = ca.mmax(ca.vertcat(*[problem.bending_rigidity * (theta * k / problem.path_points) / c
                                        / wire_moment_arm(theta * k / problem.path_points, *geometry) / area
                                        for k in range(1, problem.path_points + 1)]))
    solver = ca.nlpsol("nozzle_design", "ipopt", {"x": x, "f": x[3], "g": ca.vertcat(*g)},
                       {"ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10, "constr_viol_tol": 1e-10}, "print_time": False})
    evaluate = ca.Function("nozzle_outputs", [x], [strain, peak_stress])
    rng = np.random.default_rng(seed)
    begin = time.perf_counter()
    best = None
    feasible = 0
    for _ in bar(range(starts), "design nozzle: Ipopt starts", "start", progress):
        solution = solver(x0=rng.uniform(lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        gv = np.array(solution["g"]).ravel()
        violation = max(0.0, float(np.max(np.concatenate([np.array(lbg) - gv, gv - np.array(ubg)]))))
        if stats["success"] and violation < 1e-6:
            feasible += 1
            if best is None or float(solution["f"]) < float(best[0]["f"]):
                best = (solution, stats)
    if best is None:
        raise DesignError("no start met the 15 degree objective within the stress and strain limits; "
                          "relax min_strain, the stress limit or the bounds")
    solution, stats = best
    xs = np.array(solution["x"]).ravel()
    strain_at, peak = (float(v) for v in evaluate(xs))
    gv = np.array(solution["g"]).ravel()
    active = [{"constraint": labels[i], "multiplier": float(np.array(solution["lam_g"]).ravel()[i])}
              for i in range(len(labels)) if abs(gv[i] - (lbg[i] if i == 0 else ubg[i])) < 1e-6]
    lam_x = np.array(solution["lam_x"]).ravel()
    for i, name in enumerate(names):
        for side, bound in (("lower", lbx[i]), ("upper", ubx[i])):
            if abs(xs[i] - bound) < 1e-7 * max(1.0, bound):
                active.append({"constraint": f"{name} at its {side} bound ({bound:g} mm)", "multiplier": float(lam_x[i])})
    return {"objective": f"minimise L0A with theta = {problem.objective_deg:g} deg, r_B = r_H = {problem.radius * 1e3:g} mm",
            # Table 2 names; E, B_J, H_J describe a rectangular ribbon and do not apply to the Viton tube
            "variables": {**dict(zip(names, map(float, xs))), "r_B": problem.radius * 1e3, "r_H": problem.radius * 1e3,
                          "d_SMA": problem.wire_diameter * 1e3, "eps_SMA": strain_at, "eps_pre": problem.pre_strain,
                          "E": None, "B_J": None, "H_J": None},
            "joint_bending_rigidity_N_m2": problem.bending_rigidity,
            "theta_deg": problem.objective_deg, "R_mm": float(xs[2]) / theta, "peak_sma_stress_MPa": peak / 1e6,
            "active_constraints": active, "status": stats["return_status"], "iterations": int(stats["iter_count"]),
            "solve_time_s": time.perf_counter() - begin, "starts": starts, "feasible_starts": feasible,
            "table1_theta_deg": table1_bending_deg(), "measured_theta_deg": 16.0}
