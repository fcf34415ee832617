"""Joint parameter studies (1.2.3.1, Fig. 15-18) and the bat Pareto front: regenerates reports/design/studies/.

Parameter study (L0A = 50 mm, eps_pre = 4 %, as in 1.2.3.1): bending angle and radius of curvature
against the wire strain, the moving attachment b, the joint length c and the radial attachment r_H,
one at a time around a base geometry (the text does not list its base values; ours: a = 0,
r_B = 0, b = 0, r_H = 1 mm, c = 7.5 mm, strain 2 %). Pareto front: the bat problem's optimal
bending against the SMA stress limit (joint limit 300 MPa).

Run: ``python problems/design_studies.py`` (about ten seconds), serially; ``--workers N`` (a local dask
cluster) or ``--scheduler tcp://HOST:8786`` run the same points as a campaign
(:func:`sma_opt.design.studies.study_campaign`: one ``joint_sweep`` task per sweep, one ``design`` task per
stress limit; ``--store DIR`` keeps the results, a rerun skips finished points) with identical rows.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from sma_opt.atomic import write_text_atomic
from sma_opt.design.studies import (BASE, FRONT_COLUMNS, FRONT_LIMITS_PA, FRONT_SEED, FRONT_STARTS, SWEEPS, bend,
                                    front_row, solve_front_point, study_campaign, study_from_results, sweep_rows)
from sma_opt.plotting.save import save_figure
from sma_opt.reporting import Comparison, comparison_table

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "design" / "studies"
FIGURES = {"eps": "Fig. 15", "b": "Fig. 16", "c": "Fig. 17", "r_H": "Fig. 18"}


def serial_rows(sweeps=SWEEPS, limits=FRONT_LIMITS_PA, starts: int = FRONT_STARTS,
                seed: int = FRONT_SEED) -> tuple[dict[str, list], list[tuple]]:
    """The sweeps' and the front's rows, computed here one after another."""
    rows = {name: sweep_rows(BASE, name, values) for name, values in sweeps.items()}
    front = []
    for limit in limits:
        result = solve_front_point(float(limit), starts, seed)
        if not result["feasible"]:
            print(f"{limit / 1e6:.0f} MPa: {result['reason']}")
        front.append(front_row(float(limit), result))
    return rows, front


def campaign_rows(workers: int = 0, scheduler: str | None = None, store: str | None = None, sweeps=SWEEPS,
                  limits=FRONT_LIMITS_PA, starts: int = FRONT_STARTS, seed: int = FRONT_SEED,
                  progress: bool = True) -> tuple[dict[str, list], list[tuple]]:
    """The same rows as :func:`serial_rows`, each sweep and front point a task of a campaign."""
    from sma_opt.campaign import campaign_from_dict, run_campaign

    campaign = campaign_from_dict(study_campaign(sweeps, limits, starts, seed, BASE), "design-studies")
    report = run_campaign(campaign, store, workers, scheduler, progress)
    if report.errors:
        raise RuntimeError(report.summary())
    for task in campaign.tasks:
        result = report.results[task.key]["result"]
        if task.type == "design" and not result["feasible"]:
            print(f"{task.settings['sma_stress_limit'] / 1e6:.0f} MPa: {result['reason']}")
    return study_from_results(campaign, report.results)


def main(argv: list[str] | None = None) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=None, help="run the points as a campaign on a local dask "
                        "cluster of this many worker processes (0: the campaign serially in this process)")
    parser.add_argument("--scheduler", default=None, help="run the points as a campaign on a running dask cluster")
    parser.add_argument("--store", default=None, help="the campaign's results folder (a rerun skips finished points)")
    args = parser.parse_args(argv)
    if args.workers is None and args.scheduler is None and args.store is None:
        rows, front_rows = serial_rows()
    else:
        rows, front_rows = campaign_rows(args.workers or 0, args.scheduler, args.store)

    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 4, figsize=(16, 7))
    sweeps = {}
    for col, name in enumerate(SWEEPS):
        df = pd.DataFrame(rows[name], columns=[name, "theta_deg", "R_mm"])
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

    front = pd.DataFrame(front_rows, columns=list(FRONT_COLUMNS))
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
