"""Why the RTI NMPC tracks worse than the tuned PI on a nearly perfect estimate, and offset-free tracking as the fix.

For each test wire (seed 2, polycrystalline plants) of the single spring and the opposing pair: the rig is
self-calibrated (:func:`mpc.self_calibration.calibrate_rig`, 2 cycles), then each set point (0.2 / 1 / 2 Hz, Step,
2 s) is run with the tuned PI/PID on the wire's linear mapping (reports/bench/mpc.json gains) and with the RTI NMPC on
the calibrated constants fed by the self-calibrated observer, once per ``tracking_integral_per_s`` value (0 = the
plain RTI; one NMPC per wire, its settings swapped between runs: the compiled QP does not depend on them).

Diagnosis columns of every RTI run (last three quarters of the run, as the harness's metrics): the estimate's
tracking error (set point minus the observer's position), its signed mean (a steady offset), the sinusoids'
estimate-tracking error near the reversals (|r - c| > 0.7 a) and between them, rising and falling, and the share of
samples with the power at a limit.

    cd /work/wt/offsetfree && PYTHONPATH=. python problems/rti_tracking_gap_study.py \
        --single 10 --opposing 5 --gains 0 5 --out reports/mpc/rti_tracking_gap.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mpc import bench_mpc as bm
from mpc import montecarlo as mc
from mpc.harness import rms_window
from mpc.nmpc import NonlinearMPC, default_settings
from mpc.population import NOMINAL_SETS, WireSpread, nominal_lock, wire_plant
from mpc.self_calibration import calibrate_rig
from sma_opt.parameters import load_parameters

ROOT = Path(__file__).resolve().parents[1]


def _scalar(a):
    a = np.asarray(a, dtype=float)
    return a if a.ndim == 1 else a[:, 0]


def diagnose(result, task, scenario) -> dict:
    """Where the error is: estimate tracking split by phase, steady offset, power at the limits."""
    tail = rms_window(result.time_s.size)
    r, y, true = _scalar(result.reference_m)[tail], _scalar(result.measured_m)[tail], _scalar(result.true_m)[tail]
    e = r - y
    powers = np.atleast_2d(result.power_W.T).T if result.power_W.ndim == 1 else result.power_W
    limits = np.array(task.limits)
    at_limit = np.any((powers[tail] <= limits[:, 0] + 1e-6) | (powers[tail] >= limits[:, 1] - 1e-6), axis=1)
    out = {"estimate_tracking_mm": 1e3 * float(np.sqrt(np.mean(e ** 2))),
           "estimate_offset_mm": 1e3 * float(np.mean(e)),
           "true_offset_mm": 1e3 * float(np.mean(r - true)),
           "at_limit_share": float(np.mean(at_limit))}
    if scenario != "Step":
        rate = np.gradient(_scalar(result.reference_m), result.time_s)[tail]
        reversal = np.abs(r - task.centre_m) > 0.7 * task.amplitude_m

        def rms(mask):
            return 1e3 * float(np.sqrt(np.mean(e[mask] ** 2))) if np.any(mask) else float("nan")

        out.update({"reversal_mm": rms(reversal), "between_rising_mm": rms(~reversal & (rate > 0)),
                    "between_falling_mm": rms(~reversal & (rate < 0)), "reversal_share": float(np.mean(reversal))})
    return out


def variant(k: str) -> tuple[float, dict]:
    """``"5"`` -> 5 1/s, the default clamp and band; ``"5:0.05"``: clamp 0.05 mm; ``"5:0.1:0.05"``: and band 0.05 mm."""
    rate, _, rest = k.partition(":")
    clamp, _, band = rest.partition(":")
    extra = {} if not clamp else {"tracking_integral_max_m": 1e-3 * float(clamp)}
    if band:
        extra["tracking_integral_band_m"] = 1e-3 * float(band)
    return float(rate), extra


def run_system(system: str, n_wires: int, gains: list[float], duration_s: float, log) -> list[dict]:
    nominal, meta = load_parameters(NOMINAL_SETS[system]), nominal_lock(system)
    task = mc.nominal_task(system, 2)
    tuning = json.loads((ROOT / "reports/bench/mpc.json").read_text())["details"]["tuning"][system]["mapping"]
    pid_gains = bm.tuned_gains(tuning)
    rows = []
    for i, wire in enumerate(WireSpread().draw(system, n_wires, 2)):
        plant = wire_plant(wire, compiled=True)
        mapping, calibration, observer = calibrate_rig(system, plant, nominal, meta, cycles=2)
        rig = mc.Rig(system, plant, mapping, observer, (plant.state.copy(), plant.time_s), wire)
        base = default_settings(system)
        rti = NonlinearMPC(calibration.params, system, meta, list(task.limits), settings=base)
        for scenario in mc.SCENARIOS[system]:
            pid = mc.make_pid(task, pid_gains, plant.rate_hz)
            m = mc.run_one(rig, task, "mapping", pid, scenario, duration_s, compute_delay=False).metrics()
            rows.append({"system": system, "wire": i, "scenario": scenario, "controller": "PI/PID (mapping)",
                         "gain": None, **m})
            for k in gains:
                rate, extra = variant(k)
                rti.settings = replace(base, tracking_integral_per_s=rate, sample_period_s=1.0 / plant.rate_hz, **extra)
                reseeds = rti.reseeds
                result = mc.run_one(rig, task, "observer", rti, scenario, duration_s, compute_delay=False)
                rows.append({"system": system, "wire": i, "scenario": scenario, "controller": "RTI", "gain": k,
                             **result.metrics(), **diagnose(result, task, scenario),
                             "reseeds": rti.reseeds - reseeds, "failures": rti.failures})
                log(f"{system} wire {i} {scenario} k={k}: true {rows[-1]['true_tracking_rms_mm']:.4f} "
                    f"est {rows[-1]['estimate_tracking_mm']:.4f} offset {rows[-1]['estimate_offset_mm']:+.4f} "
                    f"limit {rows[-1]['at_limit_share']:.2f} ctrl {rows[-1].get('controller_median_us', 0):.0f}/"
                    f"{rows[-1].get('controller_p99_us', 0):.0f} us")
    return rows


def _stat(values):
    v = np.array([x for x in values if x is not None and np.isfinite(x)])
    return f"{np.median(v):.4f} ({np.percentile(v, 90):.4f})" if v.size else "-"


def report(rows: list[dict], gains: list[float], args, elapsed_s: float) -> str:
    lines = ["# The RTI NMPC's tracking gap, and offset-free tracking",
             "",
             f"Written by `python problems/rti_tracking_gap_study.py {' '.join(args)}` ({elapsed_s / 60:.0f} min). "
             "Test wires of seed 2 (polycrystalline plants), self-calibrated rigs (2 cycles), 2 s per set point; "
             "the RTI NMPC on the calibrated constants fed by the self-calibrated observer, the PI/PID (tuned gains of "
             "reports/bench/mpc.json) on the wire's linear mapping. Errors in mm RMS over the last three quarters of "
             "the run, median (90th percentile) over the wires. `k` is `MpcSettings.tracking_integral_per_s` "
             "(1/s; 0 = the plain RTI), `k:c:b` the same with `tracking_integral_max_m` = c mm and "
             "`tracking_integral_band_m` = b mm (only estimate errors within b mm are integrated; 10 mm: all). The computation time does "
             "not delay the plant here (`compute_delay=False`, unlike the benchmark): with the delay the runs depend on "
             "the machine's load. `Rig.restart` restores the plant's sensor (noise generator, delay line) with its "
             "state, so every run of a wire reads the same noise: with the delay off the runs are repeatable and the "
             "columns differ only by the setting.",
             "",
             "## True tracking",
             "",
             "| system | scenario | wires | PI/PID (mapping) | " + " | ".join(f"RTI k={k}" for k in gains) + " |",
             "|---|---|---|---|" + "---|" * len(gains)]
    systems = list(dict.fromkeys(r["system"] for r in rows))
    for system in systems:
        for scenario in mc.SCENARIOS[system]:
            sel = [r for r in rows if r["system"] == system and r["scenario"] == scenario]
            pid = [r["true_tracking_rms_mm"] for r in sel if r["gain"] is None]
            cells = [_stat([r["true_tracking_rms_mm"] for r in sel if r["gain"] == k]) for k in gains]
            lines.append(f"| {system} | {scenario} | {len(pid)} | {_stat(pid)} | " + " | ".join(cells) + " |")
    lines += ["", "## Where the RTI's error is", "",
              "Estimate tracking: set point minus the observer's position (what the NMPC sees); offset: its signed "
              "mean (set point above the estimate is positive), and the same for the true position; the sinusoids' "
              "estimate-tracking error near the reversals (|r - c| > 0.7 a, about half the samples) and between them "
              "(rising / falling set point); the share of samples with a power at a limit.", "",
              "| system | scenario | k | true | measurement | estimate tracking | estimate offset | true offset | "
              "reversals | rising | falling | at a power limit | reseeds |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for system in systems:
        for scenario in mc.SCENARIOS[system]:
            for k in gains:
                sel = [r for r in rows if r["system"] == system and r["scenario"] == scenario and r["gain"] == k]
                cols = ["true_tracking_rms_mm", "measurement_rms_mm", "estimate_tracking_mm", "estimate_offset_mm",
                        "true_offset_mm", "reversal_mm", "between_rising_mm", "between_falling_mm", "at_limit_share"]
                cells = [_stat([r.get(c) for r in sel]) for c in cols]
                lines.append(f"| {system} | {scenario} | {k} | " + " | ".join(cells) +
                             f" | {int(np.sum([r['reseeds'] for r in sel]))} |")
    lines += ["", "## The RTI's control call", "",
              "Controller time per sample (us), median over the wires of each run's median and 99th percentile, "
              "pooled over the scenarios (another heavy job shared the 2 cores).", "",
              "| system | k | median | p99 |", "|---|---|---|---|"]
    for system in systems:
        for k in gains:
            sel = [r for r in rows if r["system"] == system and r["gain"] == k]
            lines.append(f"| {system} | {k} | {np.median([r['controller_median_us'] for r in sel]):.0f} | "
                         f"{np.median([r['controller_p99_us'] for r in sel]):.0f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--single", type=int, default=10, help="single-spring wires")
    parser.add_argument("--opposing", type=int, default=5, help="opposing-pair wires")
    parser.add_argument("--gains", nargs="+", default=["0", "5"],
                        help="tracking_integral_per_s values (1/s), each optionally ':clamp' (mm)")
    parser.add_argument("--scenarios", nargs="*", default=None, help="(not used in the report)")
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--out", default=None, help="markdown report")
    parser.add_argument("--json", default=None, help="every run's metrics")
    parser.add_argument("--from-json", default=None, help="write the report from a --json file of an earlier run")
    args = parser.parse_args(argv)
    begin = time.time()

    def log(message):
        print(f"[{time.time() - begin:6.0f} s] {message}", flush=True)

    rows = []
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        rows, argv, elapsed = saved["rows"], saved["argv"], saved["elapsed_s"]
        text = report(rows, args.gains, argv, elapsed)
        print(text)
        if args.out:
            Path(args.out).write_text(text)
        return
    if args.single:
        rows += run_system("single_spring", args.single, args.gains, args.duration, log)
    if args.opposing:
        rows += run_system("opposing", args.opposing, args.gains, args.duration, log)
    argv = argv if argv is not None else sys.argv[1:]
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "argv": argv, "elapsed_s": time.time() - begin},
                                              indent=1, default=float))
    text = report(rows, args.gains, argv, time.time() - begin)
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
