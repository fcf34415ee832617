"""Why the RTI NMPC on the self-calibrated observer needs a constraint back-off: the observer's temperature error.

The benchmark's back-off (:mod:`mpc.backoff`) is measured on the training wires and the population's extreme corner;
on the opposing pair it came to 24 K (session 17), and with none the plant ran to 436 K against the 423 K limit.
This study asks where those kelvins come from. It runs the RTI NMPC on each rig's self-calibrated observer with the
benchmark's settings for that row (reports/bench/mpc.json) **without** the back-off (its first round), and logs at
every sample each wire's true temperature (the plant's) beside the observer's estimate and the estimate's standard
deviation (the filter's covariance). Per run it reports the plant's hottest sample, the estimate and its
standard deviation at that sample on that wire, and the error (true minus estimate) over the run.

With ``--transformation-stress-prior S`` it also tries what the pure-phase calibration leaves out: the observer
replays the rig's calibration recording estimating the transformation stress online (an augmented EKF, prior
relative standard deviation ``S``, :func:`sma_opt.sensing.adaptive.calibrated_observer`'s
``estimated_from_prior``), and the factor it ends at is set beside the drawn one.

With ``--consider NAME=STD ...`` a shadow observer runs beside the benchmark's, fed the same readings and powers:
the same calibration with those constants *considered* (:attr:`sma_opt.sensing.observer.ResistanceObserver.considered`,
a Schmidt-Kalman filter: their spread in the covariance, their values kept). Its estimate and standard deviation
at the plant's hottest sample are set beside the benchmark observer's: does carrying those constants' uncertainty
make the temperature's standard deviation honest?

What it found (session 18's committed report, with the observer's temperature process noise then 0.2 K per step):
the hot wire read several kelvins cold at about 600 MPa, with a standard deviation of about 1 K. Session 19 found
why: there the wire transforms under load, its sub-populations' phase-temperature relation is not the plant's, and
the loose temperature noise let each resistance innovation move the temperature off the calibrated heat balance.
The self-calibrated opposing observer now runs at 0.05 K per step (:data:`mpc.self_calibration.OBSERVER_TEMPERATURE_NOISE_K`);
``--temperature-noise K`` runs the study at another.

    PYTHONPATH=. python problems/backoff_cause_study.py --wires 4 --transformation-stress-prior 0.03 \\
        --out reports/mpc/backoff_cause.md --json reports/mpc/backoff_cause.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from mpc import montecarlo as mc
from mpc.backoff import BACKOFF_SETTINGS
from mpc.bench_mpc import TRAIN_SEED, calibrated_rigs, plan_spread, rti_changes
from mpc.population import extreme_wire, nominal_lock
from sma_opt.atomic import write_json_atomic, write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
BENCH_JSON = ROOT / "reports" / "bench" / "mpc.json"
TRANSFORMATION_STRESS = "transformation_stress_low"


class TemperatureLog:
    """The estimator of one run, logging at each sample the plant's wire temperatures (K), the observer's estimates of
    them and their standard deviations (K), before it reads the sample. Everything else is the observer's."""

    def __init__(self, observer, plant, shadow=None) -> None:
        self._observer, self._plant, self._shadow = observer, plant, shadow
        self.shadow_estimate_K, self.shadow_std_K = [], []
        self._true_rows = [i for i, n in enumerate(plant.system.state_names()) if n.startswith("temperature")]
        self._estimate_rows = [i for i, n in enumerate(observer._state_names) if n.startswith("temperature")]
        if len(self._true_rows) != len(self._estimate_rows):
            raise ValueError("TemperatureLog: the plant and the observer have different numbers of wire temperatures")
        self.true_K, self.estimate_K, self.std_K = [], [], []

    def __getattr__(self, name):
        return getattr(self._observer, name)

    def __call__(self, readings, powers):
        self.true_K.append(self._plant.state[self._true_rows].copy())
        position = self._observer(readings, powers)
        rows = self._estimate_rows
        self.estimate_K.append(self._observer.x[rows].copy())
        self.std_K.append(np.sqrt(np.maximum(np.diag(self._observer.P)[rows], 0.0)))
        if self._shadow is not None:  # fed what the benchmark's observer was fed; it steers nothing
            self._shadow.update(readings, powers)
            self.shadow_estimate_K.append(self._shadow.x[rows].copy())
            self.shadow_std_K.append(np.sqrt(np.maximum(np.diag(self._shadow.P)[rows], 0.0)))
        return position


