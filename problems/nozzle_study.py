"""Nozzle joint characterisation (2.1.4, Fig. 99-111): regenerates reports/nozzle/.

- each actuator of the top joint cycled alone at 0.1 Hz and 0.5 Hz with 0.005 W/mm (Fig. 99-104);
- the alternating "Mercedes star" input at 0.05 Hz (Fig. 110-111).

Figures: power / strain / resistance against tip displacement along the actuator, the tip trace.
Run: ``python problems/nozzle_study.py`` (about ten seconds).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from sma_opt.atomic import write_json_atomic
from sma_opt.parameters import load_parameters
from sma_opt.plotting.save import save_figure
from sma_opt.protocols.presets import nozzle_mercedes, nozzle_single_actuator
from sma_opt.reporting import Comparison, write_report
from sma_opt.simulate import SimulationSettings, simulate
from sma_opt.systems.nozzle import AZIMUTHS

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "nozzle"


def cycling(params, protocol, rate=50.0):
    df = simulate("nozzle", params, protocol, settings=SimulationSettings(sample_rate_hz=rate)).to_dataframe()
    return df[df.segment == df.segment.max()].reset_index(drop=True)


def along(df, actuator: int) -> np.ndarray:
    """Tip displacement (m) resolved into the direction of ``actuator``."""
    phi = AZIMUTHS[actuator - 1]
    return df.tip_x_m.to_numpy() * math.cos(phi) + df.tip_y_m.to_numpy() * math.sin(phi)


def main() -> int:
    params = load_parameters("furst2012_nozzle")
    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    single = {a: cycling(params, nozzle_single_actuator(params, actuator=a)) for a in (1, 2, 3)}
    fast = cycling(params, nozzle_single_actuator(params, actuator=1, frequency_hz=0.5, cycles=10), rate=200.0)
    star = cycling(params, nozzle_mercedes(params))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for a, df in single.items():
        d = 1e3 * along(df, a)
        axes[0].plot(df[f"power_W_{a}"], d, label=f"actuator {a}")
        axes[1].plot(100 * df[f"strain_{a}"], d)
        axes[2].plot(df[f"resistance_ohm_{a}"], d)
    axes[0].set(xlabel="power (W)", ylabel="tip displacement along actuator (mm)", title="power - displacement (Fig. 100-102)")
    axes[1].set(xlabel="strain (%)", title="strain - displacement")
    axes[2].set(xlabel="resistance (ohm)", title="sensor diagram (Fig. 103)")
    axes[0].legend()
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, REPORT_DIR / "single_actuator_0p1hz.png")

    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    axes[0].plot(1e3 * star.tip_x_m, 1e3 * star.tip_y_m)
    axes[0].set(xlabel="x (mm)", ylabel="y (mm)", title="tip trace, Mercedes star at 0.05 Hz (Fig. 111)", aspect="equal")
    for a in (1, 2, 3):
        axes[1].plot(star.time_s - star.time_s.iloc[0], star[f"resistance_ohm_{a}"], label=f"actuator {a}")
    axes[1].set(xlabel="time (s)", ylabel="resistance (ohm)", title="resistances (Fig. 110)")
    axes[1].legend()
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, REPORT_DIR / "mercedes_star.png")

    one = single[1]
    strain_start, strain_min = float(one.strain_1.iloc[0]), float(one.strain_1.min())
    tip_max = {a: float(along(df, a).max()) for a, df in single.items()}
    bend_max = math.degrees(float(one.bending_rad.max()))
    d_fast = along(fast, 1)
    late_min = float(np.min(d_fast[len(d_fast) // 2:]))
    # Mercedes star: where is the tip when the next actuator starts?
    t0 = star.time_s.iloc[0]
    starts = [t0 + k / 0.05 for k in (1, 2)]
    residual = [float(np.hypot(np.interp(t, star.time_s, star.tip_x_m), np.interp(t, star.time_s, star.tip_y_m))) for t in starts]

    rows = [
        Comparison("actuator 1 strain: pre-stressed to fully heated (%)", "2.1.4.3, Fig. 99", "4.1 to about 2",
                   f"{100 * strain_start:.2f} to {100 * strain_min:.2f}", f"{100 * (strain_min - 0.02):+.2f} at the end",
                   "0.005 W/mm heats the model wire (h = 160 W/m^2K) to ~490 K, far past full transformation; the real joint stops it earlier"),
        Comparison("largest tip displacement along actuators 1 / 2 / 3 (mm)", "2.1.4.3", "about 6, 6.0-6.5",
                   ", ".join(f"{1e3 * v:.2f}" for v in tip_max.values()), f"{1e3 * tip_max[1] - 6:+.2f}",
                   "the joint stiffnesses are estimates (see the parameter notes) and the model wire contracts fully; the 20.6 mm tip section is from 1.3.2.1"),
        Comparison("largest bending angle (degrees)", "1.4.1, Fig. 20", "about 16 (measured)", f"{bend_max:.1f}",
                   f"{bend_max - 16:+.1f}", "same cause; the uniform-arc prediction for 4 % to 1 % is 22.2 degrees"),
        Comparison("0.5 Hz: tip returns to zero between cycles", "2.1.4.3, Fig. 104", "no, follows inner loops",
                   f"smallest displacement in the second half: {1e3 * late_min:.2f} mm",
                   "agrees" if late_min > 0.2e-3 else "differs", "cooling (0.3 s time constant) cannot finish in 1 s"),
        Comparison("Mercedes star: tip distance from centre when the next actuator starts (mm)", "2.1.4.3, Fig. 111",
                   "about 0.5", ", ".join(f"{1e3 * r:.2f}" for r in residual), f"{1e3 * residual[0] - 0.5:+.2f}",
                   "slack of the stretched wires is not modelled (the single crystal wire stays taut)"),
    ]
    write_json_atomic({"strain_start": strain_start, "strain_min": strain_min, "tip_max_m": tip_max,
                       "bending_max_deg": bend_max, "fast_late_min_m": late_min, "mercedes_residual_m": residual},
                      REPORT_DIR / "numbers.json")
    write_report(REPORT_DIR / "README.md", "Nozzle joint: dissertation 2.1.4 against sma-opt",
                 "Parameter set `furst2012_nozzle` (wire of Tables 8-9, Table 1 geometry, estimated joint stiffnesses); "
                 "presets `nozzle_single_actuator` and `nozzle_mercedes` (1.3.2.1: 0.0015 W/mm stress-free, cool, twinned; "
                 "160 MPa pre-stress; 0.005 W/mm triangles). Model: `sma_opt.systems.nozzle` (linearised kinematics). "
                 "Regenerate with `python problems/nozzle_study.py`.",
                 rows, ["single_actuator_0p1hz.png", "mercedes_star.png"])
    print((REPORT_DIR / "README.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
