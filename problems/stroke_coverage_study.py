"""Do the single spring's set points lie within each test wire's stroke? The nominal wire's against each wire's own.

The benchmark's single-spring set points are a sinusoid (and steps) about mid-stroke with an amplitude of 0.35 of the
calibrated full scale (:func:`mpc.montecarlo.stroke_set_points`). Until session 23 every test wire was given the
*nominal* wire's (``Task.set_points == "nominal"``); a wire whose calibrated stroke is shorter than the nominal set
points' lowest position (most contracted) cannot reach it at any power within the limits, so its tracking error has a
floor no controller can go below, and the ratio of any two controllers' errors on it tends to 1. This study calibrates
the benchmark's test wires (its plan's population, seed and calibration; the mapping's cycling only, no
self-calibration: the stroke is the mapping's displacement range) and reports per wire its stroke, how far the nominal
set points go beyond it, and, from a benchmark JSON whose rows ran with the nominal set points (``--rows``), each
wire's ratio of the RTI NMPC on the self-calibrated observer to the tuned PI on its mapping, split by whether the wire
can reach them.

    git show be82f44:reports/bench/mpc.json > /tmp/nominal_rows.json   # the last rows with the nominal set points
    python problems/stroke_coverage_study.py --rows /tmp/nominal_rows.json \
        --out reports/mpc/stroke_coverage.md --json reports/mpc/stroke_coverage.json
    python problems/stroke_coverage_study.py --from-json reports/mpc/stroke_coverage.json --out reports/mpc/stroke_coverage.md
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
from sma_opt.atomic import write_json_atomic, write_text_atomic

SYSTEM = "single_spring"
#: The set points whose per-wire ratios the report splits (the tracking targets' set points).
SCENARIOS = ("1.0 Hz", "2.0 Hz", "Step")
#: A wire reaches the nominal set points when its stroke goes at least this far beyond their lowest position (m):
#: the mapping's full scale is the calibration's steady extreme, a sinusoid needs it within a period.
REACH_MARGIN_M = 0.0


def coverage(stroke_min_m: float, stroke_max_m: float, centre_m: float, amplitude_m: float) -> dict:
    """How set points ``centre_m +- amplitude_m`` (m) lie in a calibrated stroke ``[stroke_min_m, stroke_max_m]`` (m;
    the single spring contracts towards negative positions): ``reaches`` (both extremes inside, with
    :data:`REACH_MARGIN_M`), ``shortfall_mm`` (how far the lowest set point lies beyond the stroke; 0 if inside) and
    ``lowest_share`` (the lowest set point as a share of the stroke, 1 at its contracted end)."""
    if not (np.isfinite([stroke_min_m, stroke_max_m, centre_m, amplitude_m]).all() and stroke_min_m < stroke_max_m
            and amplitude_m > 0.0):
        raise ValueError(f"coverage: need a finite stroke with min < max and a positive amplitude, got "
                         f"[{stroke_min_m}, {stroke_max_m}], {centre_m} +- {amplitude_m}")
    lowest, highest = centre_m - amplitude_m, centre_m + amplitude_m
    reaches = lowest >= stroke_min_m + REACH_MARGIN_M and highest <= stroke_max_m - REACH_MARGIN_M
    return {"reaches": bool(reaches), "shortfall_mm": 1e3 * max(0.0, stroke_min_m - lowest),
            "lowest_share": (stroke_max_m - lowest) / (stroke_max_m - stroke_min_m)}


def per_wire_ratios(bench: dict, scenario: str) -> list[float]:
    """Each test wire's true tracking error of the RTI NMPC on the self-calibrated observer over the tuned PI on its
    mapping, at ``scenario``, from a benchmark JSON's rows."""
    rows = {(r["estimator"], r["controller"]): r for r in bench["rows"]
            if r["system"] == SYSTEM and r["scenario"] == scenario and "per_wire" in r}
    ours = rows[("adaptive", "rti")]["per_wire"]["true_tracking_rms_mm"]
    base = rows[("mapping", "pid")]["per_wire"]["true_tracking_rms_mm"]
    return [a / b for a, b in zip(ours, base)]


def split(ratios: list[float], reaches: list[bool]) -> dict:
    """Median of ``ratios`` over every wire, the wires that reach and those that do not (None where there are none)."""
    if len(ratios) != len(reaches):
        raise ValueError(f"split: {len(ratios)} ratios for {len(reaches)} wires")
    out = {}
    for name, keep in (("all", [True] * len(reaches)), ("reach", reaches), ("short", [not r for r in reaches])):
        chosen = [v for v, k in zip(ratios, keep) if k]
        out[name] = {"wires": len(chosen), "median": float(np.median(chosen)) if chosen else None}
    return out


