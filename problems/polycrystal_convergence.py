"""How many sub-populations the polycrystal needs: regenerates reports/model/polycrystal_convergence.{json,md}.

The Flexinol 100 MPa thermal cycle (every 2nd sample) is run with the fitted polycrystal's
constants (reports/identify/flexinol/flexinol_polycrystal.json) at 4, 8, ..., 128
sub-populations, each by the fit's own Radau IIA steps of degree 5 between the samples
(:func:`sma_opt.identify.fit.predict`; the fit uses degree 3, so the changes below are the
quadrature's, not the steps'; tests/model/test_polycrystal_convergence.py reruns it at degree 3).
scipy's adaptive Radau (:mod:`sma_opt.identify.reference`) agreed with it to a few parts in 1e9
on the earlier fitted set but crawls where every sub-population starts fully in M+, as here. For each count the change when it is doubled is reported: RMS and largest
strain change, and both relative to the stroke. Each sub-population's front is sharp, so the
largest change halves with each doubling (about one sub-population's share of the stroke); the
RMS falls faster. The default count (:data:`sma_opt.model.polycrystal.DEFAULT_GRAIN_COUNT`) is
read off this table.

Run: ``python problems/polycrystal_convergence.py`` (under a minute).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from sma_opt.data import FLEXINOL_CONSTANT_STRESS
from sma_opt.atomic import write_json_atomic, write_text_atomic
from sma_opt.identify.logs import read_flexinol_constant_stress
from sma_opt.identify.fit import FitSettings, predict
from sma_opt.model.polycrystal import DEFAULT_GRAIN_COUNT
from sma_opt.parameters import load_parameters

ROOT = Path(__file__).resolve().parents[1]
FITTED = ROOT / "reports" / "identify" / "flexinol" / "flexinol_polycrystal.json"
DATA = FLEXINOL_CONSTANT_STRESS
REPORT = ROOT / "reports" / "model"
COUNTS = (4, 8, 16, 32, 64, 128)
#: Radau IIA degree of the study's steps (order 2 * degree - 1).
STUDY_DEGREE = 5


def main() -> int:
    params = load_parameters(FITTED)
    log = read_flexinol_constant_stress(DATA / "filtered_data_100MPa.txt").every(2)
    strains, seconds = {}, {}
    for count in COUNTS:
        begin = time.perf_counter()
        strains[count] = predict(log, "constant_stress", params.with_values(source="convergence study", grain_count=count),
                                 FitSettings(degree=STUDY_DEGREE))["signals"]["predicted_strain"]
        seconds[count] = time.perf_counter() - begin
        print(f"{count} sub-populations: {seconds[count]:.1f} s", flush=True)
    stroke = float(np.ptp(strains[COUNTS[-1]]))
    rows = []
    for count in COUNTS[:-1]:
        change = strains[2 * count] - strains[count]
        rows.append({"count": count, "rms_change": float(np.sqrt(np.mean(change ** 2))),
                     "max_change": float(np.max(np.abs(change))), "stroke": stroke, "seconds": seconds[count]})
    write_json_atomic({"log": log.name, "parameters": str(FITTED.relative_to(ROOT)), "rows": rows,
                       "default_count": DEFAULT_GRAIN_COUNT}, REPORT / "polycrystal_convergence.json")
    lines = ["# Polycrystal: convergence in the number of sub-populations", "",
             f"Flexinol {log.name} cycle with the fitted polycrystal's constants, strain by the fit's Radau IIA steps of degree 5, each count "
             "against twice as many. Regenerate with `python problems/polycrystal_convergence.py`.", "",
             "| sub-populations | RMS change (strain %) | largest change (strain %) | RMS / stroke | largest / stroke | run (s) |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['count']} | {100 * r['rms_change']:.4f} | {100 * r['max_change']:.4f} | "
                     f"{r['rms_change'] / stroke:.2e} | {r['max_change'] / stroke:.2e} | {r['seconds']:.1f} |")
    lines += ["", f"Default when a set does not say: {DEFAULT_GRAIN_COUNT}.", ""]
    write_text_atomic("\n".join(lines), REPORT / "polycrystal_convergence.md")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