def temperature_error(log: TemperatureLog) -> dict:
    """The figures of one run's log: the plant's hottest sample and wire (K), the estimate and its standard deviation
    there, and the error (true minus estimate, K) over the run (every wire and sample): mean, 99th percentile."""
    true, estimate, std = (np.array(a) for a in (log.true_K, log.estimate_K, log.std_K))
    k, w = np.unravel_index(int(np.argmax(true)), true.shape)
    error = true - estimate
    figures = {"peak_true_K": float(true[k, w]), "estimate_at_peak_K": float(estimate[k, w]),
               "std_at_peak_K": float(std[k, w]), "error_at_peak_K": float(error[k, w]),
               "error_mean_K": float(np.mean(error)), "error_p99_K": float(np.percentile(error, 99)),
               "std_median_K": float(np.median(std))}
    if getattr(log, "shadow_estimate_K", None):
        shadow, shadow_std = np.array(log.shadow_estimate_K), np.array(log.shadow_std_K)
        figures.update(shadow_estimate_at_peak_K=float(shadow[k, w]), shadow_std_at_peak_K=float(shadow_std[k, w]),
                       shadow_error_at_peak_K=float(true[k, w] - shadow[k, w]))
    return figures


def rti_settings(system: str, bench: dict) -> dict:
    """The benchmark's RTI settings on the self-calibrated observer for ``system``, the back-offs left out."""
    tuning = bench["details"]["tuning"][system]
    changes = rti_changes(tuning.get("nmpc", {}), tuning.get("backoff")).get("adaptive", {})
    return {k: v for k, v in changes.items() if k not in BACKOFF_SETTINGS}


def transformation_stress_replay(rig, prior: float) -> dict:
    """The observer replaying ``rig``'s calibration recording with the transformation stress estimated online from
    ``prior`` (relative standard deviation): the factor and its standard deviation at the end, and the drawn one."""
    from mpc.self_calibration import system_observer

    observer = system_observer(rig.calibration, rig.system, nominal_lock(rig.system), rig.recording,
                               estimated_from_prior={TRANSFORMATION_STRESS: prior})
    drawn = rig.wire.factors.get(TRANSFORMATION_STRESS, 1.0) if rig.wire is not None else 1.0
    return {"drawn": float(drawn), "estimated": observer.factors[TRANSFORMATION_STRESS],
            "std": observer.factor_std[TRANSFORMATION_STRESS]}


def shadow_observer(rig, considered: dict[str, float]):
    """The rig's self-calibrated observer rebuilt with ``considered`` (name -> prior relative standard deviation)
    considered, replayed through its calibration recording to the rig's start."""
    from mpc.self_calibration import system_observer

    return system_observer(rig.calibration, rig.system, nominal_lock(rig.system), rig.recording,
                           considered_from_prior=considered)


def run(system: str, wires: int, scenarios: list[str], duration_s: float, ts_prior: float | None, log,
        considered: dict[str, float] | None = None) -> list[dict]:
    """Every rig (``wires`` training wires of the benchmark's seed and the extreme corner) and set point, no back-off."""
    bench = json.loads(BENCH_JSON.read_text())
    plan = bench["details"]["plan"]
    spread, cycles = plan_spread(plan, system), plan["calibration_cycles"]
    task = mc.nominal_task(system, cycles)
    changes = rti_settings(system, bench)
    log(f"{system}: calibrating {wires} training wires and the extreme corner")
    recorded = ts_prior is not None or bool(considered)
    rigs, _ = calibrated_rigs(system, wires, TRAIN_SEED, spread, cycles, True, keep_recording=recorded)
    rigs.append(mc.prepare_rig(system, extreme_wire(system, spread), cycles, self_calibrate=True,
                               keep_recording=recorded))
    rows = []
    for i, rig in enumerate(rigs):
        label = "corner" if i == len(rigs) - 1 else f"training {i}"
        factors = {k: float(v) for k, v in (rig.wire.factors if rig.wire is not None else {}).items()}
        replay = transformation_stress_replay(rig, ts_prior) if ts_prior is not None else None
        shadow = shadow_observer(rig, considered) if considered else None
        for scenario in scenarios:
            controller = rig.adaptive_rti(task, changes)
            rig.restart()
            estimate = TemperatureLog(mc.make_estimator(rig, "adaptive"), rig.plant,
                                      shadow.clone() if shadow is not None else None)
            result = mc._run_from_start(rig, task, estimate, controller, scenario,
                                        mc.run_duration(system, scenario, duration_s, True), True)
            metrics = result.metrics()
            row = {"system": system, "rig": label, "scenario": scenario, "factors": factors,
                   "calibrated": dict(rig.calibration.factors), **temperature_error(estimate),
                   "peak_stress_MPa": metrics["peak_stress_MPa"],
                   "true_tracking_rms_mm": metrics["true_tracking_rms_mm"]}
            if replay is not None:
                row["transformation_stress"] = replay
            if considered:
                row["considered"] = dict(considered)
            rows.append(row)
            log(f"{label} {scenario}: peak {row['peak_true_K']:.1f} K, estimate there {row['estimate_at_peak_K']:.1f} "
                f"+- {row['std_at_peak_K']:.1f} K")
    return rows


