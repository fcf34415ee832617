"""The ``sma-opt`` command line: parses, calls the library, writes files; no logic."""

from __future__ import annotations

import json
import math
import sys

import click

from sma_opt.errors import SmaOptError

#: Exit code of ``sma-opt fit --strict`` when the fit's verdict is poor (2 is bad input or a failed fit).
EXIT_POOR_FIT = 3


def _finite(ctx: click.Context, param: click.Parameter, value: float) -> float:
    """A number option: NaN is refused (click's FloatRange lets it through, as every comparison with NaN is false)."""
    if not math.isfinite(value):
        raise click.BadParameter(f"{value} is not a number", ctx=ctx, param=param)
    return value


def _not_empty(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """An output file or folder option: an empty or blank name is refused (it would mean the current folder)."""
    if value is not None and not value.strip():
        raise click.BadParameter(f"empty name {value!r}; give a file or folder to write", ctx=ctx, param=param)
    return value


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="sma-opt")
def main() -> None:
    """sma-opt: design, identify and control shape memory alloy wire actuators."""


@main.group()
def params() -> None:
    """Built-in parameter sets (values in SI, with units and sources)."""


@params.command("list")
def params_list() -> None:
    """List the built-in parameter sets."""
    from sma_opt.parameters import available_sets, load_parameters

    for name in available_sets():
        pset = load_parameters(name)
        click.echo(f"{name:28s} {pset.source}")


@params.command("show")
@click.argument("name")
@click.option("--json", "as_json", is_flag=True, help="Print the set as JSON (name, source, parameters).")
def params_show(name: str, as_json: bool) -> None:
    """Show the parameter set NAME (a built-in name or a .json file)."""
    from sma_opt.parameters import SPECS, load_parameters

    pset = _input_or_exit(load_parameters, name)
    if as_json:
        click.echo(json.dumps(pset.to_dict(), indent=2))
        return
    click.echo(f"{pset.name}: {pset.source}")
    if pset.description:
        click.echo(pset.description)
    click.echo("")
    rows = []
    for key, entry in pset.entries.items():
        spec = SPECS[key]
        shown = f"{entry.value * spec.display_scale:.6g} {spec.display_unit}"
        rows.append((key, spec.symbol, f"{entry.value:.6g} {entry.unit}", shown, entry.source + (" [corrected]" if entry.note else "")))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for row in rows:
        click.echo("  ".join(cell.ljust(width) for cell, width in zip(row, widths)) + "  " + row[4])


@params.command("template")
@click.argument("system")
@click.option("--out", "out_path", type=click.Path(dir_okay=False), default=None,
              help="Write the template here (.json); default: print it.")
def params_template(system: str, out_path: str | None) -> None:
    """A parameter set with every key SYSTEM (single_spring, opposing, nozzle) needs, to fill with your own values."""
    from sma_opt.paths import check_outputs
    from sma_opt.systems.templates import template

    _input_or_exit(check_outputs, [], {"--out": out_path})
    pset = _input_or_exit(template, system)
    if out_path is None:
        click.echo(json.dumps(pset.to_dict(), indent=2))
        return
    _input_or_exit(pset.save, out_path)
    click.echo(f"wrote {out_path} ({len(pset)} keys for the {system} system; replace every value, SI units)")


@params.command("check")
@click.argument("name")
@click.option("--system", required=True, help="The system the set is for: single_wire, single_spring, opposing, nozzle, "
              "clamped_wire.")
def params_check(name: str, system: str) -> None:
    """Check the parameter set NAME (a .json file or built-in name) for SYSTEM: units, ranges, no key missing."""
    from sma_opt.parameters import load_parameters
    from sma_opt.systems.templates import check_for_system

    pset = _input_or_exit(load_parameters, name)
    _input_or_exit(check_for_system, pset, system, name)
    click.echo(f"{name}: {len(pset)} keys in range, every key the {system} system needs present")


@main.command("simulate")
@click.argument("system")
@click.option("--params", "params_name", required=True, help="Built-in parameter set name or a set file (.json).")
@click.option("--protocol", "protocol_name", required=True,
              help="Protocol preset or a protocol file (.json). Presets (simulated time, rough run time at 100 Hz on the "
              "first system, measured; systems): single_spring_triangle (132 s simulated, ~4 s to run; single_spring); "
              "opposing_alternating (137 s simulated, ~2 s to run; opposing), opposing_constant_power (92 s simulated, "
              "~1 s to run; opposing); tensile_test (77 s simulated, ~1 s to run; single_wire, clamped_wire); "
              "nozzle_single_actuator (82 s simulated, ~2 s to run; nozzle), nozzle_mercedes (152 s simulated, ~4 s "
              "to run; nozzle).")