def study(wires: int, rows_json: str | None, progress: bool = True) -> dict:
    """Calibrate the benchmark's first ``wires`` single-spring test wires (mapping only) and measure the coverage of
    the nominal set points; with ``rows_json`` (a benchmark JSON with the nominal set points) the ratios split."""
    bench = json.loads(Path(bm.__file__).resolve().parents[1].joinpath("reports", "bench", "mpc.json").read_text())
    plan = bench["details"]["plan"]
    cycles = plan["calibration_cycles"]
    began = time.perf_counter()
    task = mc.nominal_task(SYSTEM, cycles)
    rigs, rejected = bm.calibrated_rigs(SYSTEM, wires, bm.TEST_SEED, bm.plan_spread(plan, SYSTEM), cycles, False,
                                        progress=progress)
    per_wire = []
    for i, rig in enumerate(rigs):
        m = rig.mapping
        own_centre, own_amplitude = mc.stroke_set_points(m)
        per_wire.append({"index": i, "draw": rig.wire.index, "stroke_mm": 1e3 * m.full_scale_m,
                         "stroke_min_mm": 1e3 * m.displacement_min_m, "stroke_max_mm": 1e3 * m.displacement_max_m,
                         "own_lowest_mm": 1e3 * (own_centre - own_amplitude),
                         **coverage(m.displacement_min_m, m.displacement_max_m, task.centre_m, task.amplitude_m)})
    result = {"name": "stroke_coverage", "wires": wires, "seed": bm.TEST_SEED, "calibration_cycles": cycles,
              "rejected": rejected, "nominal_centre_mm": 1e3 * task.centre_m,
              "nominal_amplitude_mm": 1e3 * task.amplitude_m, "per_wire": per_wire, "rows_from": None, "ratios": {},
              "runtime_s": None}
    if rows_json is not None:
        rows = json.loads(Path(rows_json).read_text())
        rule = bm.plan_set_points(rows["details"]["plan"], SYSTEM)
        if rule != "nominal":
            raise ValueError(f"--rows {rows_json}: its single-spring rows ran with the '{rule}' set points, not the "
                             "nominal wire's")
        reaches = [w["reaches"] for w in per_wire]
        result["rows_from"] = str(rows_json)
        result["ratios"] = {s: {"per_wire": (r := per_wire_ratios(rows, s)[:wires]), **split(r, reaches)}
                            for s in SCENARIOS}
    result["runtime_s"] = time.perf_counter() - began
    return result


def markdown(result: dict) -> str:
    """The report of a :func:`study` result."""
    wires = result["per_wire"]
    short = [w for w in wires if not w["reaches"]]
    strokes = [w["stroke_mm"] for w in wires]
    lowest = result["nominal_centre_mm"] - result["nominal_amplitude_mm"]
    lines = ["# The single spring's set points against each test wire's stroke", "",
             f"Written by `python problems/stroke_coverage_study.py --wires {result['wires']}"
             + (" --rows ROWS" if result["rows_from"] else "")
             + f"` ({(result['runtime_s'] or 0) / 60:.0f} min; ROWS: the benchmark JSON of commit be82f44, the last "
             "with the nominal set points, `git show be82f44:reports/bench/mpc.json`). The benchmark's test wires "
             f"(seed {result['seed']}, {result['calibration_cycles']} calibration cycles, the mapping's cycling only). "
             f"The nominal wire's set points span {lowest:.3f} to "
             f"{result['nominal_centre_mm'] + result['nominal_amplitude_mm']:.3f} mm (mid-stroke +- 0.35 of its full "
             "scale); each wire's own (mpc.montecarlo.wire_task, the benchmark's rule since session 23) the same shares "
             "of its own stroke.", "",
             f"**{len(short)} of {len(wires)} test wires cannot reach the nominal set points**: their calibrated "
             f"stroke ends short of {lowest:.3f} mm (strokes {min(strokes):.3f} to {max(strokes):.3f} mm, median "
             f"{np.median(strokes):.3f} mm). On them any controller's error has a floor, and the ratio of two "
             "controllers' errors tends to 1."]
    if result["ratios"]:
        lines += ["", "RTI NMPC on the self-calibrated observer over the tuned PI on the mapping, per wire, the rows "
                      "with the nominal set points; median over the wires:", "",
                  "| set point | all wires | wires that reach | wires that cannot |", "|---|---|---|---|"]
        for scenario, r in result["ratios"].items():
            cells = [f"{r[k]['median']:.2f} ({r[k]['wires']})" if r[k]["median"] is not None else "- (0)"
                     for k in ("all", "reach", "short")]
            lines.append(f"| {scenario} | " + " | ".join(cells) + " |")
    lines += ["", "Per wire (stroke mm, the nominal set points' shortfall beyond it mm; the wire's own lowest set point "
                  "mm" + ("; RTI / PI at " + ", ".join(result["ratios"]) if result["ratios"] else "") + "):", ""]
    for w in wires:
        extra = ("; " + ", ".join(f"{result['ratios'][s]['per_wire'][w['index']]:.2f}" for s in result["ratios"])
                 if result["ratios"] else "")
        lines.append(f"- {w['index']}: {w['stroke_mm']:.3f}, {w['shortfall_mm']:.3f}"
                     f"{'' if w['reaches'] else ' (cannot reach)'}; {w['own_lowest_mm']:.3f}{extra}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--wires", type=int, default=30, help="test wires (default 30, the benchmark's)")
    parser.add_argument("--rows", default=None, help="a benchmark JSON whose single-spring rows ran with the nominal "
                                                     "set points (the ratios split by reach)")
    parser.add_argument("--json", default=None, help="write the result here")
    parser.add_argument("--out", default=None, help="write the report here")
    parser.add_argument("--from-json", default=None, help="write the report from this result (no run)")
    args = parser.parse_args(argv)
    if not 1 <= args.wires <= 30:
        parser.error(f"--wires must lie in [1, 30], got {args.wires}")
    result = json.loads(Path(args.from_json).read_text()) if args.from_json else study(args.wires, args.rows)
    if args.json and not args.from_json:
        print(f"wrote {write_json_atomic(result, args.json)}")
    text = markdown(result)
    if args.out:
        print(f"wrote {write_text_atomic(text, args.out)}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
