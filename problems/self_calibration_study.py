"""Self-calibrating observer against the calibrated linear mapping, on the closed-loop benchmark's test wires.

For each wire of the Monte-Carlo test population (:mod:`mpc.population`, the benchmark's test seed and
polycrystalline plants): the dissertation's calibration cycling (the mapping's, as in :mod:`mpc.montecarlo`)
with the nominal observer and a joint EKF (resistivities estimated online) running along, then :func:`mpc.self_calibration.self_calibrate` (a hot hold, the
fit of the observer's constants to powers and resistances only, the replay). Every scenario is then run from
the same state with the tuned PI/PID of the committed benchmark (``reports/bench/mpc.json``: the mapping's
gains on the mapping, the observer's on every observer) on four estimators: the mapping, the nominal
observer, the joint EKF, the self-calibrated observer (``--carry-drift``: a fifth, the self-calibrated observer with
each contact's drift a state, :data:`CARRIED`). Errors are against the plant (true tracking) and the estimate against
the plant (measurement).

    python problems/self_calibration_study.py [--systems single_spring opposing] [--wires 30] [--out DIR]
                                              [--drift-ohm-per-s 1e-3]

writes ``DIR/self_calibration.json`` and ``DIR/self_calibration.md`` (default ``reports/mpc``). With
``--drift-ohm-per-s D`` every wire's contact resistance drifts by D on every channel (instead of the population's
U(-0.5, +0.5) mohm/s; the issue's case is 1 mohm/s), and the files are ``self_calibration_drift.*``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from mpc import bench_mpc as bm
from mpc import montecarlo as mc
from mpc.population import NOMINAL_SETS, WireSpread, nominal_lock, wire_plant
from mpc.self_calibration import HOLD_S, HOLD_TEMPERATURES_K, self_calibrate, system_observer
from sma_opt.atomic import write_json_atomic, write_text_atomic
from sma_opt.model.wire import WireModel
from sma_opt.parameters import load_parameters
from sma_opt.sensing.adaptive import CalibrationRecorder
from sma_opt.sensing.observer import ObserverNoise, ResistanceObserver

ESTIMATORS = ("mapping", "nominal observer", "joint EKF observer", "self-calibrated observer")
#: (estimator, controller) of every run: the tuned PI/PID on each estimator; with ``--rti`` also the RTI NMPC on the
#: nominal observer (nominal constants, as the benchmark's) and on the self-calibrated one (the calibrated constants).
PID_CONFIGS = tuple((name, "pid") for name in ESTIMATORS)
RTI_CONFIGS = (("nominal observer", "rti"), ("self-calibrated observer", "rti"))
#: With ``--carry-drift``: the self-calibrated observer also with each contact's drift a state of its own, started at
#: the calibration's fitted drift (:func:`sma_opt.sensing.adaptive.calibrated_observer`), on the same calibration.
CARRIED = "self-calibrated observer, drift carried"
BENCH_JSON = Path("reports/bench/mpc.json")


@lru_cache(maxsize=1)
def _bench_details() -> dict:
    """The committed benchmark's ``details`` (read once)."""
    return json.loads(BENCH_JSON.read_text())["details"]


def _gains(system: str, estimator: str) -> tuple[float, float, float]:
    """The committed benchmark's tuned gains: the mapping's for the mapping, the observer's for every observer."""
    tuning = _bench_details()["tuning"][system]["mapping" if estimator == "mapping" else "observer"]
    return bm.tuned_gains(tuning)


def rti_changes(system: str) -> dict:
    """Estimator -> the committed benchmark's RTI settings changes on ``system`` (its tuned settings and, on the
    self-calibrated observer, its constraint back-off: :func:`mpc.bench_mpc.rti_changes`; absent: the defaults)."""
    tuning = _bench_details()["tuning"][system]
    return bm.rti_changes(tuning.get("nmpc", {}), tuning.get("backoff"))