@click.option("--out", "out_path", required=True, callback=_not_empty, type=click.Path(dir_okay=False), help="CSV file to write (log format).")
@click.option("--rate", "sample_rate_hz", type=click.FloatRange(min=0.001, max=1e5), default=100.0, show_default=True,
              callback=_finite,
              help="Output samples per second.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None, is_flag=False, flag_value="",
              help="Also save a figure (PNG); default name: the CSV's with .png.")
@click.option("--smooth/--exact", default=False, show_default=True, help="Smoothed (rate ceiling) or exact transition rates.")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Also write the run from the lock on (single_wire: from the held stress) as a log for fit/predict, "
              "with its sidecar (.json beside it: system, wire geometry, stress and state at the lock).")
def simulate_command(system: str, params_name: str, protocol_name: str, out_path: str, sample_rate_hz: float,
                     plot_path: str | None, smooth: bool, log_path: str | None) -> None:
    """Run a protocol on SYSTEM (single_wire, single_spring, opposing, nozzle, clamped_wire) and write a CSV."""
    import warnings
    from pathlib import Path

    from sma_opt.model.rates import RateSmoothing
    from sma_opt.parameters import load_parameters
    from sma_opt.paths import check_outputs
    from sma_opt.protocols import Protocol, preset
    from sma_opt.simulate import SimulationSettings, WireTemperatureWarning, check_run, simulate
    from sma_opt.systems import system_class

    protocol_is_file = protocol_name.endswith(".json") or Path(protocol_name).exists()
    plot_target = None if plot_path is None else (plot_path or str(Path(out_path).with_suffix(".png")))
    sidecar = None if log_path is None else str(Path(log_path).with_suffix(".json"))
    _input_or_exit(check_outputs, [params_name, protocol_name if protocol_is_file else None],
                   {"--out": out_path, "--plot": plot_target, "--log": log_path, "--log's sidecar": sidecar})
    cls = _input_or_exit(system_class, system)
    params = _input_or_exit(load_parameters, params_name)
    if protocol_is_file:
        protocol = _input_or_exit(Protocol.from_file, protocol_name)
    else:
        protocol = _input_or_exit(preset, protocol_name, params, system=system)
    settings = _input_or_exit(SimulationSettings, sample_rate_hz=sample_rate_hz)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", WireTemperatureWarning)
        _input_or_exit(check_run, cls, params, protocol, settings)  # keys, wires, size, powers: before printing or running
    if log_path is not None:
        from sma_opt.identify.run_log import lock_segment

        _input_or_exit(lock_segment, protocol, system)  # a run that cannot be fitted is refused before it runs
    click.echo(str(protocol))
    for warning in caught:
        click.echo(f"warning: {warning.message}", err=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WireTemperatureWarning)  # printed above
        result = _or_exit(simulate, cls, params, protocol, settings=settings,
                          smoothing=RateSmoothing() if smooth else None, progress=True)
    _input_or_exit(result.to_csv, out_path)
    totals = result.solver_totals
    click.echo(f"wrote {out_path} ({len(result.time)} samples, {result.time[-1]:g} s; CVODES: {totals['steps']} steps, "
               f"{totals['rhs_evaluations']} rhs and {totals['jacobian_evaluations']} Jacobian evaluations)")
    if log_path is not None:
        from sma_opt.identify.logs import write_log
        from sma_opt.identify.run_log import locked_log

        log = _input_or_exit(locked_log, result, params, log_path)
        _input_or_exit(write_log, log, log_path)
        click.echo(f"wrote {log_path} ({log.time.size} samples from the lock at {log.metadata['stress_Pa'] / 1e6:.6g} MPa) "
                   f"and its sidecar {sidecar}: fit or predict it with --system {log.metadata['system']}")
    if plot_path is not None:
        from sma_opt.plotting import plot_simulation

        _input_or_exit(plot_simulation, result, path=plot_target)
        click.echo(f"wrote {plot_target}")


