"""Appendix B steady profiles (B.4.1, Fig. 7-9): regenerates reports/thermal/profiles.*.

60 mm and 20 mm wires (parameter set furst2012_tensile_100um), starting in M+ at ambient, heated
stress-free at 0.003, 0.004 and 0.006 W/mm for 30 s with isothermal clamps (and one adiabatic run);
temperature and austenite profiles, boundary-layer length and the transformed fraction, against the text.

The steady problem without transformation, k pi R^2 T'' - 2 pi R h (T - T0) + j = 0, has two effective
constants: g = 1/(2 pi R h), the plateau rise per W/m (T_centre - T0 = g j on a long wire), and
lambda = sqrt(k R / (2 h)), the length over which the clamp pulls the temperature down. Three readings
are run: Table 17 as printed (h = 90 W/m^2K), h doubled (g halved, lambda shrunk by sqrt 2) and h and k
both doubled (g halved, lambda unchanged; at steady state the same as Table 17 at half the power). The
"R = 100 um" reading of docs/corrections.md is run alone and with k halved (which keeps lambda).
Boundary layers are given two ways: where the austenite fraction reaches 50 %, and where the temperature
reaches T_As (B.4.1's definition); the transformed fraction as the length-weighted austenite fraction and
as 1 - 2 x_BL / L with the T_As layer (eq. 27).
Run: ``python problems/thermal_profiles_study.py`` (about fifteen seconds).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from sma_opt.parameters import ParameterSet, load_parameters
from sma_opt.plotting.save import save_figure
from sma_opt.reporting import Comparison, write_report
from sma_opt.thermal import ClampedWire, HalfWireGrid, boundary_layer_length, isotherm_distance

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "thermal"
LENGTHS_M = (0.06, 0.02)
POWERS_W_PER_M = (3.0, 4.0, 6.0)  # 0.003, 0.004, 0.006 W/mm
CASES = ("Table 17", "h x2", "h, k x2")  # the three readings compared with the text


def readings(table17: ParameterSet) -> dict[str, ParameterSet]:
    """The parameter sets of the readings: Table 17, h doubled, h and k doubled, R = 100 um, R = 100 um with k halved."""
    h, k, r = (table17[n] for n in ("convection_coefficient", "thermal_conductivity", "wire_radius"))
    return {
        "Table 17": table17,
        "h x2": table17.with_values(source="h doubled", convection_coefficient=2 * h),
        "h, k x2": table17.with_values(source="h and k doubled", convection_coefficient=2 * h, thermal_conductivity=2 * k),
        "R x2": table17.with_values(source="R = 100 um", wire_radius=2 * r),
        "R x2, k /2": table17.with_values(source="R = 100 um, k halved", wire_radius=2 * r, thermal_conductivity=k / 2),
    }


def effective_constants(params: ParameterSet) -> tuple[float, float]:
    """``(g, lambda)``: plateau rise per unit heating g = 1/(2 pi R h) (K m/W) and decay length sqrt(k R / 2h) (m)."""
    h, k, r = (params[n] for n in ("convection_coefficient", "thermal_conductivity", "wire_radius"))
    return 1.0 / (2 * math.pi * r * h), math.sqrt(k * r / (2 * h))


def profile(params: ParameterSet, length: float, power: float, end: str = "isothermal", duration_s: float = 30.0):
    """Grid, clamped wire and the state after ``duration_s`` of stress-free heating at ``power`` (W/m) from M+ at ambient."""
    grid = HalfWireGrid.stretched(length)
    wire = ClampedWire(params, grid, end)
    state = wire.steady_state(0.0, power, duration_s=duration_s)
    return grid, wire, state


def measures(params: ParameterSet, length: float, power: float, duration_s: float = 30.0) -> dict[str, float]:
    """Centre temperature (K), layers (mm: austenite < 50 %, T < T_As), austenite fraction and 1 - 2 x_BL / L."""
    grid, wire, state = profile(params, length, power, duration_s=duration_s)
    temperatures = state[2::3]
    layer_as = isotherm_distance(grid, temperatures, params["austenite_start_temperature"], params["ambient_temperature"])
    return {"centre_K": float(temperatures[-1]), "layer_mm": 1e3 * boundary_layer_length(grid, state),
            "layer_T_As_mm": 1e3 * layer_as, "austenite": float(wire.austenite_fraction(state)),
            "outside_layer": 1.0 - 2.0 * layer_as / length, "temperatures": temperatures}


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table17 = load_parameters("furst2012_tensile_100um")
    sets = readings(table17)
    results = {}
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex="col")
    for column, length in enumerate(LENGTHS_M):
        for power, style in zip(POWERS_W_PER_M, ("-", ":", "-.")):
            for label in CASES:
                results[(length, power, label)] = measures(sets[label], length, power)
                if label == "Table 17":
                    grid, wire, state = profile(table17, length, power)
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
    radius_reading = {label: {p: measures(sets[label], 0.06, p) for p in (6.0, 3.0)} for label in ("R x2", "R x2, k /2")}
    # steady-state identity: h and k doubled at j is Table 17 at j / 2 (the same g j and lambda)
    identity = max(float(np.max(np.abs(results[(length, 6.0, "h, k x2")]["temperatures"]
                                       - results[(length, 3.0, "Table 17")]["temperatures"]))) for length in LENGTHS_M)
    constants = {label: effective_constants(sets[label]) for label in sets}
    # at 0.003 W/mm the plateau sits just above T_As and the transformation is still running after 30 s: run longer
    long_run = {label: measures(params, 0.06, power, duration_s=300.0)["layer_mm"]
                for label, params, power in (("h, k x2", sets["h, k x2"], 3.0), ("Table 17 at half power", table17, 1.5),
                                             ("R x2, k /2", sets["R x2, k /2"], 3.0))}

    def ours(length, power, key, fmt):
        return " / ".join(fmt.format(results[(length, power, label)][key]) for label in CASES)

    def diff(length, power, key, text, scale=1.0, fmt="{:+.1f}"):
        return " / ".join(fmt.format(scale * (results[(length, power, label)][key] - text)) for label in CASES)

    best = "h, k x2"
    cases_note = " / ".join(CASES)
    rows = [
        Comparison("centre temperature, 0.006 W/mm, 60 mm (K)", "B.4.1, Fig. 7", "about 400",
                   ours(0.06, 6.0, "centre_K", "{:.0f}"), diff(0.06, 6.0, "centre_K", 400.0, fmt="{:+.0f}"),
                   f"{cases_note}; the plateau is T0 + g j (fin solution, tested): it fixes g, not lambda"),
        Comparison("centre temperature, 0.003 W/mm, 60 mm (K)", "B.4.1, Fig. 7", "about 350",
                   ours(0.06, 3.0, "centre_K", "{:.0f}"), diff(0.06, 3.0, "centre_K", 350.0, fmt="{:+.0f}"), cases_note),
        Comparison("boundary layer at 0.006 W/mm, 60 mm (mm): austenite < 50 %; T < T_As", "B.4.1, Fig. 7", "2",
                   f"{ours(0.06, 6.0, 'layer_mm', '{:.1f}')}; {ours(0.06, 6.0, 'layer_T_As_mm', '{:.1f}')}",
                   f"{diff(0.06, 6.0, 'layer_mm', 2.0)}; {diff(0.06, 6.0, 'layer_T_As_mm', 2.0)}", cases_note),
        Comparison("boundary layer at 0.003 W/mm, 60 mm (mm): austenite < 50 %; T < T_As", "B.4.1, Fig. 7", "6.5",
                   f"{ours(0.06, 3.0, 'layer_mm', '{:.1f}')}; {ours(0.06, 3.0, 'layer_T_As_mm', '{:.1f}')}",
                   f"{diff(0.06, 3.0, 'layer_mm', 6.5)}; {diff(0.06, 3.0, 'layer_T_As_mm', 6.5)}", cases_note),
        Comparison("boundary layer at 0.006 W/mm, 20 mm (mm): austenite < 50 %; T < T_As", "B.4.1, Fig. 8", "about 2",
                   f"{ours(0.02, 6.0, 'layer_mm', '{:.1f}')}; {ours(0.02, 6.0, 'layer_T_As_mm', '{:.1f}')}",
                   f"{diff(0.02, 6.0, 'layer_mm', 2.0)}; {diff(0.02, 6.0, 'layer_T_As_mm', 2.0)}", cases_note),
        Comparison("boundary layer at 0.003 W/mm, 20 mm (mm): austenite < 50 %; T < T_As", "B.4.1, Fig. 8", "about 6",
                   f"{ours(0.02, 3.0, 'layer_mm', '{:.1f}')}; {ours(0.02, 3.0, 'layer_T_As_mm', '{:.1f}')}",
                   f"{diff(0.02, 3.0, 'layer_mm', 6.0)}; {diff(0.02, 3.0, 'layer_T_As_mm', 6.0)}", cases_note),
        Comparison("transformed at 0.006 W/mm, 20 mm: austenite fraction; 1 - 2 x_BL/L (T_As layer)", "B.4.1, eq. 27", "80 %",
                   f"{ours(0.02, 6.0, 'austenite', '{:.1%}')}; {ours(0.02, 6.0, 'outside_layer', '{:.1%}')}",
                   f"{diff(0.02, 6.0, 'austenite', 0.80, 100)}; {diff(0.02, 6.0, 'outside_layer', 0.80, 100)} (points)",
                   cases_note),
        Comparison("transformed at 0.006 W/mm, 60 mm: austenite fraction; 1 - 2 x_BL/L (T_As layer)", "B.4.1, eq. 27", "93 %",
                   f"{ours(0.06, 6.0, 'austenite', '{:.1%}')}; {ours(0.06, 6.0, 'outside_layer', '{:.1%}')}",
                   f"{diff(0.06, 6.0, 'austenite', 0.93, 100)}; {diff(0.06, 6.0, 'outside_layer', 0.93, 100)} (points)",
                   cases_note),
        Comparison("R = 100 um reading: boundary layer at 0.006 / 0.003 W/mm, 60 mm (mm, austenite < 50 %)",
                   "B.4.1, Fig. 7; docs/corrections.md", "2 / 6.5",
                   " ; ".join(f"{radius_reading[label][6.0]['layer_mm']:.1f} / {radius_reading[label][3.0]['layer_mm']:.1f} "
                              f"({label})" for label in radius_reading), "",
                   f"R doubled halves g but grows lambda by sqrt 2 (to {1e3 * constants['R x2'][1]:.2f} mm); with k halved "
                   f"lambda stays {1e3 * constants['R x2, k /2'][1]:.2f} mm, and at 0.006 W/mm the layer is the h, k x2 one "
                   f"({results[(0.06, 6.0, 'h, k x2')]['layer_mm']:.1f} mm); for 0.003 W/mm see the next row"),
        Comparison("0.003 W/mm, 60 mm, after 300 s instead of 30 s: boundary layer (mm, austenite < 50 %)", "ours", "-",
                   " / ".join(f"{v:.2f} ({label})" for label, v in long_run.items()), "",
                   f"at 30 s the three differ ({results[(0.06, 3.0, 'h, k x2')]['layer_mm']:.1f} / "
                   f"{radius_reading['R x2, k /2'][3.0]['layer_mm']:.1f} mm for h, k x2 / R x2, k /2): the plateau is only "
                   f"{results[(0.06, 3.0, 'h, k x2')]['centre_K'] - table17['austenite_start_temperature']:.0f} K above T_As, "
                   "so the transformation is slow and its transient depends on the heat capacity and conductance; the "
                   "steady states agree"),
        Comparison("adiabatic ends: whole wire transforms (20 mm, 0.006 W/mm)", "B.4.1, Fig. 9", "100 % austenite",
                   f"{float(wire.austenite_fraction(adiabatic)):.2%}",
                   f"{100 * (float(wire.austenite_fraction(adiabatic)) - 1.0):+.2f} points", "no conduction, the lumped limit"),
    ]
    constants_text = "; ".join(f"{label}: g = {g:.1f} K m/W, lambda = {1e3 * lam:.2f} mm" for label, (g, lam) in constants.items())
    centre = results[(0.06, 6.0, best)]
    slope = table17.entry("stress_temperature_slope")
    intro = (__doc__.split("Run:")[0].split("\n\n", 1)[1].strip() + "\n\n"
             f"Effective constants of the readings: {constants_text}.\n\n"
             f"Reading of the text: its plateaus need g halved, and its layers need lambda unchanged, so of the three "
             f"readings only h and k doubled (Table 17 at half the stated power) meets both: at 0.006 W/mm it gives "
             f"{centre['centre_K']:.0f} K, a {centre['layer_mm']:.1f} mm layer (austenite < 50 %; "
             f"{centre['layer_T_As_mm']:.1f} mm below T_As) and {results[(0.02, 6.0, best)]['austenite']:.1%} / "
             f"{centre['austenite']:.1%} transformed (20 / 60 mm; {results[(0.02, 6.0, best)]['outside_layer']:.1%} / "
             f"{centre['outside_layer']:.1%} by eq. 27's measure), against the text's 400 K, 2 mm, 80 % and 93 %. h doubled "
             "alone fixes the plateaus but shortens the layers. The steady-state identity (h, k x2 at 0.006 W/mm against "
             f"Table 17 at 0.003 W/mm) holds to {identity:.2g} K. Table 17 is kept as printed in the parameter set.\n\n"
             f"Table 18 prints the unit of the stress-temperature slope as Pa; it multiplies (T - T_L), so it is "
             f"{slope.unit} (docs/corrections.md #7): the set holds {slope.value / 1e6:g} M{slope.unit}.\n\n"
             "Each row lists the readings in the order " + cases_note + "; the difference is ours minus the text's.")
    write_report(REPORT_DIR / "profiles.md", "Appendix B: steady temperature and phase profiles", intro, rows, ["profiles.png"])
    print((REPORT_DIR / "profiles.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