@lru_cache(maxsize=4)
def _nominal_rti(system: str, cycles: int):
    """The RTI NMPC on the nominal constants with the benchmark's settings on the nominal observer (built once per
    system; its reset forgets the previous run)."""
    return mc.model_controllers(mc.nominal_task(system, cycles), ("rti",),
                                rti_changes=rti_changes(system).get("observer"))["rti"]


class _Both:
    """Two observers running along one calibration."""

    def __init__(self, *observers) -> None:
        self.observers = observers

    def update(self, readings, powers) -> None:
        for observer in self.observers:
            observer.update(readings, powers)


def run_wire(system: str, wire, duration_s: float, cycles: int, rti: bool = False, carry_drift: bool = False) -> dict:
    """Calibrate one wire both ways and run every scenario with every estimator (``carry_drift``: and
    :data:`CARRIED`); per-run metrics (mm)."""
    nominal, meta = load_parameters(NOMINAL_SETS[system]), nominal_lock(system)
    task = bm.plan_task(_bench_details()["plan"], system, cycles)  # the benchmark's set points
    plant = wire_plant(wire, compiled=True)
    observer = ResistanceObserver(nominal, system, meta, plant.rate_hz)
    # the alternative to the fit: the resistivities estimated by the EKF itself, from the lock on, through the same
    # cycling and hot hold (the offsets' prior widened to the population's +-0.1 ohm)
    joint = ResistanceObserver(nominal, system, meta, plant.rate_hz, noise=ObserverNoise(initial_offset_ohm=0.1),
                               estimated=("resistivity_austenite", "resistivity_martensite"))
    reading = plant.measure()
    observer.zero(reading)
    joint.zero(reading)
    recorder = CalibrationRecorder(plant.rate_hz, forward=_Both(observer, joint))
    mapping = mc.calibrate_wire(system, plant, recorder, cycles)
    begin = time.perf_counter()
    calibration, calibrated = self_calibrate(system, plant, recorder, nominal, meta)
    calibration_s = time.perf_counter() - begin  # the self-calibration alone, not the cycling: not calibrate_rig
    start = (plant.state.copy(), plant.time_s)
    estimators = dict(zip(ESTIMATORS, (None, observer, joint, calibrated)))
    if carry_drift:
        estimators[CARRIED] = system_observer(calibration, system, meta, recorder, carry_drift=True)
    controllers = {}
    if rti:
        from mpc.nmpc import NonlinearMPC

        controllers = {"nominal observer": _nominal_rti(system, cycles),
                       "self-calibrated observer": NonlinearMPC(
                           calibration.params, system, meta, list(task.limits),
                           settings=mc.nmpc_settings(system, rti_changes(system).get("adaptive")))}
    runs = {}
    for scenario in mc.SCENARIOS[system]:
        for name, kind in PID_CONFIGS + (((CARRIED, "pid"),) if carry_drift else ()) + (RTI_CONFIGS if rti else ()):
            estimator = estimators[name]
            rig = mc.Rig(system, plant, mapping, estimator, start, wire)
            controller = mc.make_pid(task, _gains(system, name), plant.rate_hz) if kind == "pid" else controllers[name]
            result = mc.run_one(rig, task, "mapping" if estimator is None else "observer", controller, scenario,
                                duration_s)
            metrics = result.metrics()
            runs[f"{scenario}|{name}|{kind}"] = {"true_tracking_rms_mm": metrics["true_tracking_rms_mm"],
                                                 "measurement_rms_mm": metrics["measurement_rms_mm"]}
    hold_power = WireModel(nominal).steady_power(max(HOLD_TEMPERATURES_K))
    return {"index": wire.index, "runs": runs, "calibration_s": calibration_s,
            "hold_steady_temperature_K": WireModel(wire.params).steady_temperature(hold_power),
            "fit_s": calibration.elapsed_s, "evaluations": calibration.evaluations,
            "residual_rms_ohm": calibration.residual_rms_ohm, "warnings": calibration.warnings,
            "factor_errors": {k: calibration.factors[k] - wire.factors.get(k, 1.0) for k in calibration.factors}}


