"""Does the self-calibrated observer survive wires whose grains spread wider or narrower than a Flexinol wire's?

Every polycrystalline plant of the benchmark's population (:mod:`mpc.population`) spreads its sub-populations'
transformation stresses by the same share of its hysteresis width (:data:`mpc.population.POLYCRYSTAL_STRESS_SPREAD`,
matched to the one Flexinol wire we have data of), while the opposing pair's self-calibrated observer runs on three
sub-populations spread as that wire's (:data:`mpc.self_calibration.OBSERVER_GRAINS`): a wire of another batch, whose
grains spread otherwise, is what neither the population nor the observer has seen. This study rebuilds the
benchmark's first test wires (seed 2: every other constant and the sensor as drawn) with that spread times each
factor given, self-calibrates each as the benchmark does (2 cycles) and runs, per set point, the tuned PI/PID on the
wire's calibrated mapping and the RTI NMPC on the self-calibrated observer, with the gains and settings of the
committed benchmark (reports/bench/mpc.json; nothing retuned), the computation time not delaying the plant
(repeatable runs). Per run: the true tracking error, the measurement error (plant - estimate), the hottest wire and
the most loaded.

    PYTHONPATH=. python problems/grain_spread_study.py --system opposing --wires 6 --factors 0.5 1 2 \\
        --out reports/mpc/grain_spread.md --json reports/mpc/grain_spread.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from mpc import montecarlo as mc
from mpc.bench_mpc import FULL, TEST_SEED, tuned_gains
from mpc.nmpc import MpcSettings
from mpc.population import POLYCRYSTAL_STRESS_SPREAD, WireSpread, draw
from sma_opt.atomic import write_json_atomic, write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
#: The configurations run: (estimator, controller) as in the benchmark's rows.
CONFIGS = (("mapping", "pid"), ("adaptive", "rti"))


def committed_settings(system: str, bench: dict) -> tuple[tuple[float, float, float], dict]:
    """The committed benchmark's tuned gains of the PI/PID on the mapping and the RTI's settings on the
    self-calibrated observer (its back-off included) for ``system``."""
    tuned = bench["details"]["tuning"][system]["mapping"]
    row = next(r for r in bench["rows"] if r["system"] == system and r["estimator"] == "adaptive"
               and r["controller"] == "rti" and "skipped" not in r)
    return tuned_gains(tuned), dict(row.get("nmpc_settings", {}))


def run(system: str, n_wires: int, factors: list[float], scenarios: list[str], duration_s: float, log) -> list[dict]:
    """Every (factor, wire, set point, configuration) run; a wire whose calibration finds no stroke is recorded as
    rejected (``rejected`` says why) with no runs."""
    unknown = [s for s in scenarios if s not in mc.SCENARIOS.get(system, ())]
    grained = [s for s in mc.SELF_CALIBRATING if FULL["polycrystal"].get(s)]  # the benchmark's polycrystalline plants
    if system not in grained or unknown or not all(0.0 < f * POLYCRYSTAL_STRESS_SPREAD <= 2.0 for f in factors):
        raise ValueError(f"grain_spread_study: system must be one of {', '.join(grained)}, scenarios of "
                         f"{', '.join(mc.SCENARIOS.get(system, ()))} and factors in (0, "
                         f"{2.0 / POLYCRYSTAL_STRESS_SPREAD:.1f}]; got {system}, {unknown}, {factors}")
    bench = json.loads((ROOT / "reports/bench/mpc.json").read_text())
    gains, changes = committed_settings(system, bench)
    task = mc.nominal_task(system, 2)
    out = []
    for factor in factors:
        spread = WireSpread(polycrystal_stress_spread=factor * POLYCRYSTAL_STRESS_SPREAD)
        for wire in draw(system, n_wires, TEST_SEED, spread):
            base = {"system": system, "factor": factor, "wire": wire.index}
            try:
                rig = mc.prepare_rig(system, wire, 2, self_calibrate=True)
            except ValueError as error:  # no stroke: rejected as at incoming inspection
                out.append({**base, "rejected": str(error)})
                log(f"factor {factor:g} wire {wire.index}: rejected ({error})")
                continue
            for scenario in scenarios:
                for estimator, controller in CONFIGS:
                    control = (rig.adaptive_rti(task, changes) if controller == "rti"
                               else mc.make_pid(task, gains, rig.plant.rate_hz))
                    result = mc.run_one(rig, task, estimator, control, scenario, duration_s, compute_delay=False,
                                        whole_period=True)
                    metrics = result.metrics()
                    out.append({**base, "scenario": scenario, "estimator": estimator, "controller": controller,
                                "true_tracking_rms_mm": metrics["true_tracking_rms_mm"],
                                "measurement_rms_mm": metrics["measurement_rms_mm"],
                                "peak_temperature_K": float(np.nanmax(result.peak_temperature_K)),
                                "peak_stress_MPa": 1e-6 * float(np.nanmax(result.peak_stress_Pa))})
                    log(f"factor {factor:g} wire {wire.index} {scenario} {controller} on the {estimator}: true "
                        f"{out[-1]['true_tracking_rms_mm']:.4f} mm, measurement {out[-1]['measurement_rms_mm']:.4f} "
                        f"mm, {out[-1]['peak_temperature_K']:.1f} K, {out[-1]['peak_stress_MPa']:.0f} MPa")
    return out


def _stat(values) -> str:
    v = np.asarray(values, dtype=float)
    return f"{np.median(v):.4f} ({np.percentile(v, 90):.4f})" if v.size else "-"


def summary(rows: list[dict]) -> list[dict]:
    """Per (factor, set point): the wires run, and per configuration the median and 90th percentile of the true
    tracking and measurement errors (mm), the hottest and most loaded wire; the medians over wires of the RTI's
    true tracking and of the observer's measurement error, each over the mapping PI/PID's on the same wire."""
    out = []
    for factor in dict.fromkeys(r["factor"] for r in rows):
        for scenario in dict.fromkeys(r["scenario"] for r in rows if "scenario" in r):
            sel = [r for r in rows if r["factor"] == factor and r.get("scenario") == scenario]
            by = {c: {r["wire"]: r for r in sel if (r["estimator"], r["controller"]) == c} for c in CONFIGS}
            wires = sorted(set(by[CONFIGS[0]]) & set(by[CONFIGS[1]]))
            entry = {"factor": factor, "scenario": scenario, "wires": len(wires),
                     "rejected": sum(1 for r in rows if r["factor"] == factor and "rejected" in r)}
            for c in CONFIGS:
                runs = [by[c][w] for w in wires]
                entry["/".join(c)] = {k: [r[k] for r in runs] for k in ("true_tracking_rms_mm", "measurement_rms_mm",
                                                                         "peak_temperature_K", "peak_stress_MPa")}
            ours, theirs = entry["adaptive/rti"], entry["mapping/pid"]
            entry["tracking_ratio_median"] = float(np.median(np.divide(ours["true_tracking_rms_mm"],
                                                                       theirs["true_tracking_rms_mm"])))
            entry["measurement_ratio_median"] = float(np.median(np.divide(ours["measurement_rms_mm"],
                                                                          theirs["measurement_rms_mm"])))
            out.append(entry)
    return out


def report(rows: list[dict], argv: list[str], elapsed_s: float) -> str:
    limits = MpcSettings()
    system = rows[0]["system"]
    wires = sorted({r["wire"] for r in rows})
    lines = ["# Wires whose grains spread otherwise: the self-calibrated observer and the RTI", "",
             f"Written by `python problems/grain_spread_study.py {' '.join(argv)}` ({elapsed_s / 60:.0f} min). "
             f"{system} test wires {', '.join(map(str, wires))} of seed {TEST_SEED}, each rebuilt with "
             f"its grains' transformation stresses spread by the factor times the population's "
             f"{POLYCRYSTAL_STRESS_SPREAD:g} hysteresis widths (1: the benchmark's plants), every other constant as "
             "drawn; self-calibrated as in the benchmark (2 cycles); the PI/PID on the calibrated mapping and the RTI on "
             "the self-calibrated observer with the committed benchmark's gains and settings (reports/bench/mpc.json, "
             "not retuned); 2 s per set point, the computation time not delaying the plant. Why: the study's "
             "docstring.", "",
             "Median (90th percentile) over the wires, mm RMS over the last three quarters; the ratios are medians over "
             "the wires of the RTI's (observer's) figure over the mapping PI/PID's on the same wire; the hottest wire "
             f"and the most loaded of every run (the limits: {limits.temperature_max_K:g} K, "
             f"{limits.stress_max_Pa * 1e-6:g} MPa).", "",
             "| factor | set point | wires (rejected) | PI/PID on the mapping: true | its measurement | RTI on the "
             "observer: true | its measurement | tracking ratio | measurement ratio | hottest K | most loaded MPa |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in summary(rows):
        pid, rti = e["mapping/pid"], e["adaptive/rti"]
        hottest = max(pid["peak_temperature_K"] + rti["peak_temperature_K"])
        loaded = max(pid["peak_stress_MPa"] + rti["peak_stress_MPa"])
        lines.append(f"| {e['factor']:g} | {e['scenario']} | {e['wires']} ({e['rejected']}) | "
                     f"{_stat(pid['true_tracking_rms_mm'])} | {_stat(pid['measurement_rms_mm'])} | "
                     f"{_stat(rti['true_tracking_rms_mm'])} | {_stat(rti['measurement_rms_mm'])} | "
                     f"{e['tracking_ratio_median']:.2f} | {e['measurement_ratio_median']:.2f} | "
                     f"{hottest:.1f} (RTI {max(rti['peak_temperature_K']):.1f}) | "
                     f"{loaded:.0f} (RTI {max(rti['peak_stress_MPa']):.0f}) |")
    rejected = [r for r in rows if "rejected" in r]
    if rejected:
        lines += ["", "Rejected at calibration: " + "; ".join(f"factor {r['factor']:g} wire {r['wire']}: "
                                                            f"{r['rejected']}" for r in rejected)]
    lines += ["", "Per wire, the observer's measurement error (mm RMS) under the RTI by factor and set point:", "",
              "| wire | " + " | ".join(f"{f:g}, {sc}" for f in dict.fromkeys(r["factor"] for r in rows)
                                      for sc in dict.fromkeys(r["scenario"] for r in rows if "scenario" in r)) + " |"]
    cells = [(f, sc) for f in dict.fromkeys(r["factor"] for r in rows)
             for sc in dict.fromkeys(r["scenario"] for r in rows if "scenario" in r)]
    lines.append("|---|" + "---|" * len(cells))
    for w in wires:
        values = [next((f"{r['measurement_rms_mm']:.4f}" for r in rows if r["wire"] == w and r["factor"] == f
                        and r.get("scenario") == sc and r.get("controller") == "rti"), "-") for f, sc in cells]
        lines.append(f"| {w} | " + " | ".join(values) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="opposing", help="single_spring or opposing")
    parser.add_argument("--wires", type=int, default=6, help="test wires (the first of seed 2)")
    parser.add_argument("--factors", type=float, nargs="+", default=[0.5, 1.0, 2.0],
                        help="the grains' spread over the population's (1: the benchmark's plants)")
    parser.add_argument("--scenarios", nargs="+", default=["1.0 Hz", "Step"], help="set points (the system's)")
    parser.add_argument("--duration", type=float, default=2.0, help="seconds per run")
    parser.add_argument("--out", default=None, help="markdown report")
    parser.add_argument("--json", default=None, help="every run's figures")
    parser.add_argument("--from-json", default=None, help="write the report from a --json file of an earlier run")
    args = parser.parse_args(argv)
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        text = report(saved["rows"], saved["argv"], saved["elapsed_s"])
    else:
        begin = time.time()

        def log(message: str) -> None:
            print(f"[{time.time() - begin:6.0f} s] {message}", file=sys.stderr, flush=True)

        rows = run(args.system, args.wires, args.factors, args.scenarios, args.duration, log)
        saved_argv = list(argv if argv is not None else sys.argv[1:])
        elapsed = time.time() - begin
        text = report(rows, saved_argv, elapsed)
        if args.json:
            write_json_atomic({"argv": saved_argv, "elapsed_s": elapsed, "rows": rows}, Path(args.json))
    print(text)
    if args.out:
        write_text_atomic(text, Path(args.out))


if __name__ == "__main__":
    main()
