"""Reports of the design problems: JSON, a markdown comparison with the dissertation, figures."""

from __future__ import annotations

import math
import os
from pathlib import Path

from sma_opt.atomic import write_json_atomic
from sma_opt.design.bat import (EQ_1_25_FIXED, TABLE_3_AS_BUILT, TABLE_3_OPTIMUM, UNITS, VARIABLES, BatDesignProblem,
                                predict_bending, solve_bat)
from sma_opt.design.forces import joint_peak_stress
from sma_opt.kinematics.joint import JointGeometry, wire_strain
from sma_opt.reporting import Comparison, write_report

_BAT_REASONS = {
    "a": "Table 3's wire runs through the joint's fixed end P0 (a = r_B = b = r_H = 0): its moment arm about P0, the "
         "bracket of eq. 1.20, is zero, so no finite wire stress bends the joint and g1 is violated. Moving the fixed "
         "attachment aft along the body gives the wire an arm.",
    "c": "With the joint stress limit g2 active, R = H_J E / (2 sigma_Y,joint) in both; c = R theta follows theta "
         "(Table 3's 7.5 is the joint-stress-only optimum, see the table above).",
    "L0A": "At its {L0A_max:g} mm bound here and in the joint-stress-only optimum that reproduces Table 3's theta: more wire, more "
           "contraction for the same strain change. Table 3's 50 is a misprint (see theta).",
    "eps_SMA": "At its 2 % bound in both.",
}


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}" if abs(value) > 1e-9 else "0"
    return str(value)


def table3_reproduction(starts: int = 16, seed: int = 1, progress: bool = False) -> dict:
    """Solve the bat problem with the joint stress limit only (g1 dropped): the problem whose optimum Table 3 prints.

    Returns theta_deg, c, L0A (mm), R_mm, every variable (Table 2 units), the active constraints and Ipopt's status.
    ``progress``: a progress bar over the starts.
    """
    variant = solve_bat(BatDesignProblem(enforce_sma_stress=False), starts=starts, seed=seed, progress=progress)
    v = variant.variables
    return {"problem": "joint stress limit only (SMA stress limit g1 not enforced), Table 2 bounds, eq. 1.25 fixed values",
            "theta_deg": variant.theta_deg, "c": v["c"], "L0A": v["L0A"], "R_mm": variant.R_mm, "variables": v,
            "active_constraints": variant.active_constraints, "status": variant.status,
            "spread_theta_deg": list(variant.spread_theta_deg), "starts": variant.starts,
            "feasible_starts": variant.feasible_starts}


def variable_table(variables: dict[str, float | None]) -> list[str]:
    """The design variables as aligned lines ``name  value  unit`` (Table 2 units: mm, MPa, strains as fractions),
    under a header; "-" for a variable that does not apply (None)."""
    shown = {name: "-" if value is None else "0" if abs(value) < 1e-9 else f"{value:.6g}" for name, value in variables.items()}
    width = max(len(v) for v in shown.values())
    unit_names = {"1": "1 (fraction)"}
    lines = [f"  {'variable':8s} {'value':>{width}s}  unit"]
    lines += [f"  {name:8s} {value:>{width}s}  {'' if variables[name] is None else unit_names.get(UNITS[name], UNITS[name])}"
              for name, value in shown.items()]
    return [line.rstrip() for line in lines]


