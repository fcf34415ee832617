"""Which wire-to-wire difference costs the nominal observer its accuracy: one factor at a time.

The single SMA-spring's rig is built with one of the population's factors (:mod:`mpc.population`) at the top of
its range (or one sensor non-ideality, or the polycrystal), everything else nominal; the nominal observer
(``ResistanceObserver`` on the nominal constants) runs along the mapping's calibration cycling, then the PI
(the benchmark's tuned observer gains) tracks the 1.0 Hz sinusoid. Measurement errors (estimate against
plant, mm RMS) of the observer and of the wire's own mapping.

    python problems/observer_sensitivity_study.py [--out reports/mpc]

writes ``observer_sensitivity.json`` and ``observer_sensitivity.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mpc import bench_mpc as bm
from mpc import montecarlo as mc
from mpc.plant import SensorOptions
from mpc.population import (
    NOMINAL_SETS,
    POLYCRYSTAL_GRAIN_COUNT,
    POLYCRYSTAL_STRESS_SPREAD,
    SPREAD_PARAMETERS,
    Wire,
    WireSpread,
)
from sma_opt.atomic import write_json_atomic, write_text_atomic
from sma_opt.model.polycrystal import as_polycrystal
from sma_opt.parameters import load_parameters

SYSTEM = "single_spring"


def cases() -> list[tuple[str, dict, SensorOptions, bool]]:
    """(label, factors, sensor, polycrystal) of every case: nominal, each factor at +w, sensor items, polycrystal."""
    nominal = load_parameters(NOMINAL_SETS[SYSTEM])
    spread = WireSpread()
    out = [("nominal", {}, SensorOptions(), False)]
    for name, parameters in SPREAD_PARAMETERS.items():
        width = getattr(spread, name)
        out += [(f"{p} +{width:.0%}", {p: 1.0 + width}, SensorOptions(), False) for p in parameters if p in nominal.entries]
    out += [(f"contact offset +{spread.contact_offset_ohm:g} ohm", {}, SensorOptions(offset_ohm=spread.contact_offset_ohm), False),
            ("drift 1 mohm/s", {}, SensorOptions(drift_ohm_per_s=1e-3), False),
            ("noise, quantisation, one-sample delay", {},
             SensorOptions(noise_ohm=spread.noise_ohm, quantisation_ohm=spread.quantisation_ohm,
                           delay_steps=spread.delay_steps), False),
            (f"polycrystal ({POLYCRYSTAL_GRAIN_COUNT} sub-populations)", {}, SensorOptions(), True)]
    return out


def wire_of(factors: dict, sensor: SensorOptions, polycrystal: bool, label: str) -> Wire:
    nominal = load_parameters(NOMINAL_SETS[SYSTEM])
    values = {k: nominal[k] * f for k, f in factors.items()}
    params = nominal.with_values(source=f"sensitivity case: {label}", **values) if values else nominal
    if polycrystal:  # the population's sub-populations (their spread in the case's own hysteresis widths)
        params = as_polycrystal(params, POLYCRYSTAL_GRAIN_COUNT, POLYCRYSTAL_STRESS_SPREAD,
                                source=f"sensitivity case: {label}")
    every = {p: factors.get(p, 1.0) for ps in SPREAD_PARAMETERS.values() for p in ps if p in nominal.entries}
    return Wire(SYSTEM, 0, 0, params, sensor, every, True)


def main(argv=None) -> None:
    from tqdm import tqdm

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="reports/mpc", help="output folder (default reports/mpc)")
    args = parser.parse_args(argv)
    tuning = json.loads(Path("reports/bench/mpc.json").read_text())["details"]["tuning"][SYSTEM]
    task = mc.nominal_task(SYSTEM, 2)
    rows = []
    for label, factors, sensor, polycrystal in tqdm(cases(), desc="cases", unit="case"):
        rig = mc.prepare_rig(SYSTEM, wire_of(factors, sensor, polycrystal, label), cycles=2)
        row = {"case": label}
        for estimator in ("mapping", "observer"):
            gains = tuning[estimator]
            pid = mc.make_pid(task, bm.tuned_gains(gains), rig.plant.rate_hz)
            row[f"{estimator}_measurement_rms_mm"] = mc.run_one(rig, task, estimator, pid, "1.0 Hz", 4.0).metrics()[
                "measurement_rms_mm"]
        rows.append(row)
    lines = ["# What costs the nominal observer its accuracy (single SMA-spring, 1.0 Hz)", "",
             "Written by `python problems/observer_sensitivity_study.py`. One factor of the wire population at the "
             "top of its range (or one sensor item, or the polycrystal), all else nominal; the nominal observer runs "
             "from the lock through the 2-cycle calibration; the tuned PI tracks the 1.0 Hz sinusoid for 4 s. "
             "Measurement error, mm RMS against the plant.", "",
             "| case | nominal observer | wire's own mapping |", "|---|---|---|"]
    lines += [f"| {r['case']} | {r['observer_measurement_rms_mm']:.4f} | {r['mapping_measurement_rms_mm']:.4f} |"
              for r in rows]
    out = Path(args.out)
    print(f"wrote {write_json_atomic({'name': 'observer_sensitivity', 'rows': rows}, out / 'observer_sensitivity.json')}")
    print(f"wrote {write_text_atomic(chr(10).join(lines) + chr(10), out / 'observer_sensitivity.md')}")


if __name__ == "__main__":
    main()
