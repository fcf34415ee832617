"""Single SMA-spring characterisation (2.1.2, Fig. 71-82): regenerates reports/single_spring/.

Pre-stresses 50-200 MPa at 0.1 Hz, and 0.1 / 0.5 / 1.0 Hz at 150 MPa, each with
the 2.1.2.5 procedure (heat 0.012 W/mm stress-free, cool, pre-stress, then ten
triangle power cycles of 0-0.008 W/mm). Figures: power-strain, power-stress,
power-resistance and resistance-strain; a markdown table compares the text's
statements with ours.

Run: ``python problems/single_spring_study.py`` (about half a minute).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from sma_opt.atomic import write_json_atomic
from sma_opt.plotting.save import save_figure
from sma_opt.parameters import load_parameters
from sma_opt.protocols.presets import single_spring_triangle
from sma_opt.reporting import Comparison, write_report
from sma_opt.simulate import SimulationSettings, simulate

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "single_spring"
PRE_STRESSES_MPA = (50, 100, 150, 200)
FREQUENCIES_HZ = (0.1, 0.5, 1.0)


def run_case(params, pre_stress_mpa: float, frequency_hz: float):
    protocol = single_spring_triangle(params, pre_stress_mpa * 1e6, frequency_hz)
    rate = max(50.0, 200.0 * frequency_hz)
    result = simulate("single_spring", params, protocol, settings=SimulationSettings(sample_rate_hz=rate))
    df = result.to_dataframe()
    return df[df.segment == df.segment.max()].reset_index(drop=True)


def cycle_start_values(cycling, frequency_hz: float, column: str) -> np.ndarray:
    """``column`` at the start of each power cycle."""
    t0 = cycling.time_s.iloc[0]
    period = 1.0 / frequency_hz
    starts = t0 + period * np.arange(int(round((cycling.time_s.iloc[-1] - t0) / period)))
    return np.interp(starts, cycling.time_s, cycling[column])


def steady_stroke(cycling) -> float:
    """Strain range over the second half of the cycling (after the first-cycle transient)."""
    late = cycling.iloc[len(cycling) // 2:]
    return float(late.strain.max() - late.strain.min())


def heating_midpoint_power(cycling, frequency_hz: float) -> float:
    """Power (W) at which the strain is halfway between its extremes on the first heating ramp."""
    t0 = cycling.time_s.iloc[0]
    first = cycling[(cycling.time_s >= t0) & (cycling.time_s <= t0 + 0.5 / frequency_hz)]
    mid = 0.5 * (first.strain.max() + first.strain.min())
    index = int(np.argmax(first.strain.to_numpy() < mid))
    return float(first.power_W.iloc[index])


def plot_group(cases: dict, title: str, path: Path, label_unit: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for label, df in cases.items():
        axes[0, 0].plot(df.power_W, 100 * df.strain, label=f"{label} {label_unit}")
        axes[0, 1].plot(df.power_W, df.stress_Pa / 1e6)
        axes[1, 0].plot(df.power_W, df.resistance_ohm)
        axes[1, 1].plot(100 * df.strain, df.resistance_ohm)
    axes[0, 0].set(xlabel="power (W)", ylabel="strain (%)", title="power - strain (Fig. 71/76)")
    axes[0, 1].set(xlabel="power (W)", ylabel="stress (MPa)", title="power - stress (Fig. 72/77)")
    axes[1, 0].set(xlabel="power (W)", ylabel="resistance (ohm)", title="power - resistance (Fig. 73/78)")
    axes[1, 1].set(xlabel="strain (%)", ylabel="resistance (ohm)", title="resistance - strain (Fig. 75/80)")
    axes[0, 0].legend()
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def main() -> int:
    params = load_parameters("furst2012_single_spring")
    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    by_stress = {s: run_case(params, s, 0.1) for s in PRE_STRESSES_MPA}
    by_frequency = {f: run_case(params, 150, f) for f in FREQUENCIES_HZ}
    plot_group(by_stress, "Single SMA-spring, 0.1 Hz, 0-0.008 W/mm (simulated)", REPORT_DIR / "prestress_0p1hz.png", "MPa")
    plot_group(by_frequency, "Single SMA-spring, 150 MPa, 0-0.008 W/mm (simulated)", REPORT_DIR / "frequency_150mpa.png", "Hz")

    start_strain = {s: float(df.strain.iloc[0]) for s, df in by_stress.items()}
    stroke = {s: steady_stroke(df) for s, df in by_stress.items()}
    austenite_at_peak = {s: float(1 - df.x_plus.min() - df.x_minus[df.x_plus.idxmin()]) for s, df in by_stress.items()}
    midpoint_power = {s: heating_midpoint_power(df, 0.1) for s, df in by_stress.items() if stroke[s] > 0.002}
    strain_increments = np.diff([start_strain[s] for s in (100, 150, 200)]) * 100
    one_hz = by_frequency[1.0]
    cycle2_strain = cycle_start_values(one_hz, 1.0, "strain")[1] * 100
    heating = by_stress[150][(by_stress[150].time_s - by_stress[150].time_s.iloc[0]) % 10.0 < 5.0]
    min_r_power = float(heating.power_W.iloc[int(np.argmin(heating.resistance_ohm.to_numpy()))])
    stroke_freq = {f: steady_stroke(df) for f, df in by_frequency.items()}

    rows = [
        Comparison("strain added per 50 MPa of pre-stress above 100 MPa (%)", "2.1.2.7, Fig. 71",
                   "0.07 (model)", ", ".join(f"{d:.3f}" for d in strain_increments),
                   f"{np.mean(strain_increments) - 0.07:+.3f}", "a fully M+ wire strains 50 MPa / E_M = 0.18 %; the text's 0.07 % is 50 MPa / E_A, the austenite stiffness"),
        Comparison("strain at 0 W after 150 MPa pre-stress (%)", "Fig. 76", "about 3", f"{start_strain[150] * 100:.2f}",
                   f"{start_strain[150] * 100 - 3:+.2f}", "eps_T + sigma/E_M = 2.4 + 0.54 (fully M+)"),
        Comparison("50 MPa pre-stress: stroke after the first cycle (%)", "2.1.2.7, Fig. 72", "very little change in stress and strain",
                   f"{stroke[50] * 100:.3f}", "agrees" if stroke[50] < 0.002 else "differs",
                   "50 MPa is below the detwinning stress -sigma_M(295 K) = 66 MPa, and after the first heating the wire stays austenitic (sigma < sigma_A(295 K) = 84 MPa)"),
        Comparison("0.008 W/mm transforms fully at every pre-stress (austenite fraction at peak power)", "2.1.2.6",
                   "complete", ", ".join(f"{s} MPa: {austenite_at_peak[s]:.3f}" for s in PRE_STRESSES_MPA), "agrees" if min(austenite_at_peak[s] for s in (100, 150, 200)) > 0.99 else "differs",
                   "the spring raises the stress by K d(eps) = 9.2 GPa x 2 % = 185 MPa as the wire contracts, so sigma_M(T) must rise 40 K further than 0.008 W/mm heats (steady 380 K)"),
        Comparison("power at half stroke on heating rises with pre-stress (W)", "Fig. 71-72", "loops move right",
                   ", ".join(f"{s} MPa: {p:.3f}" for s, p in midpoint_power.items()),
                   "agrees" if np.all(np.diff(list(midpoint_power.values())) > 0) else "differs", "sigma_M(T) must reach the pre-stress"),
        Comparison("power above which resistance rises again, 150 MPa (W)", "2.1.2.7, Fig. 73", "about 0.3",
                   f"{min_r_power:.3f}", f"{min_r_power - 0.3:+.3f}", "the model wire is still transforming at the 0.43 W peak (row above), so its resistance falls all the way"),
        Comparison("1 Hz: strain at the start of cycle 2 (%)", "2.1.2.7, Fig. 76", "about 2.2 (experiment)",
                   f"{cycle2_strain:.2f}", f"{cycle2_strain - 2.2:+.2f}",
                   "with h = 600 W/m^2K (thermal time constant 80 ms) the model wire recovers more strain between 1 Hz cycles than the real one"),
        Comparison("stroke in the second half of the run, 0.1 / 0.5 / 1 Hz (%)", "Fig. 76", "shrinks with frequency",
                   ", ".join(f"{f:g} Hz: {s * 100:.2f}" for f, s in stroke_freq.items()),
                   "agrees" if stroke_freq[1.0] < stroke_freq[0.1] - 1e-4 else "differs (no shrink)", ""),
    ]
    write_json_atomic({"start_strain": start_strain, "stroke": stroke, "austenite_at_peak_power": austenite_at_peak,
                       "heating_midpoint_power_W": midpoint_power, "cycle2_strain_percent_1hz": cycle2_strain,
                       "stroke_by_frequency": stroke_freq}, REPORT_DIR / "numbers.json")
    write_report(REPORT_DIR / "README.md", "Single SMA-spring: dissertation 2.1.2 against sma-opt",
                 "Parameter set `furst2012_single_spring`; protocol `single_spring_triangle` (2.1.2.5: 0.012 W/mm for 10 s, "
                 "cool 10 s, twinned martensite, pre-stress, 10 triangle cycles of 0-0.008 W/mm). Regenerate with "
                 "`python problems/single_spring_study.py`. Simulated only: the measured curves are in the dissertation's figures.",
                 rows, ["prestress_0p1hz.png", "frequency_150mpa.png"])
    print((REPORT_DIR / "README.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