def bat_report(result: dict, directory: str | os.PathLike[str], reproduction: dict | None = None) -> Path:
    """Write reports/design/bat.{json,md} and the figures; returns the markdown path.

    ``result``: the faithful optimum (``solve_bat().to_dict()``); ``reproduction``: the joint-stress-only
    optimum (``table3_reproduction()``, solved here when not given), shown beside Table 3.
    """
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    reproduction = reproduction or table3_reproduction()
    problem = BatDesignProblem()
    modulus, height = EQ_1_25_FIXED["E"] * 1e6, EQ_1_25_FIXED["H_J"] * 1e-3  # Pa, m
    table3_kinematic = predict_bending(TABLE_3_OPTIMUM)
    table3_at_60 = dict(TABLE_3_OPTIMUM, L0A=problem.bounds["L0A"][1])
    table3_at_60_theta = predict_bending(table3_at_60)
    table3_at_60_stress = float(joint_peak_stress(math.radians(table3_at_60_theta), modulus, height,
                                                  TABLE_3_OPTIMUM["c"] * 1e-3))
    limit_of_c75 = math.degrees(2.0 * TABLE_3_OPTIMUM["c"] * 1e-3 * problem.joint_stress_limit / (height * modulus))
    as_built = dict(TABLE_3_AS_BUILT, eps_SMA=0.02)
    as_built_theta = predict_bending(as_built)
    geometry = JointGeometry.from_mm(as_built["a"], as_built["r_B"], as_built["b"], as_built["r_H"], as_built["c"],
                                     as_built["L0A"], as_built["eps_pre"])
    strain_at_80 = float(wire_strain(math.radians(80.0), geometry))
    data = dict(result)
    data["table3"] = {"optimum": TABLE_3_OPTIMUM, "as_built": TABLE_3_AS_BUILT,
                      "table3_optimum_theta_by_kinematics_deg": table3_kinematic,
                      "table3_geometry_at_L0A_60_theta_deg": table3_at_60_theta,
                      "table3_geometry_at_L0A_60_joint_stress_MPa": table3_at_60_stress / 1e6,
                      "joint_stress_limit_theta_of_c_7p5_deg": limit_of_c75,
                      "table3_reproduction": reproduction,
                      "as_built_predicted_theta_deg": as_built_theta, "as_built_measured_theta_deg": 80.0,
                      "as_built_strain_for_80_deg": strain_at_80}
    write_json_atomic(data, folder / "bat.json")
    rep = reproduction
    rows = []
    for name in VARIABLES:
        ours, theirs = result["variables"][name], TABLE_3_OPTIMUM[name]
        rows.append(Comparison(f"{name} ({'MPa' if name == 'E' else '1' if name.startswith('eps') else 'mm'})",
                               "Table 3", _fmt(theirs), _fmt(ours), _fmt(ours - theirs), _BAT_REASONS.get(name, "fixed by eq. 1.25" if name in ("d_SMA", "eps_pre", "E", "B_J", "H_J") else "")
                               .format(L0A_max=problem.bounds["L0A"][1])))
    rows.append(Comparison("theta (deg)", "Table 3", "114.9", _fmt(result["theta_deg"]), _fmt(result["theta_deg"] - 114.9),
                           f"114.9 deg is the optimum of the problem with the joint stress limit only and L0A at its "
                           f"{rep['L0A']:.0f} mm bound: {rep['theta_deg']:.3f} deg, c = {rep['c']:.3f} mm, R = "
                           f"{rep['R_mm']:.3f} mm (table above). It is not the joint-stress limit of c = 7.5 mm, which is "
                           f"{limit_of_c75:.2f} deg; c = 7.5 mm with L0A = {table3_at_60['L0A']:.0f} mm bends "
                           f"{table3_at_60_theta:.2f} deg and breaks that limit ({table3_at_60_stress / 1e6:.1f} MPa), and with "
                           f"Table 3's L0A = 50 mm it reaches only {table3_kinematic:.1f} deg, so 50 is a misprint. With the SMA "
                           "stress limit enforced (row a) the optimum is ours."))
    rows.append(Comparison("R (mm)", "Table 3", "3.8", _fmt(result["R_mm"]), _fmt(result["R_mm"] - 3.8),
                           f"set by the active joint stress limit (joint-stress-only optimum: {rep['R_mm']:.3f} mm)"))
    rows.append(Comparison("as-built bending (deg)", "Table 3 last column, 1.4.2", "80 (measured)", f"{as_built_theta:.1f} (predicted)",
                           f"{as_built_theta - 80:+.1f}", f"as-built geometry with 4 % to 2 % contraction (eps_SMA as built is not given); "
                           f"80 deg needs the wire to reach {100 * strain_at_80:.2f} % in the model"))
    active = "\n".join(f"- {c['constraint']}: multiplier {c['multiplier']:.4g}" for c in result["active_constraints"])
    rep_active = "; ".join(c["constraint"] for c in rep["active_constraints"])
    side_by_side = ["| quantity | Table 3 | joint stress limit only (ours) | both limits (ours, faithful) |", "|---|---|---|---|"]
    for label, key, theirs in (("theta (deg)", "theta_deg", TABLE_3_OPTIMUM["theta_deg"]), ("R (mm)", "R_mm", TABLE_3_OPTIMUM["R_mm"])):
        side_by_side.append(f"| {label} | {_fmt(theirs)} | {rep[key]:.3f} | {result[key]:.3f} |")
    for name in ("a", "r_B", "b", "r_H", "c", "L0A", "eps_SMA"):
        unit = "1" if name.startswith("eps") else "mm"
        side_by_side.append(f"| {name} ({unit}) | {_fmt(TABLE_3_OPTIMUM[name])} | {_fmt(rep['variables'][name])} | "
                            f"{_fmt(result['variables'][name])} |")
    intro = (f"Ipopt (exact derivatives through CasADi), {result['starts']} seeded starts, {result['feasible_starts']} feasible, "
             f"all within {result['spread_theta_deg'][0]:.6f}-{result['spread_theta_deg'][1]:.6f} deg; status "
             f"{result['status']}, {result['iterations']} iterations for the best, KKT residual {result['kkt_residual']:.2e}, "
             f"total {result['solve_time_s']:.3f} s. Formulation: `sma_opt/design/bat.py` (path constraint discretised at "
             f"{problem.path_points} points).\n\nActive constraints and bounds (Ipopt multipliers):\n\n{active}\n\n"
             "## Table 3 reproduced: the joint stress limit only\n\n"
             "Dropping the SMA stress limit g1 (`BatDesignProblem(enforce_sma_stress=False)`) and keeping the joint stress "
             f"limit gives Table 3's optimum ({rep['feasible_starts']} of {rep['starts']} starts feasible, all within "
             f"{rep['spread_theta_deg'][0]:.6f}-{rep['spread_theta_deg'][1]:.6f} deg, {rep['status']}; active: {rep_active}). "
             "Table 3 cannot have enforced g1: with a = r_B = 0 the wire's line passes through the joint's fixed end P0, "
             "so the wire has no moment arm about P0 and no finite stress bends the joint. The faithful problem (both "
             "limits) moves the fixed attachment aft (a > 0) to give the wire an arm.\n\n"
             + "\n".join(side_by_side) + "\n\n## The faithful optimum against Table 3\n")
    _plot_joint(result["variables"], result["theta_deg"], folder / "bat_joint.png", "bat joint at the optimum")
    path = folder / "bat.md"
    write_report(path, "Bat joint design (1.2.5) against Table 3", intro, rows, ["bat_joint.png"])
    return path


