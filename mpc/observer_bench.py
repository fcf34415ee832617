"""``sma-opt bench observer``: the resistance observer's update per sample, first-order Newton guess against none.

A recorded open-loop run of the opposing pair (test wire 0 of the benchmark's seed, a polycrystalline plant, its
sensor: noise, quantisation, delay; powers alternating at 1 Hz through both wires' transformations, 400 Hz) is fed
to the observer twice per repeat, sample by sample:

- ours: :class:`~sma_opt.sensing.observer.ResistanceObserver` as it runs, each step's Newton started from the last
  step's stages moved to first order by their sensitivities;
- baseline: the same observer made to forget its last step every sample, so Newton starts from the last stages
  shifted by the change of state (what it did before session 15).

Both on the nominal constants, zeroed at the lock: on three sub-populations (the law of the benchmark's opposing
self-calibrated observer, ``mpc.self_calibration.OBSERVER_GRAINS``; the headline) and on the single crystal (a
case). Headline times are the median per sample of ``update`` plus ``displacement`` over the repeats (both fed
alternately, sample by sample, so the machine's load falls on both alike), with the p99 and the maximum in the
rows; agreement: the largest difference of their positions (m) and the Newton evaluations per sample of each.
"""

from __future__ import annotations

import numpy as np

from sma_opt.bench import BenchResult, machine_info

SYSTEM = "opposing"
RATE_HZ = 400.0


def recorded_run(duration_s: float, seed: int = 2, index: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(readings (n, 2) ohm, powers (n, 2) W of the interval before each reading, the reading at the lock)`` of the
    open-loop run."""
    from mpc.population import WireSpread, draw, wire_plant

    plant = wire_plant(draw(SYSTEM, index + 1, seed, WireSpread())[index], compiled=True)
    t = np.arange(int(round(duration_s * RATE_HZ))) / RATE_HZ
    swing = 0.15 * np.sin(2 * np.pi * 1.0 * t)
    powers = np.clip(np.column_stack([0.17 + swing, 0.17 - swing]), 0.0, 0.35)
    readings, applied, last = [], [], np.zeros(2)
    for p in powers:  # as the harness runs: read, estimate with the powers of the interval just ended, apply
        readings.append(np.asarray(plant.measure(), dtype=float))
        applied.append(last)
        plant.step(p)
        last = p
    return np.array(readings), np.array(applied), readings[0]


def _observer(grains: int | None):
    from mpc.population import NOMINAL_SETS, nominal_lock
    from sma_opt.model.polycrystal import as_polycrystal
    from sma_opt.parameters import load_parameters
    from sma_opt.sensing.observer import ResistanceObserver

    params = load_parameters(NOMINAL_SETS[SYSTEM])
    if grains:
        params = as_polycrystal(params, grains)
    return ResistanceObserver(params, SYSTEM, nominal_lock(SYSTEM, RATE_HZ), RATE_HZ)


def _count_evaluations(observer) -> dict:
    """Wrap the observer's own kernel's Newton evaluation with a counter (each observer built here has its own)."""
    counter = {"evaluations": 0}
    evaluate = observer._kernel._evaluate

    def counted(z, p):
        counter["evaluations"] += 1
        return evaluate(z, p)

    observer._kernel._evaluate = counted
    return counter


def compare(grains: int | None, readings: np.ndarray, powers: np.ndarray, lock: np.ndarray, repeats: int) -> dict:
    """Per-sample times (s) of both observers over ``repeats`` passes, their largest position difference (m) and
    their Newton evaluations per sample."""
    import time

    ours, baseline = _observer(grains), _observer(grains)
    counts = {"ours": _count_evaluations(ours), "baseline": _count_evaluations(baseline)}
    times = {"ours": [], "baseline": []}
    worst = 0.0
    for repeat in range(repeats):
        a, b = ours.clone(), baseline.clone()
        a.zero(lock)
        b.zero(lock)
        for k, (reading, power) in enumerate(zip(readings, powers)):
            positions = {}
            for name, observer in ((("ours", a), ("baseline", b)) if (k + repeat) % 2 else
                                   (("baseline", b), ("ours", a))):
                if name == "baseline":
                    observer._last_step = None
                begin = time.perf_counter()
                observer.update(reading, power)
                positions[name] = observer.displacement()
                times[name].append(time.perf_counter() - begin)
            worst = max(worst, float(np.max(np.abs(np.asarray(positions["ours"]) - positions["baseline"]))))
    samples = repeats * len(readings)
    return {"times": {k: np.array(v) for k, v in times.items()}, "worst_m": worst,
            "evaluations_per_sample": {k: c["evaluations"] / samples for k, c in counts.items()}}


def run(repeats: int = 3, duration_s: float = 4.0) -> BenchResult:
    from mpc.self_calibration import OBSERVER_GRAINS

    if repeats < 1 or not 0.5 <= duration_s <= 60.0:
        raise ValueError(f"bench observer needs repeats >= 1 and duration_s in [0.5, 60] s, got {repeats} and "
                         f"{duration_s}")
    readings, powers, lock = recorded_run(duration_s)
    rows, cases = [], []
    for label, grains in ((f"{OBSERVER_GRAINS[SYSTEM]} sub-populations", OBSERVER_GRAINS[SYSTEM]),
                          ("single crystal", None)):
        c = compare(grains, readings, powers, lock, repeats)
        for name, t in c["times"].items():
            rows.append({"law": label, "guess": "first order (ours)" if name == "ours" else "shifted (baseline)",
                         "median_ms": 1e3 * float(np.median(t)), "p99_ms": 1e3 * float(np.percentile(t, 99)),
                         "max_ms": 1e3 * float(np.max(t)),
                         "newton_evaluations_per_sample": c["evaluations_per_sample"][name]})
        ours_s, baseline_s = float(np.median(c["times"]["ours"])), float(np.median(c["times"]["baseline"]))
        cases.append({"name": label, "ours_s": ours_s, "baseline": "shifted last stages", "baseline_s": baseline_s,
                      "speedup": baseline_s / ours_s,
                      "agreement": {"max_position_difference_m": c["worst_m"],
                                    "newton_evaluations_per_sample_ours": c["evaluations_per_sample"]["ours"],
                                    "newton_evaluations_per_sample_baseline": c["evaluations_per_sample"]["baseline"]}})
    head = cases[0]
    return BenchResult(name="observer", ours_s=head["ours_s"],
                       baseline=f"the same observer ({head['name']}), Newton from the shifted last stages",
                       baseline_s=head["baseline_s"], agreement=head["agreement"], rows=rows,
                       details={"system": SYSTEM, "samples": int(len(readings)), "repeats": repeats,
                                "duration_s": duration_s, "rate_hz": RATE_HZ,
                                "plant": "opposing test wire 0 of seed 2 (polycrystalline), open loop, 1 Hz",
                                "machine": machine_info()},
                       cases=cases)
