"""Where the single spring's tracking error is made at the power limits: the share of each test wire's true error
that falls in samples whose power sits at the limit that acts against the error.

The benchmark's targets compare the RTI NMPC on the self-calibrated observer with the tuned PI on the wire's
calibrated mapping, per wire. In a sample where the wire is short of the set point while the power is already at its
ceiling (it needs more heat than it may have), or past it while the power is at its minimum (it needs to cool faster
than it does), no controller within the same limits could do more at that instant; whether acting earlier (heating
ahead of the set point, not overshooting before a descent) would have avoided the error is the controller's part, so
a limited error is not all the wire's. This study reruns the benchmark's test wires (reports/bench/mpc.json: its
plan's wire population, seed, calibration, tuned gains and RTI settings, the computation delay measured live as in
the rows, so a run may differ from its row: the report says by how much) for the RTI on the self-calibrated observer
and the PI on the mapping, and splits each run's squared true error (the RMS window: the last three quarters) into
the samples at the maximum power with the wire short of the set point (heating-limited), at the minimum with the
wire past it (cooling-limited), and the rest. On the single spring more power contracts the wire and the position
falls (:data:`HEATING_SIGN`; every run checks it: the position's mean motion in its samples at the maximum power),
so short of the set point while heating is ``true > reference``.

    python problems/saturation_study.py --wires 30 \
        --out reports/mpc/saturation.md --json reports/mpc/saturation.json
    python problems/saturation_study.py --from-json reports/mpc/saturation.json --out reports/mpc/saturation.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from mpc import bench_mpc as bm
from mpc import montecarlo as mc
from mpc.harness import rms_window
from sma_opt.atomic import write_json_atomic, write_text_atomic

SYSTEM = "single_spring"
CONFIGS = (("adaptive", "rti"), ("mapping", "pid"))
#: A power counts as at a limit within this share of the power range of it.
AT_LIMIT_SHARE = 1e-6
#: The sign of the single spring's position change as its wire heats (the position falls as the wire contracts).
HEATING_SIGN = -1.0


def error_split(reference_m: np.ndarray, true_m: np.ndarray, power_W: np.ndarray, limits_W: tuple[float, float],
                time_s: np.ndarray | None = None) -> dict:
    """The RMS window's true error (:func:`mpc.harness.rms_window`: the last three quarters) split by the
    power: ``rms_mm``; ``heating_limited_share`` / ``cooling_limited_share``: the shares of the squared error in
    samples at the maximum power with the wire short of the set point in the heating direction (:data:`HEATING_SIGN`)
    / at the minimum with it past the set point that way; ``at_max_share`` / ``at_min_share``: the shares of the
    window's samples at each limit; ``unlimited_rms_mm``: the RMS over the window with the limited samples' error set
    to zero (a lower bound of the error outside the limits, not an achievable one); ``heating_motion_mm_per_s``: the position's mean rate over the samples at the maximum power (its sign
    should be :data:`HEATING_SIGN`'s; NaN without such samples)."""
    if np.ndim(power_W) != 1:
        raise ValueError(f"error_split: one wire's power (1-D), got an array of shape {np.shape(power_W)}")
    if np.size(reference_m) < 4:
        raise ValueError(f"error_split: a run of at least 4 samples, got {np.size(reference_m)}")
    window = rms_window(np.size(reference_m))
    true = np.asarray(true_m, float)
    error = (np.asarray(reference_m, float) - true)[window]
    power = np.ravel(np.asarray(power_W, float))[window]
    lo, hi = limits_W
    band = AT_LIMIT_SHARE * (hi - lo)
    at_max, at_min = power >= hi - band, power <= lo + band
    short = HEATING_SIGN * error > 0  # the set point lies further in the heating direction
    heating, cooling = at_max & short, at_min & ~short & (error != 0)
    rate = np.gradient(true, time_s)[window] if time_s is not None else None
    squared = error ** 2
    total = float(np.sum(squared))
    share = (lambda mask: float(np.sum(squared[mask]) / total)) if total > 0 else (lambda mask: 0.0)
    unlimited = np.where(heating | cooling, 0.0, squared)
    return {"rms_mm": 1e3 * float(np.sqrt(np.mean(squared))),
            "heating_limited_share": share(heating), "cooling_limited_share": share(cooling),
            "at_max_share": float(np.mean(at_max)), "at_min_share": float(np.mean(at_min)),
            "unlimited_rms_mm": 1e3 * float(np.sqrt(np.mean(unlimited))),
            "heating_motion_mm_per_s": 1e3 * float(np.mean(rate[at_max])) if rate is not None and at_max.any()
            else float("nan")}


