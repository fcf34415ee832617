"""``sma-opt bench closed-loop [--scenario NAME]``: the dissertation's scenarios, mapping against observer, same plant.

Scenarios: ``single_spring`` (Table 11), ``opposing`` (Table 12, pre-strained and pre-stressed) and
``nozzle`` (Fig. 148-149, Mercedes star and circle) and ``sensor`` (the single SMA-spring at 1 Hz
with a quantised, delayed or drifting resistance reading); default all. Each runs every set point on the
same simulated rig with the dissertation's linear mapping (the baseline; on the nozzle both the
uncoupled and the power-coupled one) and with the EKF observer (ours), and writes the tables and
figures of :mod:`mpc.report` into ``reports/closed_loop/``. Headline times are the
median computation time per control step of the estimator plus controller (ours: observer; the
baseline: mapping), so ``speedup`` below 1 says what the observer costs per step against a
400 Hz budget of 2.5 ms. Agreement: the largest ratio of the observer's measurement error to the
mapping's over the set points where the plant moves (target at most 0.5), and the largest time
beyond any power limit (target 0).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sma_opt.bench import BenchResult, machine_info
from sma_opt.progress import progress

SCENARIOS = ("single_spring", "opposing", "nozzle", "sensor")
REPORT_DIR = Path("reports") / "closed_loop"


def run(repeats: int = 1, scenario: str | None = None, duration_s: float = 10.0,
        report_dir: str | Path = REPORT_DIR) -> BenchResult:
    from mpc.report import nozzle_report, opposing_report, sensor_report, single_spring_report

    chosen = SCENARIOS if scenario is None else (scenario,)
    for name in chosen:
        if name not in SCENARIOS:
            raise ValueError(f"unknown closed-loop scenario '{name}'; available: {', '.join(SCENARIOS)}")
    pairs = []  # (label, mapping result, observer result)
    for name in progress(chosen, "bench closed-loop", "scenario"):  # a bar over the scenarios, with the time left
        if name == "single_spring":
            runs = single_spring_report(report_dir, duration_s)
            pairs += [(f"single_spring, {k}", runs["mapping"][k].result, runs["observer"][k].result)
                      for k in runs["mapping"]]
        elif name == "opposing":
            runs = opposing_report(report_dir, duration_s)
            for (case, kind), by_name in runs.items():
                if kind == "mapping":
                    pairs += [(f"opposing, {k}", v.result, runs[(case, "observer")][k].result) for k, v in by_name.items()]
        elif name == "nozzle":
            runs = nozzle_report(report_dir, 3 * duration_s)
            for kind, label in (("mapping", "uncoupled"), ("coupled", "power-coupled")):
                pairs += [(f"{k} ({label} mapping)", v.result, runs["observer"][k].result) for k, v in runs[kind].items()]
        else:
            runs = sensor_report(report_dir, duration_s)
            pairs += [(f"single_spring, 1.0 Hz, {case}", v["mapping"].result, v["observer"].result)
                      for case, v in runs.items()]
    rows, ratios, beyond = [], [], []
    for label, mapped, observed in pairs:
        m, o = mapped.metrics(), observed.metrics()
        moving = np.ptp(observed.true_m, axis=0).max() > 0.2 * np.ptp(observed.reference_m, axis=0).max()
        ratio = o["measurement_rms_mm"] / m["measurement_rms_mm"]
        if moving:
            ratios.append(ratio)
        beyond.append(max(m["time_beyond_power_limit_s"], o["time_beyond_power_limit_s"]))
        rows.append({"scenario": label, "mapping_meas_mm": m["measurement_rms_mm"], "observer_meas_mm": o["measurement_rms_mm"],
                     "ratio": ratio, "mapping_true_track_mm": m["true_tracking_rms_mm"], "observer_true_track_mm": o["true_tracking_rms_mm"],
                     "observer_step_us_median": o["compute_median_us"], "observer_step_us_p99": o["compute_p99_us"],
                     "plant_moves": bool(moving)})
    ours = float(np.median([r["observer_step_us_median"] for r in rows])) * 1e-6
    baseline = float(np.median([p[1].metrics()["compute_median_us"] for p in pairs])) * 1e-6
    return BenchResult(
        name="closed-loop",
        ours_s=ours,
        baseline="linear resistance mapping (eq. 2.44 / 2.47 with the convert rule / 2.56-2.58), same plant, same "
                 "controller",
        baseline_s=baseline,
        agreement={"max_measurement_error_ratio_observer_over_mapping": float(max(ratios)) if ratios else None,
                   "max_time_beyond_power_limit_s": float(max(beyond))},
        rows=rows,
        details={"scenarios": list(chosen), "duration_s": duration_s, "nozzle_duration_s": 3 * duration_s,
                 "report_dir": str(report_dir),
                 "observer_step_us_p99_max": float(max(r["observer_step_us_p99"] for r in rows)),
                 "note": "ours_s / baseline_s are median computation times per control step (estimator + controller); "
                         "set points where the plant does not move (the pre-stressed model pair) are excluded from the "
                         "ratio",
                 "targets": {"measurement_error_ratio_at_most": 0.5, "time_beyond_power_limit_s": 0.0,
                             "observer_step_s_at_most": 1 / 400},
                 "machine": machine_info()},
    )
