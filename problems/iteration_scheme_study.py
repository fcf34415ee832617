"""How much tracking the real-time iteration gives up against the converged NMPC, and how many Gauss-Newton steps
per sample (``MpcSettings.iterations_per_sample``) win it back, at what time per sample.

Two parts, each system's (single SMA-spring, opposing pair):

1. **Known plant** (what the iteration alone costs): the nominal rig, its own model, its true state fed back, no
   computation delay (:func:`mpc.montecarlo.known_plant_run`), the converged NMPC (Ipopt, compiled) and the RTI with
   1, 2, 3, ... steps per sample, all on the settings of the benchmark's known-plant reference
   (:data:`mpc.bench_mpc.KNOWN_PLANT_CHANGES`; the system's defaults where it has none): like for like, the only
   difference the iteration.
2. **The test population** (what it buys where the targets are measured): the benchmark's first test wires
   (reports/bench/mpc.json: its wires, self-calibration, tuned gains, the RTI's tuned settings and back-off on the
   self-calibrated observer), the RTI with each number of steps and the tuned PI/PID on the wire's calibrated
   mapping, the computation time delaying the plant as in the benchmark's rows (measured live: a run with more steps
   is delayed more). Per wire the ratio to the PI/PID, as the targets.

Times per sample are those of the runs (estimator plus controller; on a known plant the controller alone), on
whatever else the machine ran then; the benchmark's p99 targets are measured alone (``mpc.bench_mpc retime``).

    python problems/iteration_scheme_study.py --iterations 1 2 3 5 --wires 10 \\
        --out reports/mpc/iteration_scheme.md --json reports/mpc/iteration_scheme.json
    python problems/iteration_scheme_study.py --from-json reports/mpc/iteration_scheme.json \\
        --out reports/mpc/iteration_scheme.md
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
from sma_opt.atomic import write_json_atomic, write_text_atomic

SYSTEMS = ("single_spring", "opposing")


def _run_record(result, **labels) -> dict:
    """The numbers a row keeps of one closed-loop run."""
    m = result.metrics()
    return {**labels, "true_tracking_rms_mm": m["true_tracking_rms_mm"], "measurement_rms_mm": m["measurement_rms_mm"],
            "step_median_ms": 1e-3 * m["compute_median_us"], "step_p99_ms": 1e-3 * m["compute_p99_us"],
            "peak_temperature_K": m.get("peak_temperature_K"), "peak_stress_MPa": m.get("peak_stress_MPa")}


def with_iterations(controller, iterations: int):
    """``controller`` (an RTI NMPC) set to ``iterations`` Gauss-Newton steps per sample (its compiled QP does not
    depend on them)."""
    controller.settings = replace(controller.settings, iterations_per_sample=int(iterations))
    return controller


def known_plant_settings(system: str, bench: dict) -> dict:
    """The settings changes both controllers run with on the known plant: the benchmark's known-plant reference's
    (:data:`mpc.bench_mpc.KNOWN_PLANT_CHANGES`) where it has one, else those the benchmark's RTI was tuned to on the
    self-calibrated observer (without its back-off, which is for a wire the model does not know)."""
    if system in bm.KNOWN_PLANT_CHANGES:
        return dict(bm.KNOWN_PLANT_CHANGES[system])
    return dict(bench["details"]["tuning"][system]["nmpc"].get("adaptive", {}).get("changes", {}))


def known_plant(system: str, changes: dict, iterations: list[int], scenarios: tuple[str, ...], duration_s: float,
                cycles: int, log) -> list[dict]:
    """Part 1: the converged NMPC and the RTI at each number of steps on the known plant, both on the settings
    ``changes``, one run per set point."""
    task = mc.nominal_task(system, cycles)
    built = mc.model_controllers(task, ("rti", "converged"), True, rti_changes=changes, converged_changes=changes)
    rig = mc.known_plant_rig(system, cycles)
    runs = [("converged", None)] + [("rti", k) for k in iterations]
    rows = []
    for scenario in scenarios:
        for controller, k in runs:
            begin = time.perf_counter()
            nmpc = built["converged"] if k is None else with_iterations(built["rti"], k)
            failures = nmpc.failures
            result = mc.known_plant_run(system, scenario, duration_s, nmpc, cycles, rig=rig)
            rows.append(_run_record(result, part="known", system=system, scenario=scenario, controller=controller,
                                    iterations=k, failures=int(nmpc.failures - failures), settings=changes))
            log(f"known {system} {scenario} {controller}{'' if k is None else f' x{k}'}: "
                f"{rows[-1]['true_tracking_rms_mm']:.4f} mm, {rows[-1]['step_median_ms']:.2f} / "
                f"{rows[-1]['step_p99_ms']:.2f} ms ({time.perf_counter() - begin:.0f} s)")
    return rows


def population(system: str, bench: dict, wires: int, iterations: list[int], scenarios: tuple[str, ...],
               log) -> tuple[list[dict], dict]:
    """Part 2: on each of the first ``wires`` test wires the tuned PI/PID on the mapping and the RTI on the
    self-calibrated observer at each number of steps, per set point."""
    plan, tuning = bench["details"]["plan"], bench["details"]["tuning"][system]
    gains = {e: bm.tuned_gains(tuning[e]) for e in ("mapping", "observer", "adaptive")}
    changes = bm.rti_changes(tuning["nmpc"], tuning.get("backoff"))
    task = bm.plan_task(plan, system, plan["calibration_cycles"])  # the rows' set points
    shared = mc.shared_nmpcs(task)
    rigs, _ = bm.calibrated_rigs(system, wires, bm.TEST_SEED, bm.plan_spread(plan, system),
                                 plan["calibration_cycles"], True)
    rows = []
    for index, rig in enumerate(rigs):
        for scenario in scenarios:
            pid = mc.controller_for(rig, task, "mapping", "pid", gains, shared, changes)
            result = mc.run_one(rig, task, "mapping", pid, scenario, plan["duration_s"], True, whole_period=True)
            rows.append(_run_record(result, part="population", system=system, wire=index, scenario=scenario,
                                    controller="pid", iterations=None))
            for k in iterations:
                rti = with_iterations(mc.controller_for(rig, task, "adaptive", "rti", gains, shared, changes), k)
                failures = rti.failures
                result = mc.run_one(rig, task, "adaptive", rti, scenario, plan["duration_s"], True, whole_period=True)
                rows.append(_run_record(result, part="population", system=system, wire=index, scenario=scenario,
                                        controller="rti", iterations=k, failures=int(rti.failures - failures)))
        log(f"{system} wire {index + 1}/{len(rigs)}: " + "; ".join(
            f"{r['scenario']} {r['controller']}{'' if r['iterations'] is None else ' x' + str(r['iterations'])} "
            f"{r['true_tracking_rms_mm']:.3f}" for r in rows if r["wire"] == index))
    return rows, {"settings": changes.get("adaptive", {}), "gains": gains["mapping"],
                  "duration_s": plan["duration_s"], "cycles": plan["calibration_cycles"]}


def known_summary(rows: list[dict], system: str, scenario: str, settings: dict) -> dict:
    """Per number of steps on the known plant (the runs on ``settings``): the RTI's error, its ratio to the
    converged NMPC's, and the share of the single iteration's excess over the converged error that the steps
    closed."""
    sel = [r for r in rows if (r["part"], r["system"], r["scenario"]) == ("known", system, scenario)
           and r["settings"] == settings]
    converged = next(r for r in sel if r["controller"] == "converged")
    rti = {r["iterations"]: r for r in sel if r["controller"] == "rti"}
    if 1 not in rti:
        raise ValueError(f"known_summary: no single-iteration run of the {system} at {scenario}")
    ref, one = converged["true_tracking_rms_mm"], rti[1]["true_tracking_rms_mm"]
    out = {"converged_mm": ref, "converged_failures": converged["failures"], "by_iterations": {}}
    for k, r in sorted(rti.items()):
        e = r["true_tracking_rms_mm"]
        out["by_iterations"][k] = {"rms_mm": e, "ratio_to_converged": e / ref,
                                   "gap_closed": (one - e) / (one - ref) if one > ref else float("nan"),
                                   "step_median_ms": r["step_median_ms"], "step_p99_ms": r["step_p99_ms"],
                                   "failures": r["failures"]}
    return out


def population_summary(rows: list[dict], system: str, scenario: str) -> dict:
    """Per number of steps on the test wires: median and 90th percentile of the true error and of its ratio to the
    tuned PI/PID per wire, the time per sample (median over the runs of each run's median and p99), the hottest and
    most loaded sample over the wires."""
    sel = [r for r in rows if (r["part"], r["system"], r["scenario"]) == ("population", system, scenario)]
    pid = {r["wire"]: r["true_tracking_rms_mm"] for r in sel if r["controller"] == "pid"}
    out = {"wires": len(pid), "pid_mm": _stat(list(pid.values())), "by_iterations": {}}
    for k in sorted({r["iterations"] for r in sel if r["controller"] == "rti"}):
        runs = [r for r in sel if r["controller"] == "rti" and r["iterations"] == k]
        out["by_iterations"][k] = {
            "rms_mm": _stat([r["true_tracking_rms_mm"] for r in runs]),
            "ratio_to_pid": _stat([r["true_tracking_rms_mm"] / pid[r["wire"]] for r in runs]),
            "step_median_ms": float(np.median([r["step_median_ms"] for r in runs])),
            "step_p99_ms": float(np.median([r["step_p99_ms"] for r in runs])),
            "hottest_K": max(r["peak_temperature_K"] for r in runs),
            "most_loaded_MPa": max(r["peak_stress_MPa"] for r in runs),
            "failures": int(sum(r["failures"] for r in runs))}
    return out


def _stat(values: list[float]) -> dict:
    v = np.asarray(values, dtype=float)
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"_stat: needs finite values, got {values}")
    return {"median": float(np.median(v)), "p90": float(np.percentile(v, 90))}


def _pair(stat: dict, digits: int = 4) -> str:
    return f"{stat['median']:.{digits}f} / {stat['p90']:.{digits}f}"


def report(rows: list[dict], meta: dict, argvs: list[list[str]], elapsed_s: float) -> str:
    commands = " then ".join(f"`python problems/iteration_scheme_study.py {' '.join(a)}`" for a in argvs)
    lines = ["# More than one Gauss-Newton step per sample: what the real-time iteration gives up", "",
             f"Written by {commands} ({elapsed_s / 60:.0f} min in all). "
             "`k` is `MpcSettings.iterations_per_sample`, the RTI's Gauss-Newton steps per control call (1: the "
             "real-time iteration the benchmark runs). Errors: true tracking, mm RMS over the last three quarters of "
             "each run. Times per sample (ms, median / p99 of the runs) were measured in these runs, with the machine "
             "as it was; the benchmark's p99 targets are timed alone.", ""]
    systems = [s for s in SYSTEMS if any(r["system"] == s for r in rows)]
    known = [r for r in rows if r["part"] == "known"]
    if known:
        lines += ["## On a known plant", "",
                  "The nominal rig, its own model, the true state fed back, no computation delay; the converged NMPC "
                  "(Ipopt, compiled, warm-started, with its escapes from poor local minima) and the RTI on the same "
                  "settings (the column: the benchmark's known-plant reference's where it has one, the opposing pair's; "
                  "the single spring's RTI's tuned ones, and its defaults where the study ran them too). Gap closed: "
                  "the share of the single iteration's excess over the converged error that k steps removed.", "",
                  "| system | settings | set point | converged mm | k | RTI mm | RTI / converged | gap closed | ms per "
                  "sample (median / p99) |", "|---|---|---|---|---|---|---|---|---|"]
        for system in systems:
            mine = [r for r in known if r["system"] == system]
            for settings in [json.loads(t) for t in dict.fromkeys(json.dumps(r["settings"], sort_keys=True)
                                                                  for r in mine)]:
                for scenario in dict.fromkeys(r["scenario"] for r in mine if r["settings"] == settings):
                    s = known_summary(rows, system, scenario, settings)
                    for k, b in s["by_iterations"].items():
                        closed = ("-" if k == 1 or b["gap_closed"] != b["gap_closed"]
                                  else f"{100 * b['gap_closed']:.0f} %")
                        lines.append(f"| {system} | {bm._settings_text(settings)} | {scenario} | "
                                     f"{s['converged_mm']:.4f} | {k} | {b['rms_mm']:.4f} | "
                                     f"{b['ratio_to_converged']:.2f} | {closed} | {b['step_median_ms']:.2f} / "
                                     f"{b['step_p99_ms']:.2f} |")
        lines.append("")
    population_rows = [r for r in rows if r["part"] == "population"]
    if population_rows:
        lines += ["## On the benchmark's test wires", "",
                  "The RTI on the self-calibrated observer with the benchmark's tuned settings and back-off, the tuned "
                  "PI/PID on the wire's calibrated mapping; the computation time delays the plant as in the "
                  "benchmark's rows. Median / 90th percentile over the wires; the ratio is each wire's RTI error over "
                  "its PI/PID's (the targets' ratio); hottest and most loaded: the plant's, over all the wires.", ""]
        for system in systems:
            lines.append(f"- {system}: RTI settings {bm._settings_text(meta['population'][system]['settings'])}; "
                         f"PI/PID gains (kp, ki, kd) "
                         f"{', '.join(f'{g:g}' for g in meta['population'][system]['gains'])}")
        lines += ["", "| system | set point | wires | PI/PID mm | k | RTI mm | RTI / PI/PID | ms per sample "
                  "(median / p99) | hottest K / most loaded MPa | QP failures |", "|---|---|---|---|---|---|---|---|---|---|"]
        for system in systems:
            for scenario in dict.fromkeys(r["scenario"] for r in population_rows if r["system"] == system):
                s = population_summary(rows, system, scenario)
                for k, b in s["by_iterations"].items():
                    lines.append(f"| {system} | {scenario} | {s['wires']} | {_pair(s['pid_mm'])} | {k} | "
                                 f"{_pair(b['rms_mm'])} | {_pair(b['ratio_to_pid'], 2)} | {b['step_median_ms']:.2f} / "
                                 f"{b['step_p99_ms']:.2f} | {b['hottest_K']:.1f} / {b['most_loaded_MPa']:.1f} | "
                                 f"{b['failures']} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", default="reports/bench/mpc.json", help="the benchmark JSON whose wires and tuning")
    parser.add_argument("--systems", nargs="+", default=list(SYSTEMS), choices=list(SYSTEMS))
    parser.add_argument("--iterations", nargs="+", type=int, default=[1, 2, 3], help="steps per sample to run")
    parser.add_argument("--wires", type=int, default=10, help="the first N test wires (0: the known plant only)")
    parser.add_argument("--no-known", action="store_true", help="skip the known-plant part")
    parser.add_argument("--known-defaults", action="store_true",
                        help="also run the known plant on the system's default settings")
    parser.add_argument("--merge", default=None, metavar="JSON",
                        help="keep the rows of an earlier run's JSON beside this run's (the parts and systems this run "
                             "runs replace its own)")
    parser.add_argument("--out", default=None, help="markdown report")
    parser.add_argument("--json", default=None, help="every run's numbers")
    parser.add_argument("--from-json", default=None, metavar="JSON",
                        help="write the report of an earlier run's JSON (to --out) instead of running")
    args = parser.parse_args(argv)
    if args.from_json:
        data = json.loads(Path(args.from_json).read_text())
        text = report(data["rows"], data["meta"], data["argvs"], data["elapsed_s"])
        print(text)
        if args.out:
            write_text_atomic(text, Path(args.out))
        return
    if not 0 <= args.wires <= 30:
        parser.error(f"--wires must be 0 to 30 (the benchmark's test wires), got {args.wires}")
    if 1 not in args.iterations or any(not 1 <= k <= 50 for k in args.iterations):
        parser.error(f"--iterations must include 1 (the RTI the others compare with) and lie in 1..50, got "
                     f"{args.iterations}")
    iterations = sorted(set(args.iterations))
    argv = list(argv if argv is not None else sys.argv[1:])
    bench = json.loads(Path(args.bench).read_text())
    plan = bench["details"]["plan"]
    begin = time.time()

    def log(message):
        print(f"[{time.time() - begin:6.0f} s] {message}", flush=True)

    rows: list[dict] = []
    meta: dict = {"population": {}}
    argvs, earlier_s = [argv], 0.0
    if args.merge:
        earlier = json.loads(Path(args.merge).read_text())
        rerun = {(part, system) for system in args.systems
                 for part, runs in (("known", not args.no_known), ("population", args.wires > 0)) if runs}
        rows = [r for r in earlier["rows"] if (r["part"], r["system"]) not in rerun]  # this run's parts replace
        meta = earlier["meta"]
        argvs, earlier_s = earlier["argvs"] + [argv], earlier["elapsed_s"]
    for system in args.systems:
        scenarios = bm.TRACKING_TARGET_SCENARIOS[system]
        grids = [] if args.no_known else [known_plant_settings(system, bench)] + ([{}] if args.known_defaults else [])
        for changes in grids:
            rows += known_plant(system, changes, iterations, scenarios, plan["duration_s"], plan["calibration_cycles"],
                                log)
        if args.wires:
            found, meta["population"][system] = population(system, bench, args.wires, iterations, scenarios, log)
            rows += found
    elapsed = earlier_s + time.time() - begin
    text = report(rows, meta, argvs, elapsed)
    print(text)
    if args.json:
        write_json_atomic({"rows": rows, "meta": meta, "argvs": argvs, "elapsed_s": elapsed}, Path(args.json))
    if args.out:
        write_text_atomic(text, Path(args.out))


if __name__ == "__main__":
    main()
