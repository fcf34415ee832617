"""Why the RTI NMPC answers some opposing set-point steps late, and how much the stall search's margin costs.

Diagnosis (session 15, opposing test wires 1 and 17 of seed 2, the benchmark's self-calibrated observer on three
sub-populations and the RTI on the calibrated constants): before a step up the plan holds both wires at their
minimum power. Along that cold plan the transformation rates, and with them the position's sensitivity to the
powers, are exponentially small, so the Gauss-Newton step does not start heating when the step enters the preview.
The stall search (:meth:`mpc.nmpc.NonlinearMPC._stall_search_step`) then prices its constant-power candidates every
few samples, but replaces the plan only when a candidate is cheaper by ``MpcSettings.reseed_improvement`` (10 %):
before the step no candidate is cheaper at all (heating now would leave the lower level early), and after it the
best constant plan is only a few per cent cheaper for the first 0.1-0.2 s, so the wire starts moving 0.15-0.4 s
late.

This study runs set points (default the ``Step``; ``--scenarios`` adds the sinusoids, whose runs show what the
margin does where no step is answered) on test wires of a system (default the opposing pair) with the RTI on the
self-calibrated observer (the benchmark's settings for that row, reports/bench/mpc.json) for each margin given, the
computation time not delaying the plant (``compute_delay=False``: runs repeatable, the columns differ by the setting
only). Per run: the true and estimate tracking error (the benchmark's window, last three quarters), the delay from
each step of the set point to the wire's first tenth of the way (s; steps only), the reseeds, the hottest wire and
the most loaded.

    PYTHONPATH=. python problems/step_reseed_study.py --wires 10 --margins 0.1 0.03 0 \\
        --scenarios Step "1.0 Hz" "2.0 Hz" --out reports/mpc/step_reseed.md --json reports/mpc/step_reseed.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mpc import montecarlo as mc
from mpc.bench_mpc import TEST_SEED, calibrated_rigs, plan_spread
from sma_opt.atomic import write_json_atomic, write_text_atomic

ROOT = Path(__file__).resolve().parents[1]


#: A change of the set point between two samples larger than this (m) is a step (a 2 Hz sinusoid of 0.4 mm moves
#: at most 13 um per sample at 400 Hz; the steps jump 0.3-0.6 mm).
STEP_JUMP_M = 1e-4


def response_delays(result) -> list[float]:
    """Seconds from each step of the set point inside the run (a jump above :data:`STEP_JUMP_M`) to the true position's
    first tenth of the way towards the new level, before the next step (NaN if it does not get there); none for a
    sinusoid, nor for a set point in the plane (the nozzle's)."""
    if np.ndim(result.reference_m) > 1 and np.shape(result.reference_m)[1] > 1:
        return []
    t = result.time_s - result.time_s[0]
    ref, true = np.ravel(result.reference_m), np.ravel(result.true_m)
    steps = list(np.flatnonzero(np.abs(np.diff(ref)) > STEP_JUMP_M) + 1)
    delays = []
    for k, end in zip(steps, steps[1:] + [ref.size]):
        start, target = true[k], ref[k]
        towards = (true[k:end] - start) * np.sign(target - start)
        moved = np.flatnonzero(towards >= 0.1 * abs(target - start))
        delays.append(float(t[k + moved[0]] - t[k]) if moved.size else float("nan"))
    return delays


def estimator_of(system: str) -> str:
    """The estimator of the benchmark's headline RTI rows: the self-calibrated observer where built, else the
    nominal observer (the nozzle)."""
    return "adaptive" if system in mc.SELF_CALIBRATING else "observer"


def run(system: str, n_wires: int, margins: list[float], scenarios: list[str], duration_s: float, log) -> list[dict]:
    """Every (set point, margin) run of the first ``n_wires`` test wires of ``system`` whose calibration succeeds
    (:func:`mpc.bench_mpc.calibrated_rigs`: the benchmark's test wires), as in the benchmark: its
    plants (polycrystalline or not, the committed plan's), the RTI on the self-calibrated observer where the system
    has one (:data:`mpc.montecarlo.SELF_CALIBRATING`), else on the nominal observer, with that row's settings."""
    unknown = [s for s in scenarios if s not in mc.SCENARIOS.get(system, ())]
    if unknown or system not in mc.SCENARIOS:
        raise ValueError(f"step_reseed_study: system must be one of {', '.join(mc.SCENARIOS)} and scenarios of "
                         f"{', '.join(mc.SCENARIOS.get(system, ()))}; got {system} and {', '.join(unknown)}")
    estimator = estimator_of(system)
    task = mc.nominal_task(system, 2)
    bench = json.loads((ROOT / "reports/bench/mpc.json").read_text())
    row = next(r for r in bench["rows"] if r["system"] == system and r["scenario"] == scenarios[0]
               and r["estimator"] == estimator and r["controller"] == "rti")
    changes = row.get("nmpc_settings", {})
    spread = plan_spread(bench["details"]["plan"], system)
    self_calibrate = estimator == "adaptive"
    shared = None if self_calibrate else mc.shared_nmpcs(task, mc.model_controllers(task, ("rti",)))
    out = []
    rigs, rejected = calibrated_rigs(system, n_wires, TEST_SEED, spread, 2, self_calibrate)
    for why in rejected:  # as the benchmark: a wire whose calibration finds no stroke is replaced by the next
        log(f"{system} wire {why['index']} rejected: {why['why']}")
    for rig in rigs:
        wire = rig.wire
        rti = rig.adaptive_rti(task, changes) if self_calibrate else mc.controller_for(
            rig, task, estimator, "rti", {}, shared, {estimator: changes})
        base = rti.settings
        for scenario, margin in ((sc, m) for sc in scenarios for m in margins):
            rti.settings = replace(base, reseed_improvement=margin)
            reseeds = rti.reseeds
            result = mc.run_one(rig, task, estimator, rti, scenario, duration_s, compute_delay=False,
                                whole_period=True)
            metrics = result.metrics()
            out.append({"system": system, "scenario": scenario, "wire": wire.index, "margin": margin,
                        "estimator": estimator,
                        "true_tracking_rms_mm": metrics["true_tracking_rms_mm"],
                        "estimate_tracking_rms_mm": metrics["estimate_tracking_rms_mm"],
                        "measurement_rms_mm": metrics["measurement_rms_mm"],
                        "delays_s": response_delays(result), "reseeds": rti.reseeds - reseeds,
                        "peak_temperature_K": float(np.nanmax(result.peak_temperature_K)),
                        "peak_stress_MPa": 1e-6 * float(np.nanmax(result.peak_stress_Pa))})
            log(f"{system} wire {wire.index} {scenario} margin {margin:g}: true {out[-1]['true_tracking_rms_mm']:.4f} mm, delays "
                f"{[round(d, 3) for d in out[-1]['delays_s']]} s, reseeds {out[-1]['reseeds']}, "
                f"{out[-1]['peak_temperature_K']:.1f} K, {out[-1]['peak_stress_MPa']:.0f} MPa")
        rti.settings = base
    return out


def _stat(values) -> str:
    v = np.array([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    return f"{np.median(v):.4f} ({np.percentile(v, 90):.4f})" if v.size else "-"


def runs_of(saved: dict) -> list[dict]:
    """The runs (``argv``, ``elapsed_s``, an optional ``note``) behind a saved JSON: one run's own, or a merge's."""
    if "runs" in saved:
        return list(saved["runs"])
    return [{"argv": saved["argv"], "elapsed_s": saved["elapsed_s"], **({"note": saved["note"]} if "note" in saved
                                                                        else {})}]


def report(rows: list[dict], margins: list[float], runs: list[dict]) -> str:
    """The markdown report of ``rows`` from ``runs`` (each: ``argv``, ``elapsed_s``, optional ``note``)."""
    wires_of = {system: sorted({r["wire"] for r in rows if r.get("system", "opposing") == system})
                for system in dict.fromkeys(r.get("system", "opposing") for r in rows)}
    systems = list(dict.fromkeys(r.get("system", "opposing") for r in rows))
    scenarios = list(dict.fromkeys(r.get("scenario", "Step") for r in rows))
    lines = ["# The RTI NMPC's late answer to set-point steps: the stall search's margin", "",
             "Written by " + "; ".join(f"`python problems/step_reseed_study.py {' '.join(r['argv'])}` "
                                       f"({r['elapsed_s'] / 60:.0f} min)" for r in runs)
             + ". Test wires of seed " + f"{TEST_SEED} ("
             + "; ".join(f"{system}: {', '.join(map(str, w))}" for system, w in wires_of.items()) + ") "
             "with the benchmark's plants (the nozzle's: single crystals), self-calibrated as in the benchmark (2 cycles) "
             "and the RTI on the calibrated constants (the nozzle, without a self-calibration: the nominal observer "
             "and the RTI on the nominal constants), with the benchmark row's settings (reports/bench/mpc.json), the "
             "margin "
             "`MpcSettings.reseed_improvement` varied; 2 s per set point (a sinusoid's window holds a whole period), "
             "the computation time not delaying the plant (`compute_delay=False`, unlike the benchmark: repeatable "
             "runs). The diagnosis is in the study's docstring.", "",
             "Median (90th percentile) over the wires: true tracking and the estimate's tracking (mm RMS over the "
             "last three quarters), the delay from a step of the set point to the wire's first tenth of the way (s, "
             "every step inside the runs), reseeds per run, the hottest wire (K) and the most loaded (MPa).", "",
             "| system | set point | margin | wires | true tracking | estimate tracking | step delay | reseeds | "
             "hottest K | most loaded MPa |", "|---|---|---|---|---|---|---|---|---|---|"]
    for system in systems:
        for scenario in scenarios:
            for margin in margins:
                sel = [r for r in rows if r.get("system", "opposing") == system
                       and r.get("scenario", "Step") == scenario and r["margin"] == margin]
                if not sel:
                    continue
                # steps only (a run of this study before STEP_JUMP_M counted every sample of a sinusoid)
                delays = [d for r in sel for d in r["delays_s"]] if scenario == "Step" else []
                late = sum(1 for d in delays if not np.isfinite(d))
                delay_cell = (_stat(delays) + (f"; {late} never within the run" if late else "")) if delays else "-"
                lines.append(f"| {system} | {scenario} | {margin:g} | {len(sel)} | "
                             f"{_stat([r['true_tracking_rms_mm'] for r in sel])} | "
                             f"{_stat([r['estimate_tracking_rms_mm'] for r in sel])} | {delay_cell} | "
                             f"{np.mean([r['reseeds'] for r in sel]):.1f} | "
                             f"{max(r['peak_temperature_K'] for r in sel):.1f} | "
                             f"{max(r['peak_stress_MPa'] for r in sel):.0f} |")
    lines += ["", "Per wire, true tracking (mm) by set point and margin:", "",
              "| system | wire | " + " | ".join(f"{sc}, {m:g}" for sc in scenarios for m in margins) + " |",
              "|---|---|" + "---|" * (len(scenarios) * len(margins))]
    for system in systems:
        for w in wires_of[system]:
            cells = [next((f"{r['true_tracking_rms_mm']:.4f}" for r in rows if r.get("system", "opposing") == system
                           and r["wire"] == w and r.get("scenario", "Step") == sc and r["margin"] == m), "-")
                     for sc in scenarios for m in margins]
            lines.append(f"| {system} | {w} | " + " | ".join(cells) + " |")
    notes = [f"- `{' '.join(r['argv'])}`: {r['note']}" for r in runs if r.get("note")]
    if notes:
        lines += ["", "Notes on the runs:", "", *notes]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="opposing", help="single_spring or opposing")
    parser.add_argument("--wires", type=int, default=10, help="test wires (the first of seed 2)")
    parser.add_argument("--scenarios", nargs="+", default=["Step"], help="set points (the system's)")
    parser.add_argument("--margins", type=float, nargs="+", default=[0.1, 0.03, 0.0],
                        help="MpcSettings.reseed_improvement values (the first: the default)")
    parser.add_argument("--duration", type=float, default=2.0, help="seconds per run")
    parser.add_argument("--out", default=None, help="markdown report")
    parser.add_argument("--json", default=None, help="every run's figures")
    parser.add_argument("--from-json", nargs="+", default=None,
                        help="write the report from --json files of earlier runs (several: merged, and --json writes "
                             "the merge)")
    args = parser.parse_args(argv)
    if args.from_json:
        saved = [json.loads(Path(path).read_text()) for path in args.from_json]
        rows = [r for one in saved for r in one["rows"]]
        runs = [run for one in saved for run in runs_of(one)]
        margins = sorted(dict.fromkeys(r["margin"] for r in rows), reverse=True)
        text = report(rows, margins, runs)
        print(text)
        if args.json:
            write_json_atomic({"runs": runs, "rows": rows}, Path(args.json))
        if args.out:
            write_text_atomic(text, Path(args.out))
        return
    begin = time.time()

    def log(message: str) -> None:
        print(f"[{time.time() - begin:6.0f} s] {message}", file=sys.stderr, flush=True)

    rows = run(args.system, args.wires, args.margins, args.scenarios, args.duration, log)
    argv = list(argv if argv is not None else sys.argv[1:])
    elapsed = time.time() - begin
    text = report(rows, args.margins, [{"argv": argv, "elapsed_s": elapsed}])
    print(text)
    if args.json:
        write_json_atomic({"argv": argv, "elapsed_s": elapsed, "rows": rows}, Path(args.json))
    if args.out:
        write_text_atomic(text, Path(args.out))


if __name__ == "__main__":
    main()
