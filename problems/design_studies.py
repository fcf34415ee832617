"""Joint parameter studies (1.2.3.1, Fig. 15-18) and the bat Pareto front: regenerates reports/design/studies/.

Parameter study (L0A = 50 mm, eps_pre = 4 %, as in 1.2.3.1): bending angle and radius of curvature
against the wire strain, the moving attachment b, the joint length c and the radial attachment r_H,
one at a time around a base geometry (the text does not list its base values; ours: a = 0,
r_B = 0, b = 0, r_H = 1 mm, c = 7.5 mm, strain 2 %). Pareto front: the bat problem's optimal
bending against the SMA stress limit (joint limit 300 MPa).

Run: ``python problems/design_studies.py`` (about ten seconds).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from sma_opt.atomic import write_text_atomic
from sma_opt.design.bat import BatDesignProblem, DesignError, solve_bat
from sma_opt.kinematics.joint import JointGeometry, bending_angle
from sma_opt.plotting.save import save_figure
from sma_opt.reporting import Comparison, comparison_table

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "design" / "studies"
BASE = {"a": 0.0, "r_B": 0.0, "b": 0.0, "r_H": 1.0, "c": 7.5, "L0A": 50.0, "eps_pre": 0.04, "eps": 0.02}
SWEEPS = {"eps": np.linspace(0.02, 0.04, 21), "b": np.linspace(0.0, 5.0, 21), "c": np.linspace(0.5, 10.0, 20),
          "r_H": np.linspace(0.0, 1.0, 21)}
FIGURES = {"eps": "Fig. 15", "b": "Fig. 16", "c": "Fig. 17", "r_H": "Fig. 18"}


def bend(values: dict) -> tuple[float, float]:
    """Bending (deg) and radius (mm); NaN where the strain cannot be reached within 180 degrees."""
    geometry = JointGeometry.from_mm(values["a"], values["r_B"], values["b"], values["r_H"], values["c"], values["L0A"],
                                     values["eps_pre"])
    try:
        theta = bending_angle(values["eps"], geometry)
    except ValueError:
        return float("nan"), float("nan")
    return math.degrees(theta), (values["c"] / theta if theta > 0 else math.inf)


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 4, figsize=(16, 7))
    sweeps = {}
    for col, (name, values) in enumerate(SWEEPS.items()):
        rows = [(v, *bend({**BASE, name: float(v)})) for v in values]
        df = pd.DataFrame(rows, columns=[name, "theta_deg", "R_mm"])
        sweeps[name] = df
        write_text_atomic(df.to_csv(index=False, float_format="%.8g"), REPORT_DIR / f"sweep_{name}.csv")
        x = 100 * df[name] if name == "eps" else df[name]
        axes[0, col].plot(x, df.theta_deg)
        axes[1, col].plot(x, df.R_mm.replace(math.inf, np.nan))
        label = "SMA strain (%)" if name == "eps" else f"{name} (mm)"
        axes[0, col].set(title=f"{FIGURES[name]}: sweep of {name}", ylabel="bending angle (deg)")
        axes[1, col].set(xlabel=label, ylabel="radius of curvature (mm)", yscale="log")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, REPORT_DIR / "parameter_study.png")

    limits = np.linspace(50e6, 400e6, 15)
    pareto = []
    for limit in limits:
        try:
            result = solve_bat(BatDesignProblem(sma_stress_limit=float(limit)), starts=6, seed=11)
            pareto.append((limit / 1e6, result.theta_deg, result.R_mm, result.variables["a"], result.variables["c"]))
        except DesignError as exc:
            pareto.append((limit / 1e6, float("nan"), float("nan"), float("nan"), float("nan")))
            print(f"{limit / 1e6:.0f} MPa: {exc}")
    front = pd.DataFrame(pareto, columns=["sma_stress_limit_MPa", "theta_deg", "R_mm", "a_mm", "c_mm"])
    write_text_atomic(front.to_csv(index=False, float_format="%.8g"), REPORT_DIR / "pareto_bat.csv")
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(front.sma_stress_limit_MPa, front.theta_deg, "o-")
    ax.axvline(150, color="gray", ls="--", label="150 MPa (1.2.5)")
    ax.set(xlabel="peak SMA stress allowed (MPa)", ylabel="optimal bending (deg)", title="bat joint: bending against SMA stress")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, REPORT_DIR / "pareto_bat.png")

    eps = sweeps["eps"]
    r_h = sweeps["r_H"]
    b = sweeps["b"]
    c = sweeps["c"]
    reach = c.dropna()
    rows = [
        Comparison("bending at 4 % strain (deg)", "Fig. 15", "0 (no bending, infinite R)", f"{bend({**BASE, 'eps': 0.04})[0]:.3g}",
                   "", "eps = eps_pre: the joint is straight"),
        Comparison("bending grows as the strain falls", "Fig. 15", "yes",
                   "yes" if np.all(np.diff(eps.theta_deg) < 0) else "no", "", "strain sweep 2 % to 4 %"),
        Comparison("highest bending at b = 0", "Fig. 16", "yes", "yes" if b.theta_deg.idxmax() == 0 else "no",
                   f"{b.theta_deg.iloc[0]:.1f} deg at b = 0, {b.theta_deg.iloc[-1]:.1f} at 5 mm", ""),
        Comparison("shorter joint: slightly more bending, much smaller R", "Fig. 17", "~300 % smaller R",
                   f"theta {reach.theta_deg.iloc[0]:.1f} to {reach.theta_deg.iloc[-1]:.1f} deg, R {reach.R_mm.iloc[0]:.2f} to "
                   f"{reach.R_mm.iloc[-1]:.2f} mm (c {reach.c.iloc[0]:.1f} to {reach.c.iloc[-1]:.1f} mm)", "",
                   f"below c = {reach.c.iloc[0]:.1f} mm the joint cannot take up 50 mm x 2 % within 180 degrees"),
        Comparison("r_H from 1 to 0 mm (deg)", "Fig. 18", "50 to 77", f"{r_h.theta_deg.iloc[-1]:.1f} to {r_h.theta_deg.iloc[0]:.1f}",
                   "", "the base geometry of the text's study is not given; the trend agrees"),
        Comparison("bat optimum at 150 MPa (deg)", "Table 3", "114.9",
                   f"{front.loc[np.isclose(front.sma_stress_limit_MPa, 150), 'theta_deg'].squeeze():.1f}", "",
                   "see reports/design/bat.md"),
    ]
    text = ["# Joint parameter studies and the bat Pareto front", "",
            "Regenerate with `python problems/design_studies.py`. Base geometry (the text gives none): "
            + ", ".join(f"{k} = {v}" for k, v in BASE.items()) + " (mm and strain).", "",
            comparison_table(rows), "", "![parameter study](parameter_study.png)", "", "![Pareto front](pareto_bat.png)", ""]
    write_text_atomic("\n".join(text), REPORT_DIR / "README.md")
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
