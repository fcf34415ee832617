"""Appendix B tensile tests (B.3.3, B.4.2-B.4.4, Table 19, Fig. 10-25): regenerates reports/thermal/tensile.*.

Wire lengths 18.7, 29.4, 47.8, 100.5 and 148.8 mm (parameter set furst2012_tensile_100um, clamped
1-D wire with isothermal clamps, the default grid of the convergence study) at 0, 0.003, 0.004 and
0.0045 W/mm: the B.3.3 procedure of the ``tensile_test`` preset with twinning after the stress-free
cooling (Table 19: 100 % M+, heat 0.006 W/mm stress-free, cool stress-free, then two 0-6 % strain
triangles at 0.6 %/s at the test power). Also the five lengths with adiabatic ends at 0.004 W/mm
(Fig. 10, left). Figures: hysteresis loops (stress against strain) by power and by length, and
resistance per nominal length against strain; a table checks the text's trends one by one. The
second cycle is plotted and measured (the first starts from the preheat state).
Run: ``python problems/thermal_tensile_study.py`` (a few minutes).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from sma_opt.atomic import write_json_atomic
from sma_opt.parameters import load_parameters
from sma_opt.plotting.save import save_figure
from sma_opt.protocols.presets import tensile_test
from sma_opt.reporting import Comparison, write_report
from sma_opt.simulate import SimulationSettings, simulate
from sma_opt.thermal.system import ClampedSingleWire

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "thermal"
LENGTHS_MM = (18.7, 29.4, 47.8, 100.5, 148.8)
POWERS_W_PER_MM = (0.0, 0.003, 0.004, 0.0045)


def run(length_mm: float, power: float, end: str, h_factor: float) -> dict:
    """One tensile test (wire length mm, power W/mm, the ends' condition, convection factor): the second cycle's
    strain, stress (MPa), resistance per length (ohm/mm) and state (one ``call`` task of :func:`run_cases`)."""
    params = load_parameters("furst2012_tensile_100um")
    params = params.with_values(wire_length=length_mm * 1e-3, convection_coefficient=h_factor * params["convection_coefficient"])
    system = ClampedSingleWire(params, end=end)
    result = simulate(system, None, tensile_test(params, power, cycles=2, twin=True),
                      initial_state=system.initial_state(1.0, 0.0), settings=SimulationSettings(sample_rate_hz=20.0))
    df = result.to_dataframe()
    cycles = df[df.segment == df.segment.max()]
    second = cycles[cycles.time_s >= cycles.time_s.iloc[0] + 0.5 * (cycles.time_s.iloc[-1] - cycles.time_s.iloc[0])]
    before = df[df.segment == df.segment.max() - 1]  # end of the rest at the test power, strain 0 reference
    return {"length_mm": length_mm, "power": power, "end": end, "h_factor": h_factor,
            "strain": second.strain.to_numpy(), "stress_MPa": second.stress_Pa.to_numpy() / 1e6,
            "ohm_per_mm": second.resistance_ohm.to_numpy() / length_mm,
            "austenite_at_start": float(before.austenite_fraction.iloc[-1]),
            "peak_stress_MPa": float(second.stress_Pa.max() / 1e6)}


def stress_at(run_result: dict, strain: float, loading: bool = True) -> float:
    """Stress (MPa) where the loading (or unloading) branch of the second cycle passes ``strain``."""
    eps, sigma = run_result["strain"], run_result["stress_MPa"]
    top = int(np.argmax(eps))
    branch = slice(0, top + 1) if loading else slice(top, None)
    e, s = eps[branch], sigma[branch]
    order = np.argsort(e)
    return float(np.interp(strain, e[order], s[order]))


def residual_strain(run_result: dict) -> float:
    """Strain where the unloading branch reaches zero stress (0 if it never does before strain 0)."""
    eps, sigma = run_result["strain"], run_result["stress_MPa"]
    top = int(np.argmax(eps))
    e, s = eps[top:], sigma[top:]
    below = np.nonzero(s <= 0.0)[0]
    return float(e[below[0]]) if below.size else 0.0


def run_cases(cases: list[tuple], workers: int = 2) -> list[dict]:
    """:func:`run` of every (length mm, power W/mm, end, convection factor) as ``call`` tasks of a campaign on
    ``workers`` local dask processes (0: here); the results in the cases' order, their curves as arrays."""
    from sma_opt.campaign import campaign_from_dict, run_campaign

    names = ("length_mm", "power", "end", "h_factor")
    campaign = campaign_from_dict({"name": "thermal-tensile", "tasks": [
        {"type": "call", "function": f"{Path(__file__).stem}:run", "kwargs": dict(zip(names, case))}
        for case in cases]})
    report = run_campaign(campaign, None, workers)
    if report.errors:
        raise RuntimeError(report.summary())
    out = []
    for task in campaign.tasks:
        value = report.results[task.key]["result"]["value"]
        out.append({k: np.asarray(v) if k in ("strain", "stress_MPa", "ohm_per_mm") else v for k, v in value.items()})
    return out


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [(L, p, "isothermal", 1.0) for L in LENGTHS_MM for p in POWERS_W_PER_MM]
    cases += [(L, 0.004, "adiabatic", 1.0) for L in LENGTHS_MM]
    # the open doubt on Table 17's h: the key trends again with the convection doubled
    cases += [(L, p, "isothermal", 2.0) for L in LENGTHS_MM for p in (0.004, 0.0045)]
    everything = run_cases(cases, workers=2)
    results = {(r["length_mm"], r["power"], r["end"]): r for r in everything if r["h_factor"] == 1.0}
    doubled = {(r["length_mm"], r["power"]): r for r in everything if r["h_factor"] == 2.0}

    # Fig. 10: adiabatic vs isothermal at 0.004 W/mm
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, end in zip(axes, ("adiabatic", "isothermal")):
        for L in LENGTHS_MM:
            r = results[(L, 0.004, end)]
            ax.plot(100 * r["strain"], r["stress_MPa"], label=f"{L:g} mm")
        ax.set_title(f"{end} ends, 0.004 W/mm (Fig. 10)")
        ax.set_xlabel("strain (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("stress (MPa)")
    save_figure(fig, REPORT_DIR / "tensile_fig10.png")
    # Fig. 11-14 (by power) and Fig. 15-19 (by length)
    fig, axes = plt.subplots(2, 4, figsize=(16, 7), sharey=True)
    for ax, power in zip(axes[0], POWERS_W_PER_MM):
        for L in LENGTHS_MM:
            r = results[(L, power, "isothermal")]
            ax.plot(100 * r["strain"], r["stress_MPa"], label=f"{L:g} mm")
        ax.set_title(f"{power:g} W/mm, by length")
        ax.legend(fontsize=7)
    for ax, L in zip(axes[1], (18.7, 47.8, 100.5, 148.8)):
        for power in POWERS_W_PER_MM:
            r = results[(L, power, "isothermal")]
            ax.plot(100 * r["strain"], r["stress_MPa"], label=f"{power:g} W/mm")
        ax.set_title(f"{L:g} mm, by power")
        ax.legend(fontsize=7)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        ax.set_xlabel("strain (%)")
    axes[0, 0].set_ylabel("stress (MPa)")
    axes[1, 0].set_ylabel("stress (MPa)")
    save_figure(fig, REPORT_DIR / "tensile_loops.png")
    # Fig. 20-25: resistance per nominal length
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), sharey=True)
    for ax, L in zip(axes[:2], (18.7, 148.8)):
        for power in POWERS_W_PER_MM:
            r = results[(L, power, "isothermal")]
            ax.plot(100 * r["strain"], r["ohm_per_mm"], label=f"{power:g} W/mm")
        ax.set_title(f"{L:g} mm (Fig. 20, 24)")
    for L in LENGTHS_MM:
        r = results[(L, 0.0045, "isothermal")]
        axes[2].plot(100 * r["strain"], r["ohm_per_mm"], label=f"{L:g} mm")
    axes[2].set_title("0.0045 W/mm, by length (Fig. 25)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_xlabel("strain (%)")
    axes[0].set_ylabel("resistance per nominal length (ohm/mm)")
    save_figure(fig, REPORT_DIR / "tensile_resistance.png")

    iso = {L: results[(L, 0.004, "isothermal")] for L in LENGTHS_MM}
    adi = {L: results[(L, 0.004, "adiabatic")] for L in LENGTHS_MM}
    at6 = {L: stress_at(iso[L], 0.059) for L in LENGTHS_MM}
    spread_adi = max(stress_at(adi[L], 0.03) for L in LENGTHS_MM) - min(stress_at(adi[L], 0.03) for L in LENGTHS_MM)
    at55_by_power = {L: [stress_at(results[(L, p, "isothermal")], 0.055) for p in POWERS_W_PER_MM] for L in LENGTHS_MM}
    plateau = {p: stress_at(results[(100.5, p, "isothermal")], 0.03) for p in POWERS_W_PER_MM}
    r_per_mm = {L: float(np.mean(results[(L, 0.0045, "isothermal")]["ohm_per_mm"])) for L in LENGTHS_MM}
    at6_doubled = {L: stress_at(doubled[(L, 0.004)], 0.059) for L in LENGTHS_MM}
    r_per_mm_doubled = {L: float(np.mean(doubled[(L, 0.0045)]["ohm_per_mm"])) for L in LENGTHS_MM}

    def plateau_slope(r: dict) -> float:
        """Mean slope (MPa per % strain) of the loading branch between 2 % and 4 %: 0 for a flat plateau."""
        return (stress_at(r, 0.04) - stress_at(r, 0.02)) / 2.0

    def resistance_slopes(r: dict) -> tuple[float, float, float]:
        """Loading-branch slopes of resistance per length (ohm/mm per %) below 1 %, 1.5-4 % and above 4.5 %."""
        eps, ohm = r["strain"], r["ohm_per_mm"]
        top = int(np.argmax(eps))
        e, o = eps[: top + 1], ohm[: top + 1]

        def slope(a, b):
            inside = (e >= a) & (e <= b)
            return float(np.polyfit(100 * e[inside], o[inside], 1)[0])

        return slope(0.002, 0.01), slope(0.015, 0.04), slope(0.045, 0.06)

    def resistance_hysteresis(r: dict) -> float:
        """Largest loading-unloading gap of resistance per length at equal strain, as a share of its range."""
        eps, ohm = r["strain"], r["ohm_per_mm"]
        top = int(np.argmax(eps))
        grid = np.linspace(0.01, 0.055, 46)
        load = np.interp(grid, eps[: top + 1], ohm[: top + 1])
        back = eps[top:][::-1], ohm[top:][::-1]
        unload = np.interp(grid, *back)
        return float(np.max(np.abs(load - unload)) / np.ptp(ohm))

    slopes = {L: plateau_slope(results[(L, 0.0045, "isothermal")]) for L in LENGTHS_MM}
    r_slopes = resistance_slopes(results[(100.5, 0.0045, "isothermal")])
    r_gap = resistance_hysteresis(results[(100.5, 0.0045, "isothermal")])

    def verdict(ok: bool) -> str:
        return "agrees" if ok else "differs"

    rows = [
        Comparison("adiabatic ends: loops of the five lengths coincide (spread of stress at 3 %, MPa)", "B.4.3, Fig. 10",
                   "coincident", f"{spread_adi:.2g}", verdict(spread_adi < 1.0), "no conduction: the lumped limit"),
        Comparison("stress to reach 6 % (0.004 W/mm), 18.7 / 148.8 mm (MPa)", "B.4.3, Fig. 10", "over 600 / about 400",
                   f"{at6[18.7]:.0f} / {at6[148.8]:.0f}; h doubled: {at6_doubled[18.7]:.0f} / {at6_doubled[148.8]:.0f}",
                   verdict(at6[18.7] > at6[148.8]),
                   "with Table 17's h the long wire runs at ~440 K and its austenite plateau (~610 MPa) sets the "
                   "stress at 6 %; the text's ~400 MPa needs its cooler wire (see the h doubt)"),
        Comparison("variation shrinks towards the adiabatic loop as the wire lengthens", "B.4.3", "yes",
                   " > ".join(f"{abs(at6[L] - stress_at(adi[L], 0.059)):.0f}" for L in LENGTHS_MM) + " MPa",
                   verdict(abs(at6[18.7] - stress_at(adi[18.7], 0.059)) > abs(at6[148.8] - stress_at(adi[148.8], 0.059))),
                   "distance to the adiabatic loop at 5.9 %, 18.7 ... 148.8 mm"),
        Comparison("austenite fraction before cycling (0.004 W/mm), 18.7 / 148.8 mm", "B.4.1, B.4.3", "short wire less",
                   f"{iso[18.7]['austenite_at_start']:.2f} / {iso[148.8]['austenite_at_start']:.2f}",
                   verdict(iso[18.7]['austenite_at_start'] < iso[148.8]['austenite_at_start']), ""),
        Comparison("unloading at 0.004 W/mm returns to zero stress at non-zero strain (%), 47.8 mm", "B.4.3-B.4.4",
                   "yes (M+ left: preheat 0.006 > test power)", f"{100 * residual_strain(iso[47.8]):.2f}",
                   verdict(residual_strain(iso[47.8]) > 0.001), ""),
        Comparison("loop rises with power: plateau stress at 3 %, 100.5 mm, 0 / 0.003 / 0.004 / 0.0045 W/mm (MPa)",
                   "B.4.4, Fig. 12-14", "rises", " / ".join(f"{plateau[p]:.0f}" for p in POWERS_W_PER_MM),
                   verdict(all(np.diff([plateau[p] for p in POWERS_W_PER_MM]) > 0)), ""),
        Comparison("power does not change the stress at 5.5 % for a given length (spread over powers, MPa)",
                   "B.4.4, Fig. 15-19", "no impact", ", ".join(f"{L:g} mm: {np.ptp(at55_by_power[L]):.0f}" for L in LENGTHS_MM),
                   verdict(max(np.ptp(v) for v in at55_by_power.values()) < 50),
                   "at 0 and 0.003 W/mm our wires are on the M+ line by 5.5 %, at 0.004 and 0.0045 W/mm still on the "
                   "hotter plateau"),
        Comparison("longer wires: boxier loops, flatter plateau (loading slope 2-4 %, MPa per %, 0.0045 W/mm)",
                   "B.4.4", "yes", " / ".join(f"{slopes[L]:.0f}" for L in LENGTHS_MM),
                   verdict(slopes[18.7] > slopes[148.8]),
                   "18.7 ... 148.8 mm; the short wires' cold ends are soft M+ in series with the transforming centre"),
        Comparison("resistance: narrow hysteresis (largest loading-unloading gap / range, 100.5 mm, 0.0045 W/mm)",
                   "B.4.4, Fig. 20-24", "narrow", f"{r_gap:.2f}", verdict(r_gap < 0.3),
                   "elastic strain and temperature counteract the phase fractions"),
        Comparison("resistance slope lower below 1 % and above 4.5 % than in the transition (ohm/mm per %)",
                   "B.4.4, Fig. 20-24", "yes", " / ".join(f"{v:.2e}" for v in r_slopes),
                   verdict(abs(r_slopes[0]) < abs(r_slopes[1]) and abs(r_slopes[2]) < abs(r_slopes[1])),
                   "below 1 %, 1.5-4 %, above 4.5 % on loading, 100.5 mm; our hot wire's plateau reaches past 5 %, "
                   "so the last window still holds transformation, and the single crystal's elastic regimes are short"),
        Comparison("resistance per nominal length higher in shorter wires (0.0045 W/mm, mean, ohm/mm)", "B.4.4, Fig. 25",
                   "yes", " / ".join(f"{r_per_mm[L]:.4f}" for L in LENGTHS_MM) + "; h doubled: "
                   + " / ".join(f"{r_per_mm_doubled[L]:.4f}" for L in LENGTHS_MM),
                   verdict(r_per_mm[18.7] > r_per_mm[148.8]),
                   "18.7 ... 148.8 mm; the longer wires are hotter, and the resistivities' temperature coefficients "
                   "(Table 16) outweigh the short wires' larger martensite share"),
    ]
    write_report(REPORT_DIR / "tensile.md", "Appendix B: tensile tests of clamped wires (Table 19, Fig. 10-25)",
                 __doc__.split("Run:")[0], rows, ["tensile_fig10.png", "tensile_loops.png", "tensile_resistance.png"])
    write_json_atomic({f"{r['length_mm']}mm_{r['power']}W_per_mm_{r['end']}_h{r['h_factor']:g}x":
                       {"peak_stress_MPa": r["peak_stress_MPa"], "austenite_at_start": r["austenite_at_start"]}
                       for r in everything}, REPORT_DIR / "tensile.json")
    print((REPORT_DIR / "tensile.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