@main.command("design")
@click.argument("problem", type=click.Choice(["bat", "nozzle"]))
@click.option("--json", "json_path", callback=_not_empty, type=click.Path(dir_okay=False), help="Also write the result JSON here.")
@click.option("--report-dir", callback=_not_empty, type=click.Path(file_okay=False), default="reports/design", show_default=True,
              help="Folder for the report (markdown, JSON, figures).")
@click.option("--starts", type=click.IntRange(1, 1000), default=16, show_default=True, help="Ipopt multi-starts.")
def design(problem: str, json_path: str | None, report_dir: str, starts: int) -> None:
    """Solve a joint design problem with Ipopt and write its report."""
    from sma_opt.atomic import write_json_atomic
    from sma_opt.design.report import bat_report, nozzle_report, table3_reproduction, variable_table
    from sma_opt.paths import check_folder, check_outputs, file_states

    _input_or_exit(check_outputs, [], {"--json": json_path})
    _input_or_exit(check_folder, "--report-dir", report_dir)
    before = file_states(report_dir)
    if problem == "bat":
        from sma_opt.design.bat import solve_bat

        result = _or_exit(solve_bat, starts=starts, progress=True).to_dict()
        reproduction = _or_exit(table3_reproduction, starts=starts, progress=True)
        report = bat_report(result, report_dir, reproduction)
        click.echo(f"Table 3 reproduced (joint stress limit only): theta = {reproduction['theta_deg']:.3f} deg, "
                   f"c = {reproduction['c']:.3f} mm, L0A = {reproduction['L0A']:.1f} mm, R = {reproduction['R_mm']:.3f} mm")
    else:
        from sma_opt.design.nozzle import solve_nozzle

        result = _or_exit(solve_nozzle, starts=starts, progress=True)
        report = nozzle_report(result, report_dir)
    click.echo(f"{problem}: theta = {result['theta_deg']:.2f} deg, R = {result['R_mm']:.3f} mm, status {result['status']}")
    click.echo("\n".join(variable_table(result["variables"])))
    _name_written(report_dir, before, report)
    if json_path:
        _input_or_exit(write_json_atomic, result, json_path)
        click.echo(f"wrote {json_path}")


def _read_logs(paths: tuple[str, ...], every: int):
    from sma_opt.identify.logs import read_flexinol_constant_stress, read_log

    logs = []
    for path in paths:
        reader = read_flexinol_constant_stress if path.endswith(".txt") else read_log
        log = _input_or_exit(reader, path)
        logs.append(_input_or_exit(log.every, every) if every > 1 else log)
    return logs