def saved_noise_K(saved: dict) -> float:
    """The observer's temperature process noise (K per step) a saved run (its ``--json``) ran with: runs before
    session 19 recorded none, and theirs was the ObserverNoise default of then, 0.2 K per step."""
    return saved.get("temperature_noise_K_per_step", 0.2)


def report(rows: list[dict], settings: dict, elapsed_s: float, argv: list[str], noise_K: float) -> str:
    """The markdown report of :func:`run`'s rows; ``noise_K``: the self-calibrated observer's temperature process noise
    (K per step) the rows ran with."""
    errors = np.array([r["error_at_peak_K"] for r in rows])
    stds = np.array([r["std_at_peak_K"] for r in rows])
    covered = int(np.sum(np.abs(errors) <= 3.0 * stds))
    lines = ["# Why the RTI needs a back-off: the self-calibrated observer's temperature error", "",
             f"Written by `python problems/backoff_cause_study.py {' '.join(argv)}` ({elapsed_s / 60:.0f} min); "
             "the diagnosis is in the study's docstring. The RTI NMPC on each rig's self-calibrated observer, the "
             f"benchmark's settings for that row without the back-off ({settings or 'the defaults'}), the computation "
             "time delaying the plant as in the benchmark. The self-calibrated observer's temperature process noise: "
             f"{noise_K:g} K per step" + ("" if "--temperature-noise" in argv else
                                          f" (the default of the code that ran it; `--temperature-noise {noise_K:g}` runs it so with any code)")
             + ".", "",
             f"- The observer's temperature error at the plant's hottest sample (true minus estimate, that wire): "
             f"median {np.median(errors):.1f} K, largest {np.max(errors):.1f} K; the filter's standard deviation "
             f"there: median {np.median(stds):.1f} K. Within 3 standard deviations: {covered} of {len(rows)} runs.",
             "- Hottest true temperature: " + ", ".join(f"{r['rig']} {r['scenario']} {r['peak_true_K']:.1f} K"
                                                        for r in rows) + ".", "",
             "| rig | set point | peak true K | estimate there K | its std K | error there K | error mean K | "
             "error p99 K | most loaded MPa | true tracking mm |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['rig']} | {r['scenario']} | {r['peak_true_K']:.1f} | {r['estimate_at_peak_K']:.1f} | "
                     f"{r['std_at_peak_K']:.2f} | {r['error_at_peak_K']:.1f} | {r['error_mean_K']:.1f} | "
                     f"{r['error_p99_K']:.1f} | {r['peak_stress_MPa']:.0f} | {r['true_tracking_rms_mm']:.3f} |")
    names = sorted({k for r in rows for k in r["factors"]})
    rigs = list(dict.fromkeys(r["rig"] for r in rows))
    first = {rig: next(r for r in rows if r["rig"] == rig) for rig in rigs}
    lines += ["", "The rigs' drawn factors (the calibrated ones in brackets where the calibration fits them):", "",
              "| rig | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for rig in rigs:
        r = first[rig]
        cells = [f"{r['factors'].get(k, 1.0):.3f}" + (f" ({r['calibrated'][k]:.3f})" if k in r["calibrated"] else "")
                 for k in names]
        lines.append(f"| {rig} | " + " | ".join(cells) + " |")
    shadowed = [r for r in rows if "shadow_std_at_peak_K" in r]
    if shadowed:
        shadow_errors = np.array([r["shadow_error_at_peak_K"] for r in shadowed])
        shadow_stds = np.array([r["shadow_std_at_peak_K"] for r in shadowed])
        lines += ["", f"The shadow observer with {considered_text(shadowed[0])} considered, at the plant's hottest "
                  f"sample: error median {np.median(shadow_errors):.1f} K, largest {np.max(shadow_errors):.1f} K; "
                  f"standard deviation median {np.median(shadow_stds):.1f} K; within 3 standard deviations: "
                  f"{int(np.sum(np.abs(shadow_errors) <= 3.0 * shadow_stds))} of {len(shadowed)} runs.", "",
                  "| rig | set point | peak true K | benchmark's estimate +- std K | shadow's estimate +- std K |",
                  "|---|---|---|---|---|"]
        lines += [f"| {r['rig']} | {r['scenario']} | {r['peak_true_K']:.1f} | {r['estimate_at_peak_K']:.1f} +- "
                  f"{r['std_at_peak_K']:.2f} | {r['shadow_estimate_at_peak_K']:.1f} +- {r['shadow_std_at_peak_K']:.2f} |"
                  for r in shadowed]
    if any("transformation_stress" in r for r in rows):
        lines += ["", "The transformation stress estimated online through the calibration recording (drawn; estimated "
                  "+- its standard deviation):", ""]
        replays = [first[rig]["transformation_stress"] for rig in rigs if first[rig].get("transformation_stress")]
        for rig in rigs:
            t = first[rig].get("transformation_stress")
            if t:
                lines.append(f"- {rig}: drawn {t['drawn']:.3f}; estimated {t['estimated']:.3f} +- {t['std']:.3f}")
        if len(replays) >= 3:
            from scipy.stats import spearmanr

            rank = spearmanr([t["drawn"] for t in replays], [t["estimated"] for t in replays]).statistic
            off = [t["estimated"] - t["drawn"] for t in replays]
            lines += ["", f"Estimated minus drawn: from {min(off):+.3f} to {max(off):+.3f}; within 3 standard deviations: "
                      f"{sum(abs(o) <= 3.0 * t['std'] for o, t in zip(off, replays))} of {len(replays)}; rank "
                      f"correlation (Spearman) of estimated and drawn: {rank:.2f}."]
    return "\n".join(lines) + "\n"


def considered_text(row: dict) -> str:
    """The considered constants of a row's shadow observer, with their priors."""
    return ", ".join(f"{k} (+-{v:g})" for k, v in row.get("considered", {}).items())


def parse_considered(items: list[str]) -> dict[str, float]:
    """``NAME=STD`` items -> {name: prior relative standard deviation in (0, 1)}; a ValueError naming a bad one."""
    considered = {}
    for item in items:
        name, _, value = item.partition("=")
        try:
            std = float(value)
        except ValueError:
            std = float("nan")
        if not name or not 0.0 < std < 1.0:
            raise ValueError(f"--consider takes NAME=STD with STD a relative standard deviation in (0, 1), got '{item}'")
        considered[name] = std
    return considered


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--system", default="opposing", help="single_spring or opposing")
    parser.add_argument("--wires", type=int, default=4, help="training wires (the benchmark's seed), besides the corner")
    parser.add_argument("--scenarios", nargs="+", default=["0.2 Hz", "1.0 Hz", "Step"], help="set points")
    parser.add_argument("--duration", type=float, default=2.0, help="seconds per set point (the benchmark's)")
    parser.add_argument("--transformation-stress-prior", type=float, default=None,
                        help="also estimate the transformation stress online through the calibration recording, "
                             "from this prior relative standard deviation")
    parser.add_argument("--consider", nargs="+", default=[], metavar="NAME=STD",
                        help="a shadow observer with these constants considered (Schmidt-Kalman), from these priors")
    parser.add_argument("--temperature-noise", type=float, default=None, metavar="K",
                        help="the self-calibrated observer's temperature process noise, K per step (default: the "
                             "system's, mpc.self_calibration.observer_noise)")
    parser.add_argument("--out", default=None, help="markdown report")
    parser.add_argument("--json", default=None, help="every run's figures")
    parser.add_argument("--from-json", default=None, help="write the report from the --json of an earlier run")
    args = parser.parse_args(argv)
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        text = report(saved["rows"], saved["settings"], saved["elapsed_s"], saved["argv"], saved_noise_K(saved))
        print(text)
        if args.out:
            write_text_atomic(text, Path(args.out))
        return
    if not 1 <= args.wires <= 30:
        parser.error(f"--wires must lie in [1, 30], got {args.wires}")
    if args.transformation_stress_prior is not None and not 0.0 < args.transformation_stress_prior < 1.0:
        parser.error(f"--transformation-stress-prior must lie in (0, 1), got {args.transformation_stress_prior}")
    begin = time.time()

    def log(message: str) -> None:
        print(f"[{time.time() - begin:6.0f} s] {message}", file=sys.stderr, flush=True)

    try:
        considered = parse_considered(args.consider)
    except ValueError as error:
        parser.error(str(error))
    from mpc import self_calibration

    if args.temperature_noise is not None:
        if not 0.0 < args.temperature_noise < 100.0:
            parser.error(f"--temperature-noise must lie in (0, 100) K per step, got {args.temperature_noise}")
        self_calibration.OBSERVER_TEMPERATURE_NOISE_K[args.system] = args.temperature_noise
    noise_K = self_calibration.observer_noise(args.system).temperature_K_per_step
    rows = run(args.system, args.wires, args.scenarios, args.duration, args.transformation_stress_prior, log,
               considered)
    argv = list(argv if argv is not None else sys.argv[1:])
    elapsed = time.time() - begin
    settings = rti_settings(args.system, json.loads(BENCH_JSON.read_text()))
    text = report(rows, settings, elapsed, argv, noise_K)
    print(text)
    if args.json:
        write_json_atomic({"argv": argv, "elapsed_s": elapsed, "settings": settings, "rows": rows,
                           "temperature_noise_K_per_step": noise_K}, Path(args.json))
    if args.out:
        write_text_atomic(text, Path(args.out))


if __name__ == "__main__":
    main()
