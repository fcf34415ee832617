"""Fit the constant-stress Flexinol data (shared/data/flexinol_constant_stress): regenerates reports/identify/flexinol/.

The three thermal cycles at 50, 100 and 150 MPa are fitted together with the ``constant_stress``
model of a polycrystalline wire (:mod:`sma_opt.model.polycrystal`): the transformation-stress
line (sigma_AL at T_L = 343.15 K, the middle of the data's transformations, and its slope), the
hysteresis width, eps_T and the sub-populations' spread, skew and tail. The activation volume is
held at :data:`ACTIVATION_VOLUME`: the logs have no time axis (a quasi-static ramp is assumed), so
the rate the volume sets is not in the data, and left free it trades against sigma_AL and the
width (correlated beyond 0.999). The run shows this: a last fit frees it from the reported
optimum and fit.json keeps its value, standard error and correlations (``free_volume``).

Deterministic pipeline (no random draws):

1. start values: the transformation line, its slope, the width and eps_T from the logs'
   mid-stroke temperatures (:mod:`sma_opt.identify.initial`), the distribution from
   :data:`DISTRIBUTION_START`;
2. continuation in the sub-population count, :data:`COUNTS`: each fit starts from the last, the first
   from each of :data:`TAIL_STARTS` (the cheapest kept);
3. the single crystal fitted the same way, for comparison;
4. leave one stress level out: steps 1-2 on two levels, the third predicted;
5. every RMS also by scipy's adaptive Radau (:mod:`sma_opt.identify.reference`), so the fit's
   discretisation error is stated, not assumed.

``--reduced`` runs the same pipeline at :data:`REDUCED` (every 8th sample, 8 sub-populations, about
20 s) and prints its constants; the full run commits them in fit.json (``reduced``), so that a test
can rerun the reduced pipeline and compare.

Run: ``python problems/flexinol_fit.py`` (about 7 minutes on two cores).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from sma_opt.data import FLEXINOL_CONSTANT_STRESS
from sma_opt.atomic import write_json_atomic, write_text_atomic
from sma_opt.identify.fit import FitSettings, fit, predict
from sma_opt.identify.result import FitError
from sma_opt.identify.initial import estimate_constant_stress
from sma_opt.identify.logs import read_flexinol_constant_stress
from sma_opt.identify.reference import constant_stress_strain
from sma_opt.parameters import SPECS, ParameterSet, load_parameters

DATA = FLEXINOL_CONSTANT_STRESS
REPORT_DIR = Path(__file__).resolve().parents[1] / "reports" / "identify" / "flexinol"
STRESSES = (50, 100, 150)
BASE = "furst2012_tensile_100um"
#: T_L (K) inside the data's transformation range, so that sigma_AL is a transformation stress the
#: wire reaches (with the base set's 311 K it is negative) and nearly uncorrelated with the slope.
REFERENCE_TEMPERATURE = 343.15
SINGLE_CRYSTAL = ["transformation_stress_low", "stress_temperature_slope", "hysteresis_width", "transformation_strain",
                  "activation_volume"]
DISTRIBUTION = ["transformation_stress_spread", "transformation_stress_skew", "transformation_stress_tail"]
NAMES = [n for n in SINGLE_CRYSTAL if n != "activation_volume"] + DISTRIBUTION
#: The polycrystal's activation volume (m^3), held (see the module docstring): inside one standard error of the
#: free fit's value, and large enough that each sub-population's front is narrower than the spread of the
#: population, which then carries the gradual tails.
ACTIVATION_VOLUME = 5e-25
DISTRIBUTION_START = {"transformation_stress_spread": 30e6, "transformation_stress_skew": 0.0}
BOUNDS = {"transformation_stress_low": (-400e6, 600e6), "stress_temperature_slope": (1e6, 2e7),
          "hysteresis_width": (20e6, 900e6), "transformation_strain": (0.02, 0.08), "activation_volume": (1e-26, 1e-20),
          "transformation_stress_spread": (1e5, 5e8), "transformation_stress_skew": (-3.0, 3.0),
          "transformation_stress_tail": (0.12, 3.0)}
#: Starts of the distribution's tail for the first stage. The cost has basins where a heavy tail (small tail
#: constant) puts some sub-populations out of reach of the data's temperatures and a larger eps_T makes up the
#: stroke; the start decides which one the fit lands in.
TAIL_STARTS = (0.3, 0.5, 1.0)
#: Sample decimation and sub-population counts of the continuation (the last is the reported model).
EVERY, COUNTS = 4, (8, 16, 32)
REDUCED = {"every": 8, "counts": (8,)}


def logs_for(stresses, every: int):
    return [read_flexinol_constant_stress(DATA / f"filtered_data_{s}MPa.txt").every(every) for s in stresses]


def start_values(logs) -> ParameterSet:
    return estimate_constant_stress(logs, load_parameters(BASE), low_temperature=REFERENCE_TEMPERATURE)


def _stage(logs, start: ParameterSet, count: int, names: list[str] = NAMES):
    result = fit(logs, "constant_stress", start.with_values(source="continuation", grain_count=count), names,
                 {n: BOUNDS[n] for n in names}, FitSettings(max_iter=400))
    print(f"  {', '.join(log.name for log in logs)}: {count} sub-populations, {result.iterations} evaluations, "
          f"{result.solve_time_s:.0f} s, cost {result.cost:.6g}", flush=True)
    return result


def fit_polycrystal(logs, counts):
    """The continuation over ``counts`` (the first stage from each of :data:`TAIL_STARTS`, the cheapest kept)."""
    start = start_values(logs).with_values(source="distribution start", activation_volume=ACTIVATION_VOLUME,
                                           **DISTRIBUTION_START)
    tries = []
    for tail in TAIL_STARTS:
        try:
            tries.append(_stage(logs, start.with_values(source="tail start", transformation_stress_tail=tail), counts[0]))
        except FitError as error:  # a start that does not converge within the budget is dropped, and said so
            print(f"  {', '.join(log.name for log in logs)}: tail start {tail} dropped: {error}", flush=True)
    if not tries:
        raise FitError(f"none of the tail starts {TAIL_STARTS} converged")
    result = min(tries, key=lambda r: r.cost)
    for count in counts[1:]:
        result = _stage(logs, result.parameters, count)
    return result


def free_volume(logs, result) -> dict:
    """The reported fit again with the activation volume free too, from the reported optimum: its value, standard
    error, its correlations with the other constants and the cost it saves (the case for holding it)."""
    names = NAMES + ["activation_volume"]
    free = _stage(logs, result.parameters, int(result.parameters["grain_count"]), names)
    row = free.correlation[names.index("activation_volume")]
    return {"value": free.values["activation_volume"], "stderr": free.stderr["activation_volume"],
            "correlation": {n: float(row[i]) for i, n in enumerate(names) if n != "activation_volume"},
            "cost": free.cost, "held_cost": result.cost,
            "verdict": free.verdict.to_dict() if free.verdict else None}


def rms(model_strain: np.ndarray, log) -> float:
    return float(np.sqrt(np.mean((model_strain - log["strain"]) ** 2)))


def summary(result, references: list | None = None) -> dict:
    """The fit's numbers; ``references``: (log, strain of the model's ODE by scipy's Radau at the fitted constants)."""
    return {"values": result.values, "stderr": result.stderr, "warnings": result.warnings,
            "verdict": result.verdict.to_dict() if result.verdict else None,
            "fit_rms": {k: v["strain"] for k, v in result.rms.items()},
            "reference_rms": {log.name: rms(strain, log) for log, strain in references or []},
            "evaluations": result.iterations, "solve_time_s": result.solve_time_s}


