"""Opposing SMA pair characterisation (2.1.3, Fig. 92-96): regenerates reports/opposing/.

2.1.3.4 names two strains: the stretch target eps_p0 (Table 10: 2.5-4.5 %) and eps_p1, the strain left
after the release to zero force, "the point from which experiment cycles will begin". The text's
figures (2.48, 3.33 and 3.65 %, 2.1.3.5-2.1.3.6) are eps_p1 values, so the runs compared with them are
locked at those eps_p1: the stretch target that releases to each is found by a secant search
(``pre_strain_for_lock``). The Table 10 sweep by eps_p0 is kept as a second listing.

- constant opposing power (Fig. 92): wire 2 at 0-0.25 W, wire 1 cycled 5 x 0.25 W at 0.1 Hz, locked at 3.33 %;
- alternating actuation at 0.1 Hz, 0.25 W locked at eps_p1 = 2.48, 3.33, 3.65 % (Fig. 94), for Table 10's
  eps_p0 and for the pre-stresses (Fig. 95);
- alternating actuation locked at 3.33 % for 0.1-2 Hz with Table 10's powers (Fig. 96).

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
from sma_opt.protocols import PreStrain, PreTreatment, Protocol, Rest
from sma_opt.protocols.presets import opposing_alternating, opposing_constant_power
from sma_opt.reporting import Comparison, write_report
from sma_opt.simulate import SimulationSettings, simulate

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "opposing"
PRE_STRAINS = (0.025, 0.030, 0.035, 0.040, 0.045)  # Table 10: eps_p0, the stretch targets
LOCK_STRAINS = (0.0248, 0.0333, 0.0365)  # 2.1.3.5-2.1.3.6: eps_p1, where the text's cycles begin
PRE_STRESSES_MPA = (50, 100, 150, 200)  # Table 10
FREQUENCY_POWER = {0.1: 0.25, 0.2: 0.30, 0.5: 0.35, 1.0: 0.40, 2.0: 0.45}  # Table 10
OPPOSING_POWERS_W = (0.0, 0.05, 0.10, 0.15, 0.20, 0.25)


def cycling(result):
    df = result.to_dataframe()
    return df[df.segment == df.segment.max()].reset_index(drop=True)


def run(params, protocol, rate: float = 100.0):
    return cycling(simulate("opposing", params, protocol, settings=SimulationSettings(sample_rate_hz=rate)))


def released_strain(params, pre_strain: float) -> float:
    """Wire-1 strain (fraction) after 2.1.3.4's pre-treatment, a pull to ``pre_strain`` (eps_p0) and the release: eps_p1."""
    protocol = Protocol((PreTreatment(0.3, 10.0, 10.0), PreStrain(pre_strain), Rest(0.5)), "lock search")
    df = simulate("opposing", params, protocol, settings=SimulationSettings(sample_rate_hz=20.0)).to_dataframe()
    return float(df.strain_1.iloc[-1])


def pre_strain_for_lock(params, lock_strain: float, tol: float = 1e-6, max_iter: int = 20) -> float:
    """The stretch target eps_p0 (fraction) whose release leaves the pair at ``lock_strain`` (eps_p1), by secant search.

    On the detwinning plateau the release recovers the elastic strain sigma_plateau / E_M, so eps_p1(eps_p0)
    has unit slope there and the secant converges in two or three steps; ``tol`` is on eps_p1 (fraction).
    """
    x0 = lock_strain
    x1 = lock_strain + 0.005
    f0, f1 = released_strain(params, x0) - lock_strain, released_strain(params, x1) - lock_strain
    for _ in range(max_iter):
        if abs(f1) < tol:
            return x1
        if f1 == f0:
            break
        x0, x1, f0 = x1, x1 - f1 * (x1 - x0) / (f1 - f0), f1
        f1 = released_strain(params, x1) - lock_strain
    if abs(f1) < tol:
        return x1
    raise RuntimeError(f"no stretch target releases to {lock_strain:.4%} (last {x1:.4%}: released {f1 + lock_strain:.4%})")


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


def lock_label(lock: float) -> str:
    return f"eps_p1 = {100 * lock:.2f} %"


