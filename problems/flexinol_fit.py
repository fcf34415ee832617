"""Fit the constant-stress Flexinol data (shared/data/flexinol_constant_stress): regenerates reports/identify/flexinol/.

The three thermal cycles at 50, 100 and 150 MPa are fitted together with the ``constant_stress``
model, starting from ``furst2012_tensile_100um`` with the transformation line, its slope, the
hysteresis width and eps_T estimated from the logs' mid-stroke temperatures
(:mod:`sma_opt.identify.initial`); then Ipopt fits the
transformation-stress line, its slope, the hysteresis width, the transformation strain and the
activation volume (the front width: the polycrystal transforms over tens of kelvin, the single
crystal over one). Every 4th sample is used (quasi-static data, 0.9 K apart).

How to check the fitted set on a stress level it has not seen: ``sma-opt predict`` on a fourth
test (e.g. 200 MPa, same rig and ramp) and compare the RMS strain residual with the fit's; the
report does the leave-one-out version of that with the three levels available.

Run: ``python problems/flexinol_fit.py`` (a few minutes).
"""

from __future__ import annotations

import sys
from pathlib import Path


from sma_opt.atomic import write_json_atomic, write_text_atomic
from sma_opt.identify.fit import FitError, FitSettings, fit, predict
from sma_opt.identify.logs import read_flexinol_constant_stress
from sma_opt.identify.report import plot_signals
from sma_opt.parameters import load_parameters

DATA = next((p / "shared" / "data" / "flexinol_constant_stress" for p in Path(__file__).resolve().parents
             if (p / "shared" / "data" / "flexinol_constant_stress").is_dir()), Path("shared/data/flexinol_constant_stress"))
REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "identify" / "flexinol"
STRESSES = (50, 100, 150)
NAMES = ["transformation_stress_low", "stress_temperature_slope", "hysteresis_width", "transformation_strain",
         "activation_volume"]
EVERY = 4
#: Wider than the default start/4..4 x start (the estimate puts T_L at 335.8 K, where sigma_A is about
#: 44 MPa; at the shipped T_L = 311 K the same line gives -145 MPa); the polycrystal needs a much
#: smaller activation volume.
BOUNDS = {"transformation_stress_low": (-400e6, 400e6), "activation_volume": (1e-26, 1e-21),
          "hysteresis_width": (10e6, 600e6), "stress_temperature_slope": (1e5, 2e7), "transformation_strain": (0.01, 0.08)}


def logs_for(stresses):
    return [read_flexinol_constant_stress(DATA / f"filtered_data_{s}MPa.txt").every(EVERY) for s in stresses]


def main() -> int:
    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    base = load_parameters("furst2012_tensile_100um")
    logs = logs_for(STRESSES)
    from sma_opt.identify.initial import estimate_constant_stress

    start = estimate_constant_stress(logs, base)  # from the mid-stroke temperatures at the three stresses
    start_rms = sum(predict(log, "constant_stress", start)["rms"][log.name]["strain"] for log in logs)
    result = fit(logs, "constant_stress", start, NAMES, BOUNDS, settings=FitSettings(max_iter=400))
    result.parameters.save(REPORT_DIR / "flexinol_fitted.json")
    write_json_atomic({**result.summary(), "estimated_start": {n: start[n] for n in NAMES[:4]},
                       "estimated_start_rms_sum": start_rms}, REPORT_DIR / "fit.json")
    plot_signals(result.signals, REPORT_DIR / "fit.png")

    # Leave one stress level out: estimate and fit on two, predict the third.
    held_out = {}
    for left in STRESSES:
        train = logs_for([s for s in STRESSES if s != left])
        try:
            partial = fit(train, "constant_stress", estimate_constant_stress(train, base), NAMES, BOUNDS,
                          settings=FitSettings(max_iter=800))
            test = logs_for([left])[0]
            held_out[left] = {"fit_rms": partial.rms, "predicted_rms": predict(test, "constant_stress", partial.parameters)["rms"]}
        except FitError as exc:
            held_out[left] = {"error": str(exc)}
    write_json_atomic(held_out, REPORT_DIR / "leave_one_out.json")

    rows = ["| constant | fitted | standard error | furst2012_tensile_100um | furst2012_opposing | furst2012_single_spring |",
            "|---|---|---|---|---|---|"]
    sets = [load_parameters(n) for n in ("furst2012_tensile_100um", "furst2012_opposing", "furst2012_single_spring")]
    for name in NAMES:
        rows.append(f"| {name} | {result.values[name]:.5g} | {result.stderr[name]:.3g} | " + " | ".join(f"{s[name]:.4g}" for s in sets) + " |")
    lines = ["# Flexinol constant-stress data: fitted constants", "",
             "Data: shared/data/flexinol_constant_stress (50, 100, 150 MPa thermal cycles, every 4th sample). Model: "
             "`constant_stress` (single crystal, smoothed rates). Start: estimated from the mid-stroke temperatures, then "
             f"Ipopt ({result.status}, {result.iterations} iterations, {result.solve_time_s:.0f} s). Regenerate with "
             "`python problems/flexinol_fit.py`.", "", *rows, "",
             "RMS strain residual per test: " + ", ".join(f"{k}: {v['strain']:.3g}" for k, v in result.rms.items()), "",
             "Leave-one-out (fit two stress levels, predict the third):", ""]
    for left, info in held_out.items():
        if "error" in info:
            lines.append(f"- {left} MPa held out: fit failed ({info['error']})")
        else:
            predicted = next(iter(info["predicted_rms"].values()))["strain"]
            lines.append(f"- {left} MPa held out: predicted RMS strain {predicted:.3g}")
    if result.warnings:
        lines += ["", "Warnings:", ""] + [f"- {w}" for w in result.warnings]
    lines += ["", "Reading the result: the fitted model places each stress level's transformations at the measured "
              "temperatures (their shift with stress sets the slope, about 7 MPa/K against the tables' 4-6), and the "
              "transformation strain near 3.8 %. It cannot follow the gradual tails of the polycrystal: the single "
              "crystal's fronts are sharp, so the fit widens them with a far smaller activation volume and then trades "
              "the hysteresis width against sigma_AL (correlation -1, width at its bound). Treat sigma_AL and the width "
              "as one combination here; a polycrystalline (distributed) model is the fix, not tighter bounds.",
              "", "![measured and fitted strain](fit.png)", ""]
    write_text_atomic("\n".join(lines), REPORT_DIR / "README.md")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