@main.command("fit")
@click.argument("logs", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--system", required=True, help="Fit model: constant_stress, single_spring or opposing.")
@click.option("--params", "params_name", required=True, help="Start parameter set (built-in name or .json).")
@click.option("--fit", "fit_names", required=True, help="Comma-separated constants to fit, e.g. hysteresis_width,transformation_strain.")
@click.option("--bounds", "bounds_text", default="", help="name=lo:hi,... in SI (default: start/4 to start*4).")
@click.option("--out", "out_path", required=True, callback=_not_empty, type=click.Path(dir_okay=False), help="Fitted parameter set (.json).")
@click.option("--report", "report_dir", callback=_not_empty, type=click.Path(file_okay=False), help="Folder for the fit report and figures.")
@click.option("--json", "json_path", callback=_not_empty, type=click.Path(dir_okay=False), help="JSON summary: parameters (value, stderr), rms.")
@click.option("--every", type=click.IntRange(1, 1000), default=1, show_default=True, help="Use every N-th sample of each log.")
@click.option("--broadening", default="", help="Continuation factors on the front width, e.g. 16,4 (default none).")
@click.option("--estimate-start", is_flag=True, help="constant_stress: start the transformation line, slope, width and "
              "eps_T from the logs' mid-stroke temperatures (needs two or more stress levels).")
@click.option("--method", type=click.Choice(["auto", "collocation", "shooting", "grains"]), default="auto", show_default=True,
              help="auto: grains for a polycrystal under constant stress, else collocation. collocation: Ipopt on "
              "states and constants (robust). shooting: compiled Radau steps with exact sensitivities and scipy least "
              "squares (much faster for a few constants). grains: each sub-population of a polycrystal stepped on its own.")
@click.option("--strict", is_flag=True, help=f"Exit with code {EXIT_POOR_FIT} when the fit's verdict is poor (the files "
              "are written first).")
@click.option("--hold-initial-state", is_flag=True, help="Hold each log's initial state instead of fitting it: the "
              "sidecar's initial_state where given (known exactly for simulate --log), else the model's guess.")
def fit_command(logs, system, params_name, fit_names, bounds_text, out_path, report_dir, json_path, every, broadening,
                estimate_start, method, strict, hold_initial_state) -> None:
    """Fit model constants to logged tests (.csv in the log format, or the Flexinol .txt files).

    Prints the fitted values, the RMS residuals and the fit's verdict (good, questionable or poor,
    with the reasons; see sma_opt.identify.verdict). Exit codes: 0 done, 2 bad input or a failed
    fit, 3 (with --strict) a poor fit.
    """
    import warnings

    from sma_opt.atomic import write_json_atomic
    from sma_opt.identify.fit import FitSettings, fit
    from sma_opt.identify.initial import EstimateWarning
    from sma_opt.parameters import load_parameters
    from sma_opt.paths import check_folder, check_outputs, log_inputs

    _input_or_exit(check_outputs, [*log_inputs(logs), params_name], {"--out": out_path, "--json": json_path})
    if report_dir:
        _input_or_exit(check_folder, "--report", report_dir)
    start = _input_or_exit(load_parameters, params_name)
    names = [n.strip() for n in fit_names.split(",") if n.strip()]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise click.BadParameter(f"{', '.join(repeated)} named more than once; name each constant once", param_hint="--fit")
    bounds = {}
    for item in filter(None, (b.strip() for b in bounds_text.split(","))):
        try:
            name, span = item.split("=")
            lo, hi = (float(v) for v in span.split(":"))
        except ValueError:
            raise click.BadParameter(f"'{item}' is not name=lo:hi", param_hint="--bounds") from None
        if name.strip() not in names:
            raise click.BadParameter(f"'{name.strip()}' is not fitted (--fit names {', '.join(names)}); bounds apply "
                                     "to fitted constants only", param_hint="--bounds")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise click.BadParameter(f"'{item}': need finite lo < hi (SI)", param_hint="--bounds")
        bounds[name.strip()] = (lo, hi)
    try:
        factors = tuple(float(f) for f in broadening.split(",") if f.strip())
    except ValueError:
        raise click.BadParameter(f"'{broadening}' is not a comma-separated list of numbers", param_hint="--broadening") from None
    if not all(math.isfinite(f) and f > 0.0 for f in factors):
        raise click.BadParameter(f"factors must be finite and > 0, got {broadening}", param_hint="--broadening")
    settings = FitSettings(progress=True, broadening=factors, estimate_start=estimate_start, method=method,
                           fit_initial_state=not hold_initial_state)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EstimateWarning)  # printed below with the fit's warnings
        result = _or_exit(fit, _read_logs(logs, every), system, start, names, bounds, settings)
    _input_or_exit(result.parameters.save, out_path)
    for name in names:
        click.echo(f"  {name:28s} {result.values[name]:.6g} +/- {result.stderr[name]:.3g}")
    for name, channels in result.rms.items():
        click.echo(f"  rms {name}: " + ", ".join(f"{c} {v:.4g}" for c, v in channels.items()))
    for warning in result.warnings:
        click.echo(f"  warning: {warning}")
    click.echo(f"solver: {result.status} after {result.iterations} iterations")
    click.echo(f"verdict: {result.verdict.describe()}")
    click.echo(f"wrote {out_path}")
    if json_path:
        _input_or_exit(write_json_atomic, result.summary(), json_path)
        click.echo(f"wrote {json_path}")
    if report_dir:
        from sma_opt.identify.report import fit_report
        from sma_opt.paths import file_states

        before = file_states(report_dir)
        _name_written(report_dir, before, fit_report(result, report_dir))
    if strict and result.verdict.grade == "poor":
        sys.exit(EXIT_POOR_FIT)