def main() -> int:
    params = load_parameters("furst2012_opposing")
    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    targets = {lock: pre_strain_for_lock(params, lock) for lock in LOCK_STRAINS}  # eps_p1 -> eps_p0
    locked = {lock: run(params, opposing_alternating(params, pre_strain=targets[lock])) for lock in LOCK_STRAINS}
    p333 = targets[0.0333]
    opposing = {f"P2 = {p:g} W": run(params, opposing_constant_power(params, p, pre_strain=p333)) for p in OPPOSING_POWERS_W}
    strained = {e: run(params, opposing_alternating(params, pre_strain=e)) for e in PRE_STRAINS}
    stressed = {s: run(params, opposing_alternating(params, pre_strain=None, pre_stress_Pa=s * 1e6)) for s in PRE_STRESSES_MPA}
    by_frequency = {f: run(params, opposing_alternating(params, pre_strain=p333, frequency_hz=f, amplitude_W=p),
                           rate=max(100.0, 200.0 * f)) for f, p in FREQUENCY_POWER.items()}

    plot_group(opposing, "Constant opposing power, locked at 3.33 % (Fig. 92, simulated)", REPORT_DIR / "constant_opposing_power.png")
    plot_group({f"{lock_label(lock)} (eps_p0 = {100 * targets[lock]:.2f} %)": df for lock, df in locked.items()}
               | {f"eps_p0 = {e * 100:g} %": df for e, df in strained.items()},
               "Alternating 0.1 Hz, 0.25 W: pre-strain (Fig. 94, simulated)", REPORT_DIR / "prestrain.png")
    plot_group({f"{s} MPa": df for s, df in stressed.items()}, "Alternating 0.1 Hz, 0.25 W: pre-stress (Fig. 95, simulated)",
               REPORT_DIR / "prestress.png")
    plot_group({f"{f:g} Hz, {p:g} W": by_frequency[f] for f, p in FREQUENCY_POWER.items()},
               "Alternating, locked at 3.33 %: frequency (Fig. 96, simulated)", REPORT_DIR / "frequency.png")

    stroke_locked = {lock: half_stroke(df) for lock, df in locked.items()}
    peak_locked = {lock: peak_stress(df) for lock, df in locked.items()}
    start_locked = {lock: float(df.strain_1.iloc[0]) for lock, df in locked.items()}
    hottest_locked = max(float(df[["temperature_K_1", "temperature_K_2"]].max().max()) for df in locked.values())
    stroke_strain = {e: half_stroke(df) for e, df in strained.items()}
    peak_strain = {e: peak_stress(df) for e, df in strained.items()}
    start_strain = {e: float(df.strain_1.iloc[0]) for e, df in strained.items()}
    stroke_stress = {s: half_stroke(df) for s, df in stressed.items()}
    peak_prestress = {s: peak_stress(df) for s, df in stressed.items()}
    stroke_freq = {f: half_stroke(df) for f, df in by_frequency.items()}
    start_freq = float(by_frequency[0.1].strain_1.iloc[0])
    band = resistance_band(locked[0.0248], 24.5)
    h, e_m = params["convection_coefficient"], params["modulus_martensite"]

    pct = lambda v: f"{100 * v:.2f}"  # noqa: E731
    mpa = lambda v: f"{v / 1e6:.0f}"  # noqa: E731
    low, high = LOCK_STRAINS[0], LOCK_STRAINS[-1]
    rows = [
        Comparison(f"stroke locked at {lock_label(low)}, 0.1 Hz (+/- %)", "2.1.3.5-2.1.3.6", "1.8", pct(stroke_locked[low]),
                   f"{100 * stroke_locked[low] - 1.8:+.2f}",
                   f"stretched to eps_p0 = {pct(targets[low])} %, released to {pct(start_locked[low])} %"),
        Comparison(f"peak stress locked at {lock_label(low)} (MPa)", "2.1.3.5-2.1.3.6", "200", mpa(peak_locked[low]),
                   f"{peak_locked[low] / 1e6 - 200:+.0f}", "highest stress of either wire over the five cycles"),
        Comparison(f"peak stress locked at {lock_label(high)} (MPa)", "2.1.3.5, Fig. 94", "400", mpa(peak_locked[high]),
                   f"{peak_locked[high] / 1e6 - 400:+.0f}",
                   f"stretched to eps_p0 = {pct(targets[high])} %, released to {pct(start_locked[high])} %"),
        Comparison("stroke locked at eps_p1 = " + " / ".join(pct(lock) for lock in LOCK_STRAINS) + " % (+/- %)", "2.1.3.5",
                   "roughly constant at 1.8", ", ".join(pct(v) for v in stroke_locked.values()),
                   "agrees" if max(stroke_locked.values()) - min(stroke_locked.values()) < 0.002 else "differs (grows)",
                   f"0.25 W heats the model wire to {hottest_locked:.0f} K (h = {h:g} W/m^2K), far above the transformation "
                   "temperatures: the heated wire always overcomes the opposing one, and a higher lock means more M+ to recover"),
        Comparison("Table 10 stretch targets eps_p0 = " + ", ".join(f"{100 * e:g}" for e in PRE_STRAINS) + " %: released to (%)",
                   "2.1.3.4, Table 10", "eps_p1 not given per eps_p0", ", ".join(pct(v) for v in start_strain.values()), "",
                   f"the release recovers the elastic strain of the detwinning plateau, about {pct(targets[low] - start_locked[low])} %"),
        Comparison("stroke and peak stress by eps_p0 (Table 10 runs) (+/- %; MPa)", "2.1.3.5", "-",
                   "; ".join(f"{pct(stroke_strain[e])}, {mpa(peak_strain[e])}" for e in PRE_STRAINS), "",
                   "labelled by the stretch target; compare the eps_p1 rows with the text"),
        Comparison("stroke against pre-stress 50-200 MPa (+/- %)", "2.1.3.5, Fig. 95", "reduced at higher pre-stress",
                   ", ".join(pct(v) for v in stroke_stress.values()),
                   "agrees" if stroke_stress[200] < stroke_stress[100] else "differs",
                   "load control takes the single crystal from twinned martensite (below the detwinning stress: little stroke) "
                   "straight to full M+ (200 MPa: full stroke, see next row)"),
        Comparison("peak stress with pre-stress (MPa)", "2.1.3.5, Fig. 95", "up to 400",
                   ", ".join(mpa(v) for v in peak_prestress.values()),
                   "agrees" if max(peak_prestress.values()) <= 450e6 else
                   f"differs at {max(peak_prestress, key=peak_prestress.get)} MPa",
                   f"a fully M+ opposing wire can only stretch elastically (E_M = {e_m / 1e9:.1f} GPa); the real wire keeps "
                   "some M- and is polycrystalline"),
        Comparison(f"stroke locked at 3.33 % (released to {pct(start_freq)} %), 0.1 / 0.2 / 0.5 / 1 / 2 Hz (+/- %)",
                   "2.1.3.5, Fig. 96", "1.5 up to 1 Hz; 1.2 at 2 Hz", ", ".join(pct(v) for v in stroke_freq.values()),
                   f"1 Hz: {100 * stroke_freq[1.0] - 1.5:+.2f}; 2 Hz: {100 * stroke_freq[2.0] - 1.2:+.2f}",
                   "the hot opposing wire stresses the cooling one far above sigma_A(T), so A -> M+ is stress-driven and "
                   "the cooling lag does not limit the model's stroke"),
        Comparison(f"strain range at 24.5 ohm, locked at {lock_label(low)} (%)", "2.1.3.6", "1 to 2.3",
                   f"{100 * band[0]:.2f} to {100 * band[1]:.2f}", "",
                   "single crystal: the A/M resistivity step sits at the transformation, not spread over the stroke"),
    ]
    key = lambda lock: f"{lock:g}"  # noqa: E731
    write_json_atomic({"lock_strain_eps_p1": list(LOCK_STRAINS),
                       "stretch_target_eps_p0_by_lock": {key(k): v for k, v in targets.items()},
                       "start_strain_by_lock": {key(k): v for k, v in start_locked.items()},
                       "half_stroke_by_lock": {key(k): v for k, v in stroke_locked.items()},
                       "peak_stress_by_lock_Pa": {key(k): v for k, v in peak_locked.items()},
                       "peak_temperature_locked_K": hottest_locked,
                       "half_stroke_by_prestrain": stroke_strain, "peak_stress_by_prestrain_Pa": peak_strain,
                       "start_strain_by_prestrain": start_strain,
                       "half_stroke_by_prestress": stroke_stress, "peak_stress_by_prestress_Pa": peak_prestress,
                       "half_stroke_by_frequency": stroke_freq, "start_strain_frequency_runs": start_freq,
                       "strain_band_at_24_5_ohm": band},
                      REPORT_DIR / "numbers.json")
    write_report(REPORT_DIR / "README.md", "Opposing SMA pair: dissertation 2.1.3 against sma-opt",
                 "Parameter set `furst2012_opposing`; protocols `opposing_alternating` and `opposing_constant_power` "
                 "(2.1.3.4: 0.3 W stress-free for 10 s, cool 10 s, twinned martensite, pre-strain with release or "
                 "pre-stress, junction locked, then cycles). 2.1.3.4 stretches the wires to eps_p0 (Table 10's column) and "
                 "releases them to zero force at eps_p1, where the cycles begin; the strains the text reports results for "
                 "(" + ", ".join(pct(lock) for lock in LOCK_STRAINS) + " %) are eps_p1 values, so those runs are locked "
                 "there: the stretch target releasing to each is found by a secant search ("
                 + ", ".join(f"{pct(lock)} % from eps_p0 = {pct(targets[lock])} %" for lock in LOCK_STRAINS)
                 + "). Strokes are half the range of wire-1 strain over the second half of the cycling. Regenerate with "
                 "`python problems/opposing_study.py`.",
                 rows, ["constant_opposing_power.png", "prestrain.png", "prestress.png", "frequency.png"])
    print((REPORT_DIR / "README.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
