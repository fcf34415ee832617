"""Opposing SMA pair characterisation (2.1.3, Fig. 92-96): regenerates reports/opposing/.

- constant opposing power (Fig. 92): wire 2 at 0-0.25 W, wire 1 cycled 5 x 0.25 W at 0.1 Hz, 3.33 % pre-strain;
- alternating actuation at 0.1 Hz, 0.25 W for the pre-strains of Table 10 (Fig. 94) and the pre-stresses (Fig. 95);
- alternating actuation at 3.33 % pre-strain for 0.1-2 Hz with Table 10's powers (Fig. 96).

Figures: resistance and stress against strain; a markdown table compares the text's numbers with ours.
Run: ``python problems/opposing_study.py`` (about half a minute).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from sma_opt.atomic import write_json_atomic
from sma_opt.plotting.save import save_figure
from sma_opt.parameters import load_parameters
from sma_opt.protocols.presets import opposing_alternating, opposing_constant_power
from sma_opt.reporting import Comparison, write_report
from sma_opt.simulate import SimulationSettings, simulate

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "opposing"
PRE_STRAINS = (0.025, 0.030, 0.035, 0.040, 0.045)  # Table 10
PRE_STRESSES_MPA = (50, 100, 150, 200)  # Table 10
FREQUENCY_POWER = {0.1: 0.25, 0.2: 0.30, 0.5: 0.35, 1.0: 0.40, 2.0: 0.45}  # Table 10
OPPOSING_POWERS_W = (0.0, 0.05, 0.10, 0.15, 0.20, 0.25)


def cycling(result):
    df = result.to_dataframe()
    return df[df.segment == df.segment.max()].reset_index(drop=True)


def run(params, protocol, rate: float = 100.0):
    return cycling(simulate("opposing", params, protocol, settings=SimulationSettings(sample_rate_hz=rate)))


def half_stroke(df) -> float:
    """Half the range of wire-1 strain over the second half of the cycling (steady cycles), as a fraction."""
    late = df.iloc[len(df) // 2:]
    return 0.5 * float(late.strain_1.max() - late.strain_1.min())


def peak_stress(df) -> float:
    return float(max(df.stress_Pa_1.max(), df.stress_Pa_2.max()))


def resistance_band(df, resistance: float) -> tuple[float, float]:
    """Range of wire-1 strain over which wire 1 shows ``resistance`` (crossings of the R(t) trace)."""
    r, e = df.resistance_ohm_1.to_numpy(), df.strain_1.to_numpy()
    crossings = np.nonzero(np.diff(np.sign(r - resistance)))[0]
    if crossings.size == 0:
        return float("nan"), float("nan")
    strains = e[crossings]
    return float(strains.min()), float(strains.max())


def plot_group(cases: dict, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    for label, df in cases.items():
        line, = axes[0, 0].plot(100 * df.strain_1, df.resistance_ohm_1, label=label)
        axes[0, 1].plot(100 * df.strain_2, df.resistance_ohm_2, color=line.get_color())
        axes[1, 0].plot(100 * df.strain_1, df.stress_Pa_1 / 1e6, color=line.get_color())
        axes[1, 1].plot(100 * df.strain_2, df.stress_Pa_2 / 1e6, color=line.get_color())
    for ax, ylabel, wire in ((axes[0, 0], "resistance (ohm)", 1), (axes[0, 1], "resistance (ohm)", 2),
                             (axes[1, 0], "stress (MPa)", 1), (axes[1, 1], "stress (MPa)", 2)):
        ax.set(ylabel=ylabel, title=f"wire {wire}")
        ax.grid(alpha=0.3)
    axes[1, 0].set_xlabel("strain (%)")
    axes[1, 1].set_xlabel("strain (%)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def main() -> int:
    params = load_parameters("furst2012_opposing")
    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    opposing = {f"P2 = {p:g} W": run(params, opposing_constant_power(params, p)) for p in OPPOSING_POWERS_W}
    strained = {e: run(params, opposing_alternating(params, pre_strain=e)) for e in PRE_STRAINS}
    stressed = {s: run(params, opposing_alternating(params, pre_strain=None, pre_stress_Pa=s * 1e6)) for s in PRE_STRESSES_MPA}
    by_frequency = {f: run(params, opposing_alternating(params, pre_strain=0.0333, frequency_hz=f, amplitude_W=p),
                           rate=max(100.0, 200.0 * f)) for f, p in FREQUENCY_POWER.items()}

    plot_group(opposing, "Constant opposing power, 3.33 % pre-strain (Fig. 92, simulated)", REPORT_DIR / "constant_opposing_power.png")
    plot_group({f"{e * 100:g} %": df for e, df in strained.items()}, "Alternating 0.1 Hz, 0.25 W: pre-strain (Fig. 94, simulated)",
               REPORT_DIR / "prestrain.png")
    plot_group({f"{s} MPa": df for s, df in stressed.items()}, "Alternating 0.1 Hz, 0.25 W: pre-stress (Fig. 95, simulated)",
               REPORT_DIR / "prestress.png")
    plot_group({f"{f:g} Hz, {p:g} W": by_frequency[f] for f, p in FREQUENCY_POWER.items()},
               "Alternating, 3.33 % pre-strain: frequency (Fig. 96, simulated)", REPORT_DIR / "frequency.png")

    stroke_strain = {e: half_stroke(df) for e, df in strained.items()}
    peak_strain = {e: peak_stress(df) for e, df in strained.items()}
    stroke_stress = {s: half_stroke(df) for s, df in stressed.items()}
    peak_prestress = {s: peak_stress(df) for s, df in stressed.items()}
    stroke_freq = {f: half_stroke(df) for f, df in by_frequency.items()}
    band = resistance_band(strained[0.025], 24.5)
    start_strain = {e: float(df.strain_1.iloc[0]) for e, df in strained.items()}

    pct = lambda v: f"{100 * v:.2f}"  # noqa: E731
    rows = [
        Comparison("stroke at 2.5 % pre-strain, 0.1 Hz (+/- %)", "2.1.3.6", "1.8", pct(stroke_strain[0.025]),
                   f"{100 * stroke_strain[0.025] - 1.8:+.2f}", "released pre-strain: " + pct(start_strain[0.025]) + " %"),
        Comparison("peak stress at 2.5 % pre-strain (MPa)", "2.1.3.6", "200", f"{peak_strain[0.025] / 1e6:.0f}",
                   f"{peak_strain[0.025] / 1e6 - 200:+.0f}", "first cycle from the twinned state; later cycles lower"),
        Comparison("peak stress at 3.5 % pre-strain (MPa)", "2.1.3.5, Fig. 94 (3.65 %)", "400", f"{peak_strain[0.035] / 1e6:.0f}",
                   f"{peak_strain[0.035] / 1e6 - 400:+.0f}", ""),
        Comparison("stroke against pre-strain 2.5-4.5 % (+/- %)", "2.1.3.5", "roughly constant at 1.8",
                   ", ".join(pct(v) for v in stroke_strain.values()), "differs (grows)",
                   "0.25 W heats the model wire to ~490 K (h = 160 W/m^2K), where sigma_M is ~1 GPa: it always overcomes the opposing wire, and more pre-strain means more M+ to recover"),
        Comparison("stroke against pre-stress 50-200 MPa (+/- %)", "2.1.3.5, Fig. 95", "reduced at higher pre-stress",
                   ", ".join(pct(v) for v in stroke_stress.values()),
                   "agrees" if stroke_stress[200] < stroke_stress[100] else "differs",
                   "load control takes the single crystal from twinned martensite (below the 155 MPa detwinning stress: little stroke) straight to full M+ (200 MPa: full stroke, see next row)"),
        Comparison("peak stress with pre-stress (MPa)", "2.1.3.5, Fig. 95", "up to 400",
                   ", ".join(f"{v / 1e6:.0f}" for v in peak_prestress.values()), "differs at 200 MPa",
                   "a fully M+ opposing wire can only stretch elastically (E_M = 30.9 GPa); the real wire keeps some M- and is polycrystalline"),
        Comparison("stroke at 3.33 %, 0.1 / 0.2 / 0.5 / 1 / 2 Hz (+/- %)", "2.1.3.5, Fig. 96",
                   "1.5 up to 1 Hz; 1.2 at 2 Hz", ", ".join(pct(v) for v in stroke_freq.values()),
                   f"2 Hz: {100 * stroke_freq[2.0] - 1.2:+.2f}",
                   "the hot opposing wire stresses the cooling one far above sigma_A(T), so A -> M+ is stress-driven and the 0.3 s cooling lag does not limit the model's stroke"),
        Comparison("strain range at 24.5 ohm, 2.48 % pre-strain (%)", "2.1.3.6", "1 to 2.3",
                   f"{100 * band[0]:.2f} to {100 * band[1]:.2f}", "",
                   "single crystal: the A/M resistivity step sits at the transformation, not spread over the stroke"),
    ]
    write_json_atomic({"half_stroke_by_prestrain": stroke_strain, "peak_stress_by_prestrain_Pa": peak_strain,
                       "half_stroke_by_prestress": stroke_stress, "peak_stress_by_prestress_Pa": peak_prestress,
                       "half_stroke_by_frequency": stroke_freq, "strain_band_at_24_5_ohm": band},
                      REPORT_DIR / "numbers.json")
    write_report(REPORT_DIR / "README.md", "Opposing SMA pair: dissertation 2.1.3 against sma-opt",
                 "Parameter set `furst2012_opposing`; protocols `opposing_alternating` and `opposing_constant_power` "
                 "(2.1.3.4: 0.3 W stress-free for 10 s, cool 10 s, twinned martensite, pre-strain with release or "
                 "pre-stress, junction locked, then cycles). Strokes are half the range of wire-1 strain over the second "
                 "half of the cycling. Regenerate with `python problems/opposing_study.py`.",
                 rows, ["constant_opposing_power.png", "prestrain.png", "prestress.png", "frequency.png"])
    print((REPORT_DIR / "README.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