@main.command("predict")
@click.argument("log", type=click.Path(exists=True, dir_okay=False))
@click.option("--system", required=True, help="Model: constant_stress, single_spring or opposing.")
@click.option("--params", "params_name", required=True, help="Parameter set (built-in name or .json).")
@click.option("--json", "json_path", callback=_not_empty, type=click.Path(dir_okay=False), help="JSON with rms per channel.")
@click.option("--plot", "plot_path", callback=_not_empty, type=click.Path(dir_okay=False), help="Figure of measured against predicted.")
@click.option("--every", type=click.IntRange(1, 1000), default=1, show_default=True, help="Use every N-th sample.")
def predict_command(log, system, params_name, json_path, plot_path, every) -> None:
    """Run a parameter set on a log's inputs and report the residuals per channel."""
    from sma_opt.atomic import write_json_atomic
    from sma_opt.identify.fit import FitSettings, predict
    from sma_opt.parameters import load_parameters
    from sma_opt.paths import check_outputs, log_inputs

    _input_or_exit(check_outputs, [*log_inputs([log]), params_name], {"--json": json_path, "--plot": plot_path})
    params = _input_or_exit(load_parameters, params_name)
    (test,) = _read_logs((log,), every)
    result = _or_exit(predict, test, system, params, FitSettings(progress=True))
    for name, channels in result["rms"].items():
        click.echo(f"rms {name}: " + ", ".join(f"{c} {v:.4g}" for c, v in channels.items()))
    if json_path:
        _input_or_exit(write_json_atomic, {"rms": result["rms"], "parameters": params.name, "log": log}, json_path)
        click.echo(f"wrote {json_path}")
    if plot_path:
        from sma_opt.identify.report import plot_signals

        _input_or_exit(plot_signals, {test.name: result["signals"]}, plot_path, "predicted")
        click.echo(f"wrote {plot_path}")


@main.command("bench")
@click.argument("name")
@click.option("--json", "json_path", callback=_not_empty, type=click.Path(dir_okay=False), help="Also write the results as JSON to this file.")
@click.option("--repeats", type=click.IntRange(1, 1000), default=7, show_default=True, help="Timing repeats (the median is reported; campaign: serial/distributed pairs, at most 3).")
@click.option("--scenario", default=None, help="closed-loop only: single_spring, opposing, nozzle or sensor (default all).")
@click.option("--quick", is_flag=True, help="mpc only: the smoke-test size (minutes, not the tables).")
@click.option("--workers", type=click.IntRange(1, 1024), default=None,
              help="mpc only: the test wires' closed-loop runs as campaign tasks on a local dask cluster of N worker "
              "processes (default: all in this process).")
@click.option("--scheduler", default=None, help="mpc only: the same on a running dask cluster (tcp://HOST:8786).")
def bench(name: str, json_path: str | None, repeats: int, scenario: str | None, quick: bool, workers: int | None,
          scheduler: str | None) -> None:
    """Run the benchmark NAME (ours and its baseline, same run) and print a table.

    NAME, with its rough wall time at the defaults on a 2-core machine (measured 2026-12-16, or from the
    runtime fields of reports/bench/NAME.json): model (~15 s: wire right-hand side and Jacobian vs numpy),
    simulate (~45 s: 100 s of the opposing pair vs scipy solve_ivp), design (~15 s: the bat problem, Ipopt
    vs SLSQP), fit (~15 min, 21 min measured under load: single SMA-spring and Flexinol polycrystal fits vs scipy least squares), thermal
    (~1 min: clamped 1-D wire vs the lumped wire), closed-loop (~8 min: Tables 11-12 on the simulated rigs;
    --scenario: single_spring 25 s, opposing 2 min, nozzle 4 min, sensor 1.5 min), mpc (~3.5 h, an estimate from mpc.json's runtimes: Monte-Carlo closed-loop tables; --quick for the
    smoke-test size, ~2 min), campaign (~13 min from campaign.json's wall times: 40 closed-loop runs, serial
    vs 2 dask workers, up to 3 pairs by --repeats, the medians reported), observer (~1 min: the resistance
    observer's update per sample, its first-order Newton guess vs none). Results: reports/bench/NAME.json; every
    file written is named.
    """
    from sma_opt.bench import BENCH_REPORTS, BENCHMARKS, run_benchmark
    from sma_opt.paths import check_outputs, file_states

    _input_or_exit(check_outputs, [], {"--json": json_path})
    if name not in BENCHMARKS:
        raise click.BadParameter(f"unknown benchmark '{name}'; available: {', '.join(sorted(BENCHMARKS))}", param_hint="NAME")
    options = {}
    if scenario is not None:
        if name != "closed-loop":
            raise click.BadParameter("--scenario applies to the closed-loop benchmark only", param_hint="--scenario")
        options["scenario"] = scenario
    if quick:
        if name != "mpc":
            raise click.BadParameter("--quick applies to the mpc benchmark only", param_hint="--quick")
        options["quick"] = True
    if workers is not None or scheduler is not None:
        if name != "mpc":
            raise click.BadParameter("--workers and --scheduler apply to the mpc benchmark only", param_hint="--workers")
        if workers is not None and scheduler is not None:
            raise click.BadParameter("give --workers (a local cluster) or --scheduler (a running one), not both",
                                     param_hint="--workers")
        options.update(workers=workers or 0, scheduler=scheduler)
    before = file_states(BENCH_REPORTS)
    result = _or_exit(run_benchmark, name, repeats=repeats, json_path=json_path, **options)
    click.echo(result.table())
    if json_path:
        click.echo(f"wrote {json_path}")
    _name_written(BENCH_REPORTS, before, named=json_path)


