"""The RTI NMPC's prediction grid on a perfectly known plant: fine first intervals against the uniform grid.

Each system's nominal rig (:func:`mpc.montecarlo.known_plant_run`: its own model, the true state fed back, no
computation delay, the rig prepared as every test wire) runs each set point with the RTI NMPC on the system's default
settings and on each grid variant (``MpcSettings.fine_intervals`` of ``fine_interval_s``, the other intervals sharing
the rest of the horizon ``horizon`` x ``interval_s``; some with another ``horizon``, ``interval_s`` or
``power_change_scale_W``), and the converged NMPC (Ipopt) on the default grid and on the
chosen fine grid: whether the grid or the iteration limits the tracking. Errors: true tracking, mm RMS over the last
three quarters of the run (a sinusoid's window a whole period); the controller's time per sample from the same run
(the machine shared with other jobs: only a rough cost).

    python problems/prediction_grid_study.py --converged-on single_spring \
        --out reports/mpc/prediction_grid.md --json reports/mpc/prediction_grid.json
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mpc import montecarlo as mc
from mpc.nmpc import NonlinearMPC, default_settings
from mpc.population import NOMINAL_SETS, nominal_lock
from sma_opt.atomic import write_json_atomic, write_text_atomic
from sma_opt.parameters import load_parameters

#: Grid variants per system (settings changes from the system's defaults); "default" is the uniform grid.
VARIANTS = {
    "single_spring": {
        "default": {},
        "10 x 10 ms, then 10 x 90 ms": {"fine_intervals": 10, "fine_interval_s": 0.01},
        "10 x 10 ms, then 10 x 90 ms; power change scale 1 W": {"fine_intervals": 10, "fine_interval_s": 0.01,
                                                                "power_change_scale_W": 1.0},
        "6 x 5 ms, then 14 x 69 ms": {"fine_intervals": 6, "fine_interval_s": 0.005},
        "10 x 10 ms, then 10 x 50 ms (0.6 s)": {"fine_intervals": 10, "fine_interval_s": 0.01, "interval_s": 0.03},
        "40 x 25 ms (uniform, twice the QP)": {"interval_s": 0.025, "horizon": 40},
    },
    "opposing": {
        "default": {},
        "5 x 10 ms, then 15 x 23 ms": {"fine_intervals": 5, "fine_interval_s": 0.01},
        "10 x 5 ms, then 10 x 35 ms": {"fine_intervals": 10, "fine_interval_s": 0.005},
        "10 x 10 ms, then 10 x 30 ms": {"fine_intervals": 10, "fine_interval_s": 0.01},
        "10 x 10 ms, then 10 x 30 ms; power change scale 1 W": {"fine_intervals": 10, "fine_interval_s": 0.01,
                                                                "power_change_scale_W": 1.0},
    },
}
#: The fine grid the converged NMPC is run on beside its default one, per system.
CONVERGED_FINE = {"single_spring": "10 x 10 ms, then 10 x 90 ms", "opposing": "10 x 10 ms, then 10 x 30 ms"}


def _run(system: str, scenario: str, duration_s: float, controller) -> dict:
    result = mc.known_plant_run(system, scenario, duration_s, controller)
    compute = 1e3 * np.asarray(result.compute_s)
    return {"true_tracking_rms_mm": float(result.metrics()["true_tracking_rms_mm"]),
            "step_median_ms": float(np.median(compute)), "step_p99_ms": float(np.percentile(compute, 99))}


def run_system(system: str, duration_s: float, converged: bool, log) -> list[dict]:
    from mpc.converged import ConvergedMPC, system_settings

    task = mc.nominal_task(system, 2)
    params, meta = load_parameters(NOMINAL_SETS[system]), nominal_lock(system)
    base, rows = default_settings(system), []
    for name, changes in VARIANTS[system].items():
        settings = replace(base, **changes)
        controller = NonlinearMPC(params, system, meta, list(task.limits), settings=settings)
        for scenario in mc.SCENARIOS[system]:
            rows.append({"system": system, "controller": "rti", "grid": name, "changes": changes, "scenario": scenario,
                         "horizon_s": settings.horizon_s, **_run(system, scenario, duration_s, controller)})
            log(f"{system} RTI {name} {scenario}: {rows[-1]['true_tracking_rms_mm']:.4f} mm")
    if converged:
        for name in ("default", CONVERGED_FINE[system]):
            changes = VARIANTS[system][name]
            settings = replace(base, **changes)
            controller = ConvergedMPC(params, system, meta, list(task.limits), settings=settings,
                                      solver=system_settings(system))
            for scenario in mc.SCENARIOS[system]:
                rows.append({"system": system, "controller": "converged", "grid": name, "changes": changes,
                             "scenario": scenario, "horizon_s": settings.horizon_s,
                             **_run(system, scenario, duration_s, controller)})
                log(f"{system} converged {name} {scenario}: {rows[-1]['true_tracking_rms_mm']:.4f} mm")
    return rows


def report(rows: list[dict], argv: list[str], elapsed_s: float) -> str:
    lines = ["# The RTI NMPC's prediction grid on a perfectly known plant", "",
             f"Written by `python problems/prediction_grid_study.py {' '.join(argv)}` ({elapsed_s / 60:.0f} min). "
             "Each system's nominal rig, its own model, the true state fed back, no computation delay "
             "(`mpc.montecarlo.known_plant_run`); true tracking error, mm RMS over the last three quarters of the run. "
             "`fine_intervals` of `fine_interval_s` come first, the other intervals share the rest of the horizon "
             "(20 intervals of the system's `interval_s`, single spring 50 ms, opposing pair 20 ms, unless said). Time per sample: the controller's median / p99 over the "
             "run's samples (ms; other jobs shared the machine: a rough cost).", ""]
    for system in dict.fromkeys(r["system"] for r in rows):
        scenarios = mc.SCENARIOS[system]
        lines += [f"## {system}", "",
                  "| controller | grid | horizon (s) | " + " | ".join(scenarios) + " | time per sample (ms) |",
                  "|---|---|---|" + "---|" * len(scenarios) + "---|"]
        for controller in ("rti", "converged"):
            for grid in dict.fromkeys(r["grid"] for r in rows if r["system"] == system and r["controller"] == controller):
                sel = {r["scenario"]: r for r in rows
                       if r["system"] == system and r["controller"] == controller and r["grid"] == grid}
                cells = [f"{sel[sc]['true_tracking_rms_mm']:.4f}" if sc in sel else "-" for sc in scenarios]
                timing = (f"{np.median([r['step_median_ms'] for r in sel.values()]):.2f} / "
                          f"{np.median([r['step_p99_ms'] for r in sel.values()]):.2f}")
                name = "RTI" if controller == "rti" else "converged"
                lines.append(f"| {name} | {grid} | {next(iter(sel.values()))['horizon_s']:.2f} | " + " | ".join(cells)
                             + f" | {timing} |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--systems", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--duration", type=float, default=2.0, help="s per set point (default 2)")
    parser.add_argument("--converged-on", nargs="*", default=list(VARIANTS), choices=list(VARIANTS), metavar="SYSTEM",
                        help="the systems the converged NMPC runs on too (default every one; none: no system)")
    parser.add_argument("--out", default=None, help="markdown report")
    parser.add_argument("--json", default=None, help="every run's numbers")
    args = parser.parse_args(argv)
    argv = list(argv if argv is not None else sys.argv[1:])
    begin = time.time()

    def log(message):
        print(f"[{time.time() - begin:6.0f} s] {message}", flush=True)

    rows = [row for system in args.systems
            for row in run_system(system, args.duration, system in args.converged_on, log)]
    text = report(rows, argv, time.time() - begin)
    print(text)
    if args.json:
        write_json_atomic({"rows": rows, "argv": argv, "elapsed_s": time.time() - begin}, Path(args.json))
    if args.out:
        write_text_atomic(text, Path(args.out))


if __name__ == "__main__":
    main()