def check_heating_direction(split: dict, label: str) -> None:
    """A RuntimeError when a run's position moved against :data:`HEATING_SIGN` on average at the maximum power (the
    split's heating and cooling would be swapped); runs never at the maximum pass."""
    motion = split["heating_motion_mm_per_s"]
    if motion == motion and motion * HEATING_SIGN < 0:
        raise RuntimeError(f"{label}: the position moved {motion:.3g} mm/s on average at the maximum power, against "
                           f"HEATING_SIGN ({HEATING_SIGN:+g})")


def run(bench_json: Path, wires: int, scenarios: tuple[str, ...], log) -> tuple[list[dict], dict]:
    """Every (test wire, set point, configuration) of :data:`CONFIGS`: its :func:`error_split` and the benchmark
    row's per-wire true error of the same run (``bench_rms_mm``)."""
    data = json.loads(bench_json.read_text())
    plan, tuning = data["details"]["plan"], data["details"]["tuning"][SYSTEM]
    gains = {e: bm.tuned_gains(tuning[e]) for e in ("mapping", "observer", "adaptive")}
    changes = bm.rti_changes(tuning["nmpc"], tuning.get("backoff"))
    bench = {(r["scenario"], r["estimator"], r["controller"]): r["per_wire"]["true_tracking_rms_mm"]
             for r in data["rows"] if r["system"] == SYSTEM and "per_wire" in r}
    task = bm.plan_task(plan, SYSTEM, plan["calibration_cycles"])  # the rows' set points
    shared = mc.shared_nmpcs(task)
    rigs, _ = bm.calibrated_rigs(SYSTEM, wires, bm.TEST_SEED, bm.plan_spread(plan, SYSTEM), plan["calibration_cycles"],
                                 True)
    rows = []
    for index, rig in enumerate(rigs):
        for scenario in scenarios:
            for estimator, controller in CONFIGS:
                control = mc.controller_for(rig, task, estimator, controller, gains, shared, changes)
                result = mc.run_one(rig, task, estimator, control, scenario, plan["duration_s"], True,
                                    whole_period=True)
                split = error_split(result.reference_m, result.true_m, result.power_W, result.power_limits_W,
                                    result.time_s)
                check_heating_direction(split, f"wire {index} {scenario} {estimator}/{controller}")
                rows.append({"wire": index, "scenario": scenario, "estimator": estimator, "controller": controller,
                             **split, "bench_rms_mm": bench[(scenario, estimator, controller)][index]})
        log(f"wire {index + 1}/{len(rigs)}: " + "; ".join(
            f"{r['scenario']} {r['estimator']}/{r['controller']} {r['rms_mm']:.3f} mm "
            f"({100 * (r['heating_limited_share'] + r['cooling_limited_share']):.0f} % limited)"
            for r in rows if r["wire"] == index))
    return rows, {"settings": changes.get("adaptive", {}), "gains": gains["mapping"]}


def summary(rows: list[dict], scenario: str) -> dict:
    """Per set point, over the wires: the RTI's ratio to the PI per wire, both controllers' limited shares, and the
    median ratio on the wires where more than half of the RTI's squared error is limited and on the others; the
    largest difference of a run's error from its benchmark row's (mm)."""
    def by(estimator, controller):
        return {r["wire"]: r for r in rows if r["scenario"] == scenario and (r["estimator"], r["controller"])
                == (estimator, controller)}
    rti, pid = by("adaptive", "rti"), by("mapping", "pid")
    wires = sorted(set(rti) & set(pid))
    if not wires:
        raise ValueError(f"summary: no wire with both configurations at {scenario}")
    if any(pid[w]["rms_mm"] <= 0 for w in wires):
        raise ValueError(f"summary: a PI error of zero at {scenario} (no ratio to it)")
    ratio = np.array([rti[w]["rms_mm"] / pid[w]["rms_mm"] for w in wires])
    limited = np.array([rti[w]["heating_limited_share"] + rti[w]["cooling_limited_share"] for w in wires])
    pid_limited = np.array([pid[w]["heating_limited_share"] + pid[w]["cooling_limited_share"] for w in wires])
    mostly = limited > 0.5
    return {"wires": len(wires), "ratio_median": float(np.median(ratio)),
            "limited_share_median": float(np.median(limited)), "pid_limited_share_median": float(np.median(pid_limited)),
            "mostly_limited_wires": int(np.sum(mostly)),
            "ratio_median_mostly_limited": float(np.median(ratio[mostly])) if mostly.any() else float("nan"),
            "ratio_median_others": float(np.median(ratio[~mostly])) if (~mostly).any() else float("nan"),
            "bench_agreement_mm": float(max(abs(r["rms_mm"] - r["bench_rms_mm"]) for r in rows
                                            if r["scenario"] == scenario))}