def reduced_run() -> dict:
    logs = logs_for(STRESSES, REDUCED["every"])
    result = fit_polycrystal(logs, REDUCED["counts"])
    return {"every": REDUCED["every"], "counts": list(REDUCED["counts"]), "values": result.values,
            "fit_rms": {k: v["strain"] for k, v in result.rms.items()}}


def plot(logs, single: dict, poly: dict, count: int, path: Path) -> None:
    """Measured strain against the single crystal's and the polycrystal's (their ODE strains, by log name)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sma_opt.plotting.save import save_figure

    fig, axes = plt.subplots(1, len(logs), figsize=(5 * len(logs), 4), sharey=True)
    for ax, log in zip(axes, logs):
        t_c = log["temperature_K"] - 273.15
        ax.plot(t_c, 100 * log["strain"], ".", ms=2, color="0.4", label="measured")
        ax.plot(t_c, 100 * single[log.name], "-", lw=1, label="single crystal")
        ax.plot(t_c, 100 * poly[log.name], "-", lw=1.2, label=f"polycrystal ({count} sub-populations)")
        ax.set(title=f"{log.metadata['stress_Pa'] / 1e6:.0f} MPa", xlabel="temperature (C)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("strain (%)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def held_out_fold(left: int) -> dict:
    """Fit the other two levels from their own estimate, predict ``left`` (one task of the campaign)."""
    partial = fit_polycrystal(logs_for([s for s in STRESSES if s != left], EVERY), COUNTS)
    test = logs_for([left], EVERY)[0]
    print(f"held out {left} MPa: done", flush=True)
    return {"fit": summary(partial),
            "held_out_fit_rms": predict(test, "constant_stress", partial.parameters)["rms"][test.name]["strain"],
            "held_out_reference_rms": rms(constant_stress_strain(test, partial.parameters), test)}


def full_fits() -> dict:
    """The reported fits on all three levels: the polycrystal, the single crystal, their ODE strains (one task)."""
    logs = logs_for(STRESSES, EVERY)
    poly = fit_polycrystal(logs, COUNTS)
    single = fit(logs, "constant_stress", start_values(logs), SINGLE_CRYSTAL, {n: BOUNDS[n] for n in SINGLE_CRYSTAL},
                 FitSettings(max_iter=400))
    volume = free_volume(logs, poly)
    poly_strain = {log.name: constant_stress_strain(log, poly.parameters) for log in logs}
    single_strain = {log.name: constant_stress_strain(log, single.parameters) for log in logs}
    print("all three levels: done", flush=True)
    return {"poly": poly.parameters.to_dict(), "single": single.parameters.to_dict(),
            "poly_summary": summary(poly, [(log, poly_strain[log.name]) for log in logs]),
            "single_summary": summary(single, [(log, single_strain[log.name]) for log in logs]),
            "poly_strain": poly_strain, "single_strain": single_strain, "free_volume": volume}


def fits(workers: int, store: str | None = None) -> tuple[dict, dict, dict]:
    """The five independent fits (all levels, the reduced pipeline, three leave-one-out folds) as ``call`` tasks of
    a campaign (:mod:`sma_opt.campaign`): ``workers`` local dask processes (0: here, one after another), ``store``
    a results folder (a rerun skips the finished fits). Returns ``(full, reduced, held_out by level)``."""
    from sma_opt.campaign import campaign_from_dict, run_campaign

    module = Path(__file__).stem
    calls = [("full", "full_fits", {}), ("reduced", "reduced_run", {})]
    calls += [(str(left), "held_out_fold", {"left": left}) for left in STRESSES]
    campaign = campaign_from_dict({"name": "flexinol-fit", "tasks": [
        {"type": "call", "function": f"{module}:{name}", "kwargs": kwargs} for _, name, kwargs in calls]})
    report = run_campaign(campaign, store, workers)
    if report.errors:
        raise FitError(report.summary())
    values = {label: report.results[task.key]["result"]["value"] for (label, _, _), task in zip(calls, campaign.tasks)}
    return values.pop("full"), values.pop("reduced"), values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reduced", action="store_true", help="run the reduced pipeline only and print its constants")
    parser.add_argument("--readme-only", action="store_true", help="rewrite README.md from the committed fit.json")
    parser.add_argument("--workers", type=int, default=2,
                        help="local dask worker processes for the five independent fits (default 2; 0: serially)")
    parser.add_argument("--store", default=None, help="results folder of the fits' campaign (a rerun skips the "
                        "finished fits; default: none kept)")
    args = parser.parse_args(argv)
    if args.reduced:
        print(reduced_run())
        return 0
    if args.readme_only:
        write_text_atomic(readme(json.loads((REPORT_DIR / "fit.json").read_text())), REPORT_DIR / "README.md")
        return 0
    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    full, reduced, held_out = fits(args.workers, args.store)
    poly, single = ParameterSet.from_dict(full["poly"]), ParameterSet.from_dict(full["single"])
    poly.save(REPORT_DIR / "flexinol_polycrystal.json")
    single.save(REPORT_DIR / "flexinol_single_crystal.json")
    numbers = {"data": "shared/data/flexinol_constant_stress", "every": EVERY, "counts": list(COUNTS),
               "reference_temperature_K": REFERENCE_TEMPERATURE, "polycrystal": full["poly_summary"],
               "single_crystal": full["single_summary"], "leave_one_out": held_out, "reduced": reduced,
               "activation_volume_held_m3": ACTIVATION_VOLUME, "free_volume": full["free_volume"]}
    write_json_atomic(numbers, REPORT_DIR / "fit.json")
    logs = logs_for(STRESSES, EVERY)
    strains = [{name: np.asarray(v) for name, v in full[key].items()} for key in ("single_strain", "poly_strain")]
    plot(logs, *strains, COUNTS[-1], REPORT_DIR / "fit.png")
    write_text_atomic(readme(numbers), REPORT_DIR / "README.md")
    print(readme(numbers))
    return 0


def readme(numbers: dict) -> str:
    """The report, every figure from ``numbers`` (the run's fit.json)."""
    poly, single = numbers["polycrystal"], numbers["single_crystal"]

    def rms_list(rms: dict) -> str:
        return ", ".join(f"{name.split('_')[-1]} {100 * value:.3f} %" for name, value in rms.items())

    rows = ["| constant | polycrystal | standard error | single crystal | unit |", "|---|---|---|---|---|"]
    held = {"activation_volume": numbers["activation_volume_held_m3"]}
    for name in SINGLE_CRYSTAL + DISTRIBUTION:
        spec = SPECS[name]
        scale = spec.display_scale
        single_value = f"{single['values'][name] * scale:.5g}" if name in single["values"] else "-"
        if name in poly["values"]:
            value, error = f"{poly['values'][name] * scale:.5g}", f"{poly['stderr'][name] * scale:.3g}"
        else:
            value, error = f"{held[name] * scale:.5g}", "held"
        rows.append(f"| {name} | {value} | {error} | {single_value} | {spec.display_unit} |")
    lines = ["# Flexinol constant-stress data: a polycrystalline wire fitted", "",
             f"Data: {numbers['data']} (50, 100, 150 MPa thermal cycles, one sample in {numbers['every']}). Model: "
             f"`constant_stress`, polycrystal of {numbers['counts'][-1]} sub-populations (continuation over "
             f"{', '.join(map(str, numbers['counts']))}), T_L = {numbers['reference_temperature_K']} K. Regenerate with "
             "`python problems/flexinol_fit.py`; every number below is read from fit.json of that run.", "",
             *rows, "",
             "RMS strain residual per test (the fit's own Radau discretisation / the model's ODE by scipy's Radau):", "",
             f"- polycrystal: {rms_list(poly['fit_rms'])} / {rms_list(poly['reference_rms'])}",
             f"- single crystal: {rms_list(single['fit_rms'])} / {rms_list(single['reference_rms'])}", "",
             "Leave one stress level out (fit the other two from their own estimate, predict this one):", ""]
    for left, info in numbers["leave_one_out"].items():
        lines.append(f"- {left} MPa held out: RMS {100 * info['held_out_fit_rms']:.3f} % (ODE: "
                     f"{100 * info['held_out_reference_rms']:.3f} %)")
    free = numbers["free_volume"]
    partner, corr = max(free["correlation"].items(), key=lambda item: abs(item[1]))
    lines += ["", "The polycrystal's activation volume is held, not fitted: the logs have no time axis, so the rate it "
              f"sets is not in the data. Freed from the reported optimum, the fit moves it to {free['value']:.3g} m^3 "
              f"(standard error {free['stderr']:.2g} m^3), correlated {corr:+.4f} with {partner}, and lowers the cost by "
              f"{100 * (1 - free['cost'] / free['held_cost']):.2f} % (verdict of that fit: "
              f"{(free['verdict'] or {}).get('grade', 'none')})."]
    for label, block in (("polycrystal", poly), ("single crystal", single)):
        verdict = block.get("verdict") or {}
        lines += ["", f"Verdict ({label} fit): {verdict.get('grade', 'none')}"]
        lines += [f"- {reason['message']}" for reason in verdict.get("reasons", [])]
    for label, block in (("polycrystal", poly), ("single crystal", single)):
        if block["warnings"]:
            lines += ["", f"Warnings ({label} fit):", ""] + [f"- {w}" for w in block["warnings"]]
    lines += ["", "The single crystal's fronts are sharp, so it can only widen them with a small activation volume; the "
              "polycrystal spreads the transformation stress over its sub-populations and follows the gradual tails. "
              "`flexinol_polycrystal.json` loads by path like a built-in set (`load_parameters(path)`).", "",
              "![measured, single crystal and polycrystal](fit.png)", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