def with_drift(wire, drift_ohm_per_s: float | None):
    """``wire`` with its contact resistance drifting by ``drift_ohm_per_s`` (ohm/s) on every channel (None: as drawn)."""
    if drift_ohm_per_s is None:
        return wire
    if not abs(drift_ohm_per_s) <= 0.01:
        raise ValueError(f"--drift-ohm-per-s must lie in [-0.01, 0.01] ohm/s, got {drift_ohm_per_s}")
    channels = len(wire.sensor.drift_ohm_per_s)
    return replace(wire, sensor=replace(wire.sensor, drift_ohm_per_s=(float(drift_ohm_per_s),) * channels))


def summarise(system: str, wires: list[dict]) -> list[dict]:
    """Rows per (scenario, estimator): median and p90 over the wires, and the per-wire ratio of the measurement
    error to the mapping's."""
    def spread(values):
        values = np.asarray(values, dtype=float)
        return {"median": float(np.median(values)), "p90": float(np.percentile(values, 90))}

    rows = []
    configs = (PID_CONFIGS + (((CARRIED, "pid"),) if any(f"|{CARRIED}|" in k for k in wires[0]["runs"]) else ())
               + (RTI_CONFIGS if any(k.endswith("|rti") for k in wires[0]["runs"]) else ()))
    for scenario in mc.SCENARIOS[system]:
        baseline = [w["runs"][f"{scenario}|mapping|pid"] for w in wires]
        mapping = np.array([r["measurement_rms_mm"] for r in baseline])
        mapping_tracking = np.array([r["true_tracking_rms_mm"] for r in baseline])
        for name, kind in configs:
            runs = [w["runs"][f"{scenario}|{name}|{kind}"] for w in wires]
            measurement = np.array([r["measurement_rms_mm"] for r in runs])
            tracking = np.array([r["true_tracking_rms_mm"] for r in runs])
            rows.append({"system": system, "scenario": scenario, "estimator": name, "controller": kind,
                         "wires": len(wires), "true_tracking_rms_mm": spread(tracking),
                         "measurement_rms_mm": spread(measurement),
                         "measurement_ratio_to_mapping": spread(measurement / mapping),
                         "tracking_ratio_to_tuned_mapping_pid": spread(tracking / mapping_tracking)})
    return rows


#: The command line's defaults (the report names every option that differs from them).
DEFAULT_WIRES, DEFAULT_DURATION_S, DEFAULT_CYCLES = 30, 4.0, 2


def _command_flags(result: dict) -> str:
    """The command line that wrote ``result``: its ``--systems``/``--wires``/``--opposing-wires``, ``--duration``,
    ``--cycles`` and ``--rti`` where they are not the defaults (``--drift-ohm-per-s`` is said by :func:`markdown`)."""
    flags = _wire_flags(result)
    if result.get("duration_s", DEFAULT_DURATION_S) != DEFAULT_DURATION_S:
        flags += f" --duration {result['duration_s']:g}"
    if result.get("cycles", DEFAULT_CYCLES) != DEFAULT_CYCLES:
        flags += f" --cycles {result['cycles']}"
    if any(row.get("controller") == "rti" for row in result.get("rows", [])):
        flags += " --rti"
    if any(row.get("estimator") == CARRIED for row in result.get("rows", [])):
        flags += " --carry-drift"
    return flags


def _wire_flags(result: dict) -> str:
    """The command line's ``--systems``/``--wires``/``--opposing-wires`` of ``result`` where they are not the defaults."""
    counts = {system: len(wires) for system, wires in result.get("wires", {}).items()}
    flags = "" if set(counts) == {"single_spring", "opposing"} else f" --systems {' '.join(counts)}"
    single, opposing = counts.get("single_spring"), counts.get("opposing")
    first = single if single is not None else opposing
    if first is not None and first != DEFAULT_WIRES:
        flags += f" --wires {first}"
    if single is not None and opposing is not None and opposing != single:
        flags += f" --opposing-wires {opposing}"
    return flags


