"""Design chart: what isothermal clamps cost an actuator wire (issue 8): regenerates reports/thermal/design_chart.*.

Usable stroke (cold fully detwinned M+ to hot steady state, under a 150 MPa bias stress) and
resistance per nominal length against wire length (5-150 mm) and heating power (0.003-0.006 W/mm),
for the 100 um set (furst2012_tensile_100um, Table 17 as printed), with the clamped 1-D wire and
against the lumped wire. The same numbers come from ``sma_opt.thermal.design.end_loss`` for any
design. Run: ``python problems/thermal_design_chart.py`` (about half a minute).
"""

from __future__ import annotations

import csv
import io
import sys
import time
from pathlib import Path

import numpy as np

from sma_opt.atomic import write_text_atomic
from sma_opt.parameters import load_parameters
from sma_opt.plotting.save import save_figure
from sma_opt.thermal.design import design_chart

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "thermal"
LENGTHS_M = np.array([5, 10, 15, 20, 30, 50, 75, 100, 150]) * 1e-3
POWERS_W_PER_M = np.array([3.0, 4.0, 5.0, 6.0])
STRESS_PA = 150e6


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    params = load_parameters("furst2012_tensile_100um")
    begin = time.perf_counter()
    chart = design_chart(params, LENGTHS_M, POWERS_W_PER_M, STRESS_PA, progress=True)
    elapsed = time.perf_counter() - begin
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(chart[0].to_dict()))
    writer.writeheader()
    for point in chart:
        writer.writerow(point.to_dict())
    write_text_atomic(buffer.getvalue(), REPORT_DIR / "design_chart.csv")

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for power in POWERS_W_PER_M:
        points = [p for p in chart if p.power_W_per_m == power]
        lengths = [1e3 * p.length_m for p in points]
        axes[0].plot(lengths, [100 * p.stroke_ratio for p in points], "o-", label=f"{power / 1e3:.3f} W/mm")
        axes[1].plot(lengths, [p.resistance_hot_ohm_per_m / 1e3 for p in points], "o-", label=f"hot, {power / 1e3:.3f} W/mm")
    axes[1].axhline(chart[0].resistance_cold_ohm_per_m / 1e3, color="k", ls=":", label="cold (M+)")
    axes[0].set_ylabel("usable stroke, % of the lumped wire's")
    axes[1].set_ylabel("resistance per nominal length (ohm/mm)")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("wire length between the clamps (mm)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    axes[0].set_title(f"stroke under {STRESS_PA / 1e6:g} MPa, isothermal clamps")
    save_figure(fig, REPORT_DIR / "design_chart.png")

    lines = ["# Design chart: end losses of clamped wires", "", __doc__.split("Run:")[0].strip(), "",
             f"{len(chart)} cases in {elapsed:.1f} s on this machine.", "",
             "| length (mm) | " + " | ".join(f"{p / 1e3:.3f} W/mm" for p in POWERS_W_PER_M) + " |",
             "|---|" + "---|" * len(POWERS_W_PER_M)]
    for length in LENGTHS_M:
        cells = [p for p in chart if p.length_m == length]
        lines.append(f"| {1e3 * length:g} | " + " | ".join(f"{100 * p.stroke_ratio:.0f} % ({100 * p.stroke:.2f} %)"
                                                           for p in cells) + " |")
    lines += ["", "Each entry: usable stroke as a share of the lumped wire's (and as strain).", "",
              "![design chart](design_chart.png)", ""]
    write_text_atomic("\n".join(lines), REPORT_DIR / "design_chart.md")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