def nozzle_report(result: dict, directory: str | os.PathLike[str]) -> Path:
    """Write reports/design/nozzle.{json,md} and the figure; returns the markdown path."""
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    write_json_atomic(result, folder / "nozzle.json")
    v = result["variables"]
    rows = [
        Comparison("Table 1 joint, contraction 4 % to 1 % (deg)", "1.2.1, Fig. 19; 1.4.1", "about 25 (first-order model)",
                   f"{result['table1_theta_deg']:.1f}", f"{result['table1_theta_deg'] - 25:+.1f}",
                   "corrected moving frame (eq. 1.8); the printed frame gives 37.3 deg"),
        Comparison("Table 1 joint, measured (deg)", "1.4.1, Fig. 20", "16", f"{result['table1_theta_deg']:.1f}",
                   f"{result['table1_theta_deg'] - 16:+.1f}", "the kinematics ignore axial compression and the opposing wires (1.2.1)"),
        Comparison("designed joint: wire length L0A (mm)", "ours", "26 (Table 1)", _fmt(v["L0A"]), _fmt(v["L0A"] - 26),
                   "shortest wire meeting 15 deg with 4 % to 2 % contraction and 150 MPa"),
        Comparison("designed joint: joint length c (mm)", "ours", "15 (Table 1)", _fmt(v["c"]), _fmt(v["c"] - 15),
                   "a shorter joint needs less contraction for the same angle, but more force"),
        Comparison("designed joint: a, b (mm)", "ours", "0.5, 4.0 (Table 1)", f"{_fmt(v['a'])}, {_fmt(v['b'])}", "",
                   "attachments as close to the joint as possible (as the 1.2.3.1 parameter study suggests)"),
        Comparison("peak SMA stress (MPa)", "ours", "-", _fmt(result["peak_sma_stress_MPa"]), "", "the stress limit is active"),
    ]
    active = "\n".join(f"- {c['constraint']}: multiplier {c['multiplier']:.4g}" for c in result["active_constraints"])
    intro = (f"{result['objective']}; formulation in `sma_opt/design/nozzle.py`. Ipopt, {result['starts']} starts, "
             f"{result['feasible_starts']} feasible; status {result['status']}, {result['iterations']} iterations.\n\n"
             f"Active constraints and bounds:\n\n{active}\n")
    plot_vars = {**v, "c": v["c"], "E": None}
    _plot_joint(plot_vars, result["theta_deg"], folder / "nozzle_joint.png", "nozzle joint, designed (15 deg)")
    path = folder / "nozzle.md"
    write_report(path, "Nozzle joint (1.2.1, Table 1): prediction and design", intro, rows, ["nozzle_joint.png"])
    return path


def _plot_joint(variables: dict, theta_deg: float, path: Path, title: str) -> None:
    import casadi as ca
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sma_opt.kinematics.joint import joint_points
    from sma_opt.plotting.save import save_figure

    a, rb, b, rh, c = (variables[k] for k in ("a", "r_B", "b", "r_H", "c"))
    theta_sym, length_sym = ca.SX.sym("theta"), ca.SX.sym("length")
    points = ca.Function("points", [theta_sym, length_sym], list(joint_points(theta_sym, a, rb, b, rh, length_sym)))
    fig, ax = plt.subplots(figsize=(7, 5))
    for angle, style, label in ((0.0, "--", "straight"), (math.radians(theta_deg), "-", f"bent {theta_deg:.1f} deg")):
        # the arc drawn point by point: a fraction t of the joint, bent by t * angle
        arc = np.array([np.array(points(angle * t, c * t)[1]).ravel() for t in np.linspace(0, 1, 60)])
        p1, _, p3 = (np.array(p).ravel() for p in points(angle, c))
        ax.plot(arc[:, 0], arc[:, 1], "k" + style, lw=2, label=f"joint, {label}")
        ax.plot([p1[0], p3[0]], [p1[1], p3[1]], "r" + style, label=f"wire, {label}")
        ax.plot(*p1, "ro")
        ax.plot(*p3, "go")
    ax.set(xlabel="x (mm)", ylabel="y (mm)", title=title, aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