def _set_points_text(result: dict) -> str:
    """Where the set points came from: the benchmark's rule per system (absent in runs before session 23: the nominal
    wire's)."""
    own = (result.get("set_points") or {}).get("single_spring") == "wire"
    return ("the single spring's from each wire's own calibrated stroke, as the benchmark's" if own
            else "the nominal wire's set points")


def markdown(result: dict) -> str:
    drift = result.get("drift_ohm_per_s")
    lines = ["# Self-calibrating observer against the calibrated mapping"
             + (f", contacts drifting {drift * 1e3:g} mohm/s" if drift is not None else ""), "",
             "Written by `python problems/self_calibration_study.py"
             + _command_flags(result)
             + (f" --drift-ohm-per-s {drift:g}" if drift is not None else "")
             + f"` ({result['runtime_s'] / 60:.0f} min). "
             + (f"Every wire's contact resistance drifts by {drift * 1e3:g} mohm/s on every channel (the population's "
                "own drift replaced). " if drift is not None else "")
             + f"Test wires of the closed-loop benchmark (seed {result['seed']}, polycrystalline plants), "
             f"{result['duration_s']:g} s per set point ({_set_points_text(result)}), {result['cycles']} calibration "
             "cycles; hot hold at "
             f"{', '.join(f'{t:g}' for t in result['hold_temperatures_K'])} K (nominal wire), {result['hold_s']:g} s each. "
             "The tuned PI/PID of reports/bench/mpc.json drives the pid runs, the RTI NMPC (nominal constants on the "
             "nominal observer, calibrated constants on the self-calibrated one"
             + (", each with the benchmark's settings for it: " + "; ".join(
                 f"{s} {e}: {bm._settings_text(c)}" for s, by in result["rti_settings"].items() for e, c in by.items())
                if result.get("rti_settings") else "") + ") the rti runs; errors in mm RMS against the plant, "
             "median (90th percentile) over the wires; the ratios are each wire's error over that of the "
             "tuned PI/PID on its mapping.", "",
             "| system | scenario | estimator | controller | wires | true tracking | tracking / mapping's PID | "
             "measurement | measurement / mapping |", "|---|---|---|---|---|---|---|---|---|"]
    for row in result["rows"]:
        t, m, r = row["true_tracking_rms_mm"], row["measurement_rms_mm"], row["measurement_ratio_to_mapping"]
        q = row["tracking_ratio_to_tuned_mapping_pid"]
        lines.append(f"| {row['system']} | {row['scenario']} | {row['estimator']} | {row['controller']} | "
                     f"{row['wires']} | {t['median']:.4f} ({t['p90']:.4f}) | {q['median']:.2f} ({q['p90']:.2f}) | "
                     f"{m['median']:.4f} ({m['p90']:.4f}) | {r['median']:.2f} ({r['p90']:.2f}) |")
    lines += ["", "Calibration per system: wall time of the self-calibration after the cycling (the hot hold's simulation, the fit and the replay), fit evaluations, "
              "misfit on the samples fitted, wires with warnings, and the calibrated factors' errors (factor minus "
              "the wire's drawn factor; the martensite resistivity and the contact offset explain the same reading at "
              "room temperature, so its error is shared with the offset).", "",
              "| system | calibration s (median, max) | evaluations (median) | misfit ohm (median, max) | warnings | "
              "hottest wire in the hold, K | factor error, median abs |", "|---|---|---|---|---|---|---|"]
    for system, stats in result["calibration"].items():
        errors = ", ".join(f"{k} {v:.4f}" for k, v in stats["factor_error_median_abs"].items())
        lines.append(f"| {system} | {stats['seconds_median']:.1f}, {stats['seconds_max']:.1f} | "
                     f"{stats['evaluations_median']:.0f} | {stats['misfit_median_ohm']:.4f}, "
                     f"{stats['misfit_max_ohm']:.4f} | {stats['wires_with_warnings']} | "
                     f"{stats['hold_steady_temperature_max_K']:.0f} | {errors} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    from tqdm import tqdm

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--systems", nargs="+", default=["single_spring", "opposing"], choices=["single_spring", "opposing"])
    parser.add_argument("--wires", type=int, default=DEFAULT_WIRES,
                        help=f"test wires per system (default {DEFAULT_WIRES})")
    parser.add_argument("--opposing-wires", type=int, default=None, help="test wires of the opposing pair (default --wires)")
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION_S,
                        help=f"seconds per set point (default {DEFAULT_DURATION_S:g})")
    parser.add_argument("--cycles", type=int, default=DEFAULT_CYCLES,
                        help=f"calibration cycles (default {DEFAULT_CYCLES}, as the benchmark)")
    parser.add_argument("--rti", action="store_true", help="also the RTI NMPC on the nominal and the self-calibrated "
                        "observer (the latter on the calibrated constants)")
    parser.add_argument("--carry-drift", action="store_true", help="also the self-calibrated observer with the "
                        "contacts' drifts as states, started at the calibration's (same calibration, PI/PID runs)")
    parser.add_argument("--out", default="reports/mpc", help="output folder (default reports/mpc)")
    parser.add_argument("--drift-ohm-per-s", type=float, default=None, help="every wire's contact resistance drifts "
                        "by this (ohm/s) on every channel (default: the population's own drift); files *_drift.*")
    args = parser.parse_args(argv)
    stem = "self_calibration" if args.drift_ohm_per_s is None else "self_calibration_drift"
    with_drift(WireSpread().draw(args.systems[0], 1, 0)[0], args.drift_ohm_per_s)  # a bad value fails before any run
    seed = int(_bench_details()["test_seed"])
    begin = time.perf_counter()
    rows, per_wire, calibration = [], {}, {}
    for system in args.systems:
        n = args.opposing_wires if system == "opposing" and args.opposing_wires else args.wires
        wires = []
        for wire in tqdm(WireSpread().draw(system, n, seed), desc=f"{system} wires", unit="wire"):
            wires.append(run_wire(system, with_drift(wire, args.drift_ohm_per_s), args.duration, args.cycles, args.rti,
                                  args.carry_drift))
        per_wire[system] = wires
        rows += summarise(system, wires)
        calibration[system] = {
            "seconds_median": float(np.median([w["calibration_s"] for w in wires])),
            "seconds_max": float(np.max([w["calibration_s"] for w in wires])),
            "evaluations_median": float(np.median([w["evaluations"] for w in wires])),
            "misfit_median_ohm": float(np.median([w["residual_rms_ohm"] for w in wires])),
            "misfit_max_ohm": float(np.max([w["residual_rms_ohm"] for w in wires])),
            "wires_with_warnings": sum(bool(w["warnings"]) for w in wires),
            "hold_steady_temperature_max_K": float(max(w["hold_steady_temperature_K"] for w in wires)),
            "factor_error_median_abs": {k: float(np.median([abs(w["factor_errors"][k]) for w in wires]))
                                        for k in wires[0]["factor_errors"]}}
        result = {"name": stem, "seed": seed, "duration_s": args.duration, "cycles": args.cycles,
                  "drift_ohm_per_s": args.drift_ohm_per_s,
                  "set_points": {s: bm.plan_set_points(_bench_details()["plan"], s) for s in args.systems},
                  **({"rti_settings": {s: {e: rti_changes(s).get(e, {}) for e in ("observer", "adaptive")}
                                       for s in args.systems}} if args.rti else {}),
                  "hold_temperatures_K": list(HOLD_TEMPERATURES_K), "hold_s": HOLD_S, "rows": rows,
                  "calibration": calibration, "wires": per_wire, "runtime_s": time.perf_counter() - begin}
        out = Path(args.out)  # written after every system: a long run keeps what it finished
        print(f"wrote {write_json_atomic(result, out / f'{stem}.json')}")
        print(f"wrote {write_text_atomic(markdown(result), out / f'{stem}.md')}")


if __name__ == "__main__":
    main()
