"""Reports of the design problems: JSON, a markdown comparison with the dissertation, figures."""

from __future__ import annotations

import math
import os
from pathlib import Path

from sma_opt.atomic import write_json_atomic
from sma_opt.design.bat import TABLE_3_AS_BUILT, TABLE_3_OPTIMUM, VARIABLES, predict_bending
from sma_opt.kinematics.joint import JointGeometry, wire_strain
from sma_opt.reporting import Comparison, write_report

_BAT_REASONS = {
    "a": "Table 3's wire runs through the joint's fixed end P0 (a = r_B = b = r_H = 0): its moment arm about P0, the "
         "bracket of eq. 1.20, is zero, so no finite wire stress bends the joint and g1 is violated. Moving the fixed "
         "attachment aft along the body gives the wire an arm.",
    "c": "With the joint stress limit g2 active, R = H_J E / (2 sigma_Y,joint) = 3.75 mm in both; c = R theta follows theta.",
    "L0A": "The wire length is at its 60 mm bound: more wire, more contraction for the same 2 % strain change.",
    "eps_SMA": "At its 2 % bound in both.",
}


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}" if abs(value) > 1e-9 else "0"
    return str(value)


def bat_report(result: dict, directory: str | os.PathLike[str]) -> Path:
    """Write reports/design/bat.{json,md} and the figures; returns the markdown path."""
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    table3_kinematic = predict_bending(TABLE_3_OPTIMUM)
    as_built = dict(TABLE_3_AS_BUILT, eps_SMA=0.02)
    as_built_theta = predict_bending(as_built)
    geometry = JointGeometry.from_mm(as_built["a"], as_built["r_B"], as_built["b"], as_built["r_H"], as_built["c"],
                                     as_built["L0A"], as_built["eps_pre"])
    strain_at_80 = float(wire_strain(math.radians(80.0), geometry))
    data = dict(result)
    data["table3"] = {"optimum": TABLE_3_OPTIMUM, "as_built": TABLE_3_AS_BUILT,
                      "table3_optimum_theta_by_kinematics_deg": table3_kinematic,
                      "as_built_predicted_theta_deg": as_built_theta, "as_built_measured_theta_deg": 80.0,
                      "as_built_strain_for_80_deg": strain_at_80}
    write_json_atomic(data, folder / "bat.json")
    rows = []
    for name in VARIABLES:
        ours, theirs = result["variables"][name], TABLE_3_OPTIMUM[name]
        rows.append(Comparison(f"{name} ({'MPa' if name == 'E' else '1' if name.startswith('eps') else 'mm'})",
                               "Table 3", _fmt(theirs), _fmt(ours), _fmt(ours - theirs), _BAT_REASONS.get(name, "fixed by eq. 1.25" if name in ("d_SMA", "eps_pre", "E", "B_J", "H_J") else "")))
    rows.append(Comparison("theta (deg)", "Table 3", "114.9", _fmt(result["theta_deg"]), _fmt(result["theta_deg"] - 114.9),
                           f"114.9 deg is the joint-stress limit 2 c sigma_Y,joint / (H_J E) of c = 7.5 mm; the Table 3 geometry "
                           f"reaches only {table3_kinematic:.1f} deg by its own kinematics (L0A = 50 mm, 4 % to 2 %), and "
                           "violates the SMA stress limit (row a)."))
    rows.append(Comparison("R (mm)", "Table 3", "3.8", _fmt(result["R_mm"]), _fmt(result["R_mm"] - 3.8), "set by the active joint stress limit"))
    rows.append(Comparison("as-built bending (deg)", "Table 3 last column, 1.4.2", "80 (measured)", f"{as_built_theta:.1f} (predicted)",
                           f"{as_built_theta - 80:+.1f}", f"as-built geometry with 4 % to 2 % contraction (eps_SMA as built is not given); "
                           f"80 deg needs the wire to reach {100 * strain_at_80:.2f} % in the model"))
    active = "\n".join(f"- {c['constraint']}: multiplier {c['multiplier']:.4g}" for c in result["active_constraints"])
    intro = (f"Ipopt (exact derivatives through CasADi), {result['starts']} seeded starts, {result['feasible_starts']} feasible, "
             f"all within {result['spread_theta_deg'][0]:.6f}-{result['spread_theta_deg'][1]:.6f} deg; status "
             f"{result['status']}, {result['iterations']} iterations for the best, KKT residual {result['kkt_residual']:.2e}, "
             f"total {result['solve_time_s']:.3f} s. Formulation: `sma_opt/design/bat.py` (path constraint discretised at "
             f"24 points).\n\nActive constraints and bounds (Ipopt multipliers):\n\n{active}\n")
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
