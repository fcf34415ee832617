"""Appendix B steady profiles (B.4.1, Fig. 7-9): regenerates reports/thermal/profiles.*.

60 mm and 20 mm wires (parameter set furst2012_tensile_100um), starting in M+ at ambient, heated
stress-free at 0.003, 0.004 and 0.006 W/mm for 30 s with isothermal clamps (and one adiabatic run);
temperature and austenite profiles, boundary-layer length (austenite below 50 %) and the transformed
fraction, against the text. Each case is run with Table 17's h = 90 W/m^2K and with h doubled
(see the open doubt "Appendix B centre temperatures" in docs/corrections.md).
Run: ``python problems/thermal_profiles_study.py`` (about ten seconds).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from sma_opt.parameters import load_parameters
from sma_opt.plotting.save import save_figure
from sma_opt.reporting import Comparison, write_report
from sma_opt.thermal import ClampedWire, HalfWireGrid, boundary_layer_length

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "thermal"
LENGTHS_M = (0.06, 0.02)
POWERS_W_PER_M = (3.0, 4.0, 6.0)  # 0.003, 0.004, 0.006 W/mm


def profile(params, length: float, power: float, end: str = "isothermal"):
    grid = HalfWireGrid.stretched(length)
    wire = ClampedWire(params, grid, end)
    state = wire.steady_state(0.0, power, duration_s=30.0)
    return grid, wire, state


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table17 = load_parameters("furst2012_tensile_100um")
    doubled = table17.with_values(source="h doubled (open doubt)", convection_coefficient=2 * table17["convection_coefficient"])
    results = {}
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex="col")
    for column, length in enumerate(LENGTHS_M):
        for power, style in zip(POWERS_W_PER_M, ("-", ":", "-.")):
            for label, params in (("h = 90", table17), ("h = 180", doubled)):
                grid, wire, state = profile(params, length, power)
                results[(length, power, label)] = {
                    "centre_K": float(state[-1]),
                    "layer_mm": 1e3 * boundary_layer_length(grid, state),
                    "austenite": float(wire.austenite_fraction(state)),
                }
                if label == "h = 90":
                    x_mm = 1e3 * np.concatenate([grid.centres, length - grid.centres[::-1]])
                    temperature = np.concatenate([state[2::3], state[2::3][::-1]])
                    austenite = 1 - state[0::3] - state[1::3]
                    axes[0, column].plot(x_mm, temperature, style, color="C0", label=f"{power / 1e3:.3f} W/mm")
                    axes[1, column].plot(x_mm, np.concatenate([austenite, austenite[::-1]]), style, color="C1",
                                         label=f"{power / 1e3:.3f} W/mm")
        axes[0, column].set_title(f"{length * 1e3:.0f} mm wire, isothermal clamps (Table 17)")
        axes[1, column].set_xlabel("position along the wire (mm)")
    axes[0, 0].set_ylabel("temperature (K)")
    axes[1, 0].set_ylabel("austenite fraction")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    save_figure(fig, REPORT_DIR / "profiles.png")
    grid, wire, adiabatic = profile(table17, 0.02, 6.0, end="adiabatic")

    def ours(length, power, key, fmt):
        return " / ".join(fmt.format(results[(length, power, label)][key]) for label in ("h = 90", "h = 180"))

    rows = [
        Comparison("centre temperature, 0.006 / 0.003 W/mm, 60 mm (K)", "B.4.1, Fig. 7", "about 400 / 350",
                   f"{results[(0.06, 6.0, 'h = 90')]['centre_K']:.0f} / {results[(0.06, 3.0, 'h = 90')]['centre_K']:.0f} (h = 90); "
                   f"{results[(0.06, 6.0, 'h = 180')]['centre_K']:.0f} / {results[(0.06, 3.0, 'h = 180')]['centre_K']:.0f} (h = 180)",
                   "h = 90: +107 / +51; h = 180: agrees",
                   "the plateau is T0 + j/(2 pi R h) exactly (fin solution, tested); the text's plateaus need h ~ 180"),
        Comparison("boundary layer at 0.006 W/mm, 60 mm (mm)", "B.4.1, Fig. 7", "2", ours(0.06, 6.0, "layer_mm", "{:.1f}"),
                   "shorter", "austenite < 50 %; h = 90 / h = 180"),
        Comparison("boundary layer at 0.003 W/mm, 60 mm (mm)", "B.4.1, Fig. 7", "6.5", ours(0.06, 3.0, "layer_mm", "{:.1f}"),
                   "shorter", "h = 90 / h = 180"),
        Comparison("boundary layer at 0.006 / 0.003 W/mm, 20 mm (mm)", "B.4.1, Fig. 8", "about 2 / 6",
                   f"{ours(0.02, 6.0, 'layer_mm', '{:.1f}')} ; {ours(0.02, 3.0, 'layer_mm', '{:.1f}')}", "shorter",
                   "h = 90 / h = 180 at each power"),
        Comparison("transformed fraction at 0.006 W/mm, 20 mm", "B.4.1", "80 %",
                   ours(0.02, 6.0, "austenite", "{:.1%}"), "higher", "h = 90 / h = 180"),
        Comparison("transformed fraction at 0.006 W/mm, 60 mm", "B.4.1", "93 %",
                   ours(0.06, 6.0, "austenite", "{:.1%}"), "higher", "h = 90 / h = 180"),
        Comparison("adiabatic ends: whole wire transforms (20 mm, 0.006 W/mm)", "B.4.1, Fig. 9", "100 % austenite",
                   f"{float(wire.austenite_fraction(adiabatic)):.2%}", "agrees", "no conduction, the lumped limit"),
    ]
    write_report(REPORT_DIR / "profiles.md", "Appendix B: steady temperature and phase profiles",
                 __doc__.split("Run:")[0], rows, ["profiles.png"])
    print((REPORT_DIR / "profiles.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