#: Exit code of ``sma-opt campaign`` when a task failed (the others finished and are in the store).
EXIT_TASK_FAILED = 1


@main.command("campaign")
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.option("--workers", type=click.IntRange(0, 1024), default=None,
              help="Worker processes of an in-process dask LocalCluster; 0: serially in this process "
              "[default: the number of CPUs].")
@click.option("--scheduler", default=None, help="Address of a running dask scheduler (tcp://HOST:8786) instead.")
@click.option("--store", "store_dir", type=click.Path(file_okay=False), default=None,
              help="Results folder (one JSON per finished task; rerunning skips them) [default: RUN.results beside "
              "the campaign file].")
@click.option("--progress/--no-progress", default=True, show_default=True, help="Progress bar over the tasks.")
def campaign_command(run_file: str, workers: int | None, scheduler: str | None, store_dir: str | None,
                     progress: bool) -> None:
    """Run the campaign RUN_FILE (docs/campaign.md): its unfinished tasks, each result stored as it completes.

    Exit codes: 0 every task finished, 1 some task failed (each named with its key and error; the
    others are stored), 2 a bad campaign file (nothing runs).
    """
    import os
    from pathlib import Path

    from sma_opt.campaign import load_campaign, run_campaign

    if workers is not None and scheduler is not None:
        raise click.BadParameter("give --workers (a local cluster) or --scheduler (a running one), not both",
                                 param_hint="--workers")
    campaign = _or_exit(load_campaign, run_file)
    store = store_dir or str(Path(run_file).with_suffix(".results"))
    if scheduler is None and workers is None:
        workers = os.cpu_count() or 1
    report = _or_exit(run_campaign, campaign, store, workers or 0, scheduler, progress)
    click.echo(report.summary())
    click.echo(f"results: {Path(store) / 'results'}")
    if report.errors:
        sys.exit(EXIT_TASK_FAILED)


def _name_written(folder: str, before: dict, report=None, named: str | None = None) -> None:
    """Print ``wrote PATH`` for every file written under ``folder`` since ``before`` (sma_opt.paths.file_states) but
    ``named`` (printed already), then ``report: PATH`` for the report's main file if given."""
    from pathlib import Path

    from sma_opt.paths import written_since

    for path in written_since(folder, before):
        if named is None or path.resolve() != Path(named).resolve():
            click.echo(f"wrote {path}")
    if report is not None:
        click.echo(f"report: {report}")


def _or_exit(function, *args, **kwargs):
    """Call ``function``; turn sma-opt errors into a one-line message and exit code 2."""
    try:
        return function(*args, **kwargs)
    except (SmaOptError, ValueError) as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)


#: What reading, checking or writing the user's files and values can raise on bad input. Caught only
#: around those calls (:func:`_input_or_exit`), so that a genuine bug inside a run still shows its traceback.
INPUT_ERRORS = (SmaOptError, ValueError, TypeError, OSError, OverflowError, RecursionError)


def _input_or_exit(function, *args, **kwargs):
    """Call an input-boundary ``function`` (load, check, write); its input errors become a one-line message, exit 2."""
    try:
        return function(*args, **kwargs)
    except INPUT_ERRORS as exc:
        message = str(exc) or type(exc).__name__
        if isinstance(exc, RecursionError):
            message = f"input nested too deeply to read ({message})"
        elif isinstance(exc, OSError) and exc.filename is not None and str(exc.filename) not in message:
            message = f"{exc.filename}: {message}"
        click.echo(f"error: {message}", err=True)
        sys.exit(2)


if __name__ == "__main__":  # pragma: no cover
    main()
