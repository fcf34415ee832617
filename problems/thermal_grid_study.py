"""Grid convergence of the clamped 1-D wire (issue 8): regenerates reports/thermal/grid.md.

Four stretched grids, each about twice as fine as the last near the clamps, on the two uses of the
model: the design-chart point (20 mm wire, 0.0045 W/mm, 150 MPa: usable stroke, hot resistance
per length) and the B.3.3 tensile test of a 47.8 mm wire at 0.004 W/mm (stress on loading at 3 %
and at 5.9 % strain in the second cycle, the austenite fraction before cycling). Differences are
against the finest grid; the default grid (``HalfWireGrid.stretched`` defaults) is the one chosen.
Run: ``python problems/thermal_grid_study.py`` (about two minutes).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from sma_opt.atomic import write_text_atomic
from sma_opt.parameters import load_parameters
from sma_opt.protocols.presets import tensile_test
from sma_opt.simulate import SimulationSettings, simulate
from sma_opt.thermal import HalfWireGrid
from sma_opt.thermal.design import end_loss
from sma_opt.thermal.system import ClampedSingleWire

sys.path.insert(0, str(Path(__file__).resolve().parent))
from thermal_tensile_study import stress_at  # noqa: E402  (the study's own cycle measure)

REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "thermal"
GRIDS = {  # (first cell m, growth, largest cell m)
    "coarse": (1e-4, 1.4, 8e-3),
    "default": (5e-5, 1.2, 4e-3),
    "fine": (2.5e-5, 1.1, 2e-3),
    "finest": (1.25e-5, 1.05, 1e-3),
}


def tensile(grid_spec, length=0.0478, power=0.004) -> dict:
    params = load_parameters("furst2012_tensile_100um").with_values(wire_length=length)
    system = ClampedSingleWire(params, grid=HalfWireGrid.stretched(length, *grid_spec))
    begin = time.perf_counter()
    df = simulate(system, None, tensile_test(params, power, cycles=2, twin=True), initial_state=system.initial_state(1.0, 0.0),
                  settings=SimulationSettings(sample_rate_hz=20.0)).to_dataframe()
    elapsed = time.perf_counter() - begin
    cycles = df[df.segment == df.segment.max()]
    second = cycles[cycles.time_s >= cycles.time_s.iloc[0] + 0.5 * (cycles.time_s.iloc[-1] - cycles.time_s.iloc[0])]
    run = {"strain": second.strain.to_numpy(), "stress_MPa": second.stress_Pa.to_numpy() / 1e6}
    before = df[df.segment == df.segment.max() - 1]
    return {"cells": system.model.cells, "s3": stress_at(run, 0.03), "s59": stress_at(run, 0.059),
            "austenite": float(before.austenite_fraction.iloc[-1]), "seconds": elapsed}


def main() -> int:
    params = load_parameters("furst2012_tensile_100um")
    rows = {}
    for name, spec in GRIDS.items():
        chart = end_loss(params, 0.02, 4.5, 150e6, grid=HalfWireGrid.stretched(0.02, *spec))
        rows[name] = {"chart": chart, "tensile": tensile(spec)}
    ref = rows["finest"]
    lines = ["# Grid convergence of the clamped wire", "", __doc__.split("Run:")[0].strip(), "",
             "| grid | cells (20 / 47.8 mm) | stroke ratio | hot ohm/mm | tensile: stress at 3 % (MPa) | at 5.9 % (MPa) "
             "| austenite before cycling | tensile run (s) |", "|---|---|---|---|---|---|---|---|"]
    for name, row in rows.items():
        c, t = row["chart"], row["tensile"]
        cells_chart = HalfWireGrid.stretched(0.02, *GRIDS[name]).cells
        lines.append(
            f"| {name} {GRIDS[name]} | {cells_chart} / {t['cells']} | {c.stroke_ratio:.4f} ({c.stroke_ratio - ref['chart'].stroke_ratio:+.4f}) "
            f"| {c.resistance_hot_ohm_per_m / 1e3:.5f} ({(c.resistance_hot_ohm_per_m - ref['chart'].resistance_hot_ohm_per_m) / 1e3:+.5f}) "
            f"| {t['s3']:.1f} ({t['s3'] - ref['tensile']['s3']:+.1f}) | {t['s59']:.1f} ({t['s59'] - ref['tensile']['s59']:+.1f}) "
            f"| {t['austenite']:.4f} ({t['austenite'] - ref['tensile']['austenite']:+.4f}) | {t['seconds']:.1f} |")
    lines += ["", "In brackets: the difference from the finest grid. The single-crystal model transforms each cell "
              "almost at once, so the front position, and with it the transformed share, moves in steps of a cell "
              "near the clamp: the differences shrink with the cell size there rather than smoothly.", ""]
    write_text_atomic("\n".join(lines), REPORT_DIR / "grid.md")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