def report(rows: list[dict], meta: dict, argv: list[str], elapsed_s: float) -> str:
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    lines = ["# The single spring's tracking error at the power limits", "",
             f"Written by `python problems/saturation_study.py {' '.join(argv)}` ({elapsed_s / 60:.0f} min) from the "
             "benchmark's test wires (reports/bench/mpc.json: its wires, calibration, tuned PI gains and RTI settings). "
             "Per wire, the RTI NMPC on the self-calibrated observer and the tuned PI on the calibrated mapping; their "
             "squared true error in the RMS window (the last three quarters) split into samples at the maximum power "
             "with the wire short of the set point (heating-limited), at the minimum power with the wire past it "
             "(cooling-limited), and the rest. At a limited sample no controller within the same limits could do more "
             "at that instant, but acting earlier might have avoided it, so a limited error is not all the wire's. A "
             "wire counts as mostly limited when more than half of the RTI's squared error is limited. The computation "
             "delay is measured live, as in the benchmark's rows, so a run may differ from its row: the last column "
             "says by how much.", "",
             f"RTI settings: {bm._settings_text(meta['settings'])}; PI gains on the mapping (kp, ki, kd): "
             f"{', '.join(f'{g:g}' for g in meta['gains'])}.", "",
             "| set point | wires | RTI / PI, median | RTI's limited share, median | PI's limited share, median | "
             "mostly limited wires | RTI / PI on those | on the others | largest difference from the benchmark's "
             "rows (mm) |", "|---|---|---|---|---|---|---|---|---|"]
    for scenario in scenarios:
        s = summary(rows, scenario)
        lines.append(f"| {scenario} | {s['wires']} | {s['ratio_median']:.2f} | {100 * s['limited_share_median']:.0f} % | "
                     f"{100 * s['pid_limited_share_median']:.0f} % | {s['mostly_limited_wires']} | "
                     f"{_figure(s['ratio_median_mostly_limited'])} | {_figure(s['ratio_median_others'])} | "
                     f"{s['bench_agreement_mm']:.4f} |")
    lines += ["", "Per wire (RTI error mm, heating- / cooling-limited share; PI error mm; ratio):", ""]
    for scenario in scenarios:
        cells = []
        for w in sorted({r["wire"] for r in rows if r["scenario"] == scenario}):
            rti = next(r for r in rows if (r["wire"], r["scenario"], r["controller"]) == (w, scenario, "rti"))
            pid = next(r for r in rows if (r["wire"], r["scenario"], r["controller"]) == (w, scenario, "pid"))
            cells.append(f"{w}: {rti['rms_mm']:.3f} ({100 * rti['heating_limited_share']:.0f} / "
                         f"{100 * rti['cooling_limited_share']:.0f} %), {pid['rms_mm']:.3f}, "
                         f"{rti['rms_mm'] / pid['rms_mm']:.2f}")
        lines.append(f"- {scenario}: " + "; ".join(cells))
    return "\n".join(lines) + "\n"


def _figure(value: float) -> str:
    """A ratio to two decimals, or "-" where no wire had it (NaN)."""
    return f"{value:.2f}" if value == value else "-"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", default="reports/bench/mpc.json", help="the benchmark JSON whose wires and tuning")
    parser.add_argument("--wires", type=int, default=30, help="the first N test wires (default 30)")
    parser.add_argument("--scenarios", nargs="+", default=list(bm.TRACKING_TARGET_SCENARIOS[SYSTEM]),
                        choices=list(mc.SCENARIOS[SYSTEM]))
    parser.add_argument("--out", default=None, help="markdown report")
    parser.add_argument("--json", default=None, help="every run's numbers")
    parser.add_argument("--from-json", default=None, metavar="JSON",
                        help="write the report of an earlier run's JSON (to --out) instead of running")
    args = parser.parse_args(argv)
    if args.from_json:
        data = json.loads(Path(args.from_json).read_text())
        text = report(data["rows"], data["meta"], data["argv"], data["elapsed_s"])
        print(text)
        if args.out:
            write_text_atomic(text, Path(args.out))
        return
    if not 1 <= args.wires <= 30:
        parser.error(f"--wires must be 1 to 30 (the benchmark's test wires), got {args.wires}")
    argv = list(argv if argv is not None else sys.argv[1:])
    begin = time.time()

    def log(message):
        print(f"[{time.time() - begin:6.0f} s] {message}", flush=True)

    rows, meta = run(Path(args.bench), args.wires, tuple(args.scenarios), log)
    elapsed = time.time() - begin
    text = report(rows, meta, argv, elapsed)
    print(text)
    if args.json:
        write_json_atomic({"rows": rows, "meta": meta, "argv": argv, "elapsed_s": elapsed}, Path(args.json))
    if args.out:
        write_text_atomic(text, Path(args.out))


if __name__ == "__main__":
    main()
