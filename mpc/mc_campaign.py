"""The Monte-Carlo benchmark's test wires as campaign tasks (``sma-opt bench mpc --workers N | --scheduler ADDR``).

:func:`mpc.bench_mpc.closed_loop_rows` tunes the PI/PID on the training wires in its own process, as
always; with a campaign it then hands the test wires to :func:`runs_of_test_wires`: one ``mc_wire`` task
(:class:`sma_opt.campaign.tasks.MonteCarloWireTask`) per drawn wire, which calibrates the wire
(:func:`mpc.montecarlo.prepare_rig`) and runs, on that one rig and in the serial benchmark's order,
every (set point, configuration) of the plan (:func:`wire_runs`). The serial benchmark runs a rig's
set points one after another on the same plant (its sensor's noise stream goes on from run to run),
so a task keeps the whole sequence of one wire: its results are the serial ones exactly, whichever
worker runs it. The rows are then the serial rows' summaries (:func:`mpc.montecarlo.summarise`) of
the stored runs (:class:`StoredRun`).

A wire whose calibration finds no stroke is rejected (as serially) and the next drawn; the converged
NMPC runs on the first ``converged_wires`` accepted wires only, so a wire's runs depend on how many
wires before it were rejected: :func:`runs_of_test_wires` runs rounds, each task given the position it would
have if every wire not yet calibrated were accepted, until the first ``n`` accepted wires have
results at their true positions (one round when no wire is rejected early).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sma_opt.campaign.tasks import CLOSED_LOOP_TIMING_METRICS as TIMING_METRICS  # kept under a result's timing


@dataclass(frozen=True)
class StoredRun:
    """A closed-loop run as a task stored it: what :func:`mpc.montecarlo.summarise` reads of a result."""

    metrics_: dict[str, float]
    compute_s: np.ndarray
    period_s: float

    def metrics(self) -> dict[str, float]:
        return self.metrics_


def wire_runs(plan: dict[str, Any], runs: list[tuple[str, str, str]], rig: Any,
              task: Any) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run ``runs`` (set point, estimator, controller), in order, on ``rig``: ``(records, timings)``, one each per run.

    ``plan``: ``duration_s``, ``calibration_cycles``, ``compute_delay``, ``gains`` (estimator -> [kp, ki, kd]),
    ``converged_compile`` and optionally ``nmpc_settings`` (estimator -> the RTI's settings changes); the NMPCs are built once per process (:func:`nmpc`) and attached (restarted) at every
    run, as the serial benchmark shares one per system. A record holds what does not depend on timing (the run's
    metrics but :data:`TIMING_METRICS`, its control period, an NMPC's failures and whether it is compiled); its
    timing the run's wall time, the time per sample (``compute_s``) and the timing metrics.
    """
    from mpc import montecarlo as mc

    records, timings = [], []
    for scenario, estimator, controller in runs:
        control = mc.controller_for(rig, task, estimator, controller, plan["gains"],
                                    lambda kind, changes=None: nmpc(task, kind, plan["calibration_cycles"],
                                                                    plan["converged_compile"], changes),
                                    plan.get("nmpc_settings"))
        failures = 0 if controller == "pid" else control.failures
        begin = time.perf_counter()
        result = mc.run_one(rig, task, estimator, control, scenario, plan["duration_s"], plan["compute_delay"],
                            whole_period=True)
        wall = time.perf_counter() - begin
        metrics = result.metrics()
        record = {"scenario": scenario, "estimator": estimator, "controller": controller,
                  "metrics": {k: v for k, v in metrics.items() if k not in TIMING_METRICS},
                  "period_s": result.period_s}
        if controller != "pid":
            record["failures"] = int(control.failures - failures)
            record["compiled"] = bool(getattr(control, "compiled", False))
        records.append(record)
        timings.append({"wall_s": wall, "compute_s": result.compute_s,
                        **{k: metrics[k] for k in TIMING_METRICS if k in metrics}})
    return records, timings


def nmpc(task: Any, controller: str, cycles: int, compile_nlp: bool, changes: dict | None = None) -> Any:
    """The system's RTI or converged NMPC as the serial benchmark builds it, once per process and settings
    (``changes``: the RTI's, :func:`mpc.montecarlo.nmpc_settings`)."""
    from mpc import montecarlo as mc
    from sma_opt.campaign.cache import worker_cached

    key = (task.system, cycles, controller, compile_nlp) + ((mc.settings_key(changes),) if changes else ())
    return worker_cached("bench_nmpc", key,
                         lambda: mc.model_controllers(task, (controller,), compile_nlp, changes)[controller])


def run_order(system: str, scenarios, converged_scenarios, with_converged: bool,
              self_calibrate: bool = True, only=None) -> list[tuple[str, str, str]]:
    """The (set point, estimator, controller) a test wire of ``system`` runs, in the serial benchmark's order: every
    configuration that runs on the system (:func:`mpc.montecarlo.skip_reason`; ``only``: of those (estimator,
    controller) pairs) but the converged NMPC per set point, then the converged NMPC's set points
    (``with_converged``: this wire is one of the converged NMPC's)."""
    from mpc import montecarlo as mc

    configs = [(e, c) for e, c in mc.CONFIGS if mc.skip_reason(system, e, self_calibrate) is None
               and (only is None or (e, c) in {tuple(o) for o in only})]
    first = [(s, e, c) for s in scenarios for e, c in configs if c != "converged"]
    second = [(s, e, c) for s in scenarios for e, c in configs if c == "converged" and s in converged_scenarios]
    return first + (second if with_converged else [])


def runs_of_test_wires(system: str, settings: dict[str, Any], workers: int = 0,
              scheduler: str | None = None, store: str | None = None, progress: bool = True,
              say=None) -> tuple[dict[tuple[str, str, str], list[dict[str, Any]]], list[dict[str, Any]]]:
    """The test wires' runs of ``system`` as a campaign: ``({(set point, estimator, controller): [run records of
    the accepted wires, in order]}, rejected wires)``.

    ``settings``: the ``mc_wire`` task's fields but ``wire`` and ``runs`` (system, seed, polycrystal, calibration
    cycles, duration, compute delay, gains, converged compile, optionally self_calibrate and nmpc_settings) plus ``scenarios``, ``converged_scenarios``,
    ``converged_wires`` (None: all), ``wires`` (how many test wires), ``draws`` (at most this many drawn) and
    optionally ``configs`` (the (estimator, controller) pairs to run; default all).
    """
    from sma_opt.campaign import campaign_from_dict, run_campaign

    n, draws, converged_wires = settings["wires"], settings["draws"], settings["converged_wires"]
    fields = {k: settings[k] for k in ("system", "seed", "polycrystal", "calibration_cycles", "duration_s",
                                       "compute_delay", "gains", "converged_compile")}
    self_calibrate = settings.get("self_calibrate", True)
    if not self_calibrate:  # the task's field is left out at its default (the keys of earlier stores stay)
        fields["self_calibrate"] = False
    if settings.get("nmpc_settings"):  # likewise
        fields["nmpc_settings"] = settings["nmpc_settings"]
    if settings.get("set_points", "nominal") != "nominal":  # likewise
        fields["set_points"] = settings["set_points"]
    records: dict[int, dict[str, Any]] = {}  # draw index -> the result of its task at the position it has now
    status: dict[int, str] = {}  # draw index -> "accepted" / the rejection's reason, once calibrated
    while True:
        wanted, position = [], 0
        for index in range(draws):
            if position == n:
                break
            if status.get(index, "accepted") != "accepted":
                continue
            runs = run_order(system, settings["scenarios"], settings["converged_scenarios"],
                             not converged_wires or position < converged_wires, self_calibrate, settings.get("configs"))
            wanted.append((index, runs))
            position += 1
        missing = [(i, r) for i, r in wanted if i not in records or records[i]["runs_asked"] != r]
        if not missing:
            break
        tasks = [{"type": "mc_wire", **fields, "wire": i, "runs": [list(r) for r in runs]} for i, runs in missing]
        campaign = campaign_from_dict({"name": f"bench-mpc-{system}", "tasks": tasks})
        if say is not None:
            say(f"{system}: {len(tasks)} test wires as campaign tasks ({scheduler or f'{workers} workers'})")
        report = run_campaign(campaign, store, workers, scheduler, progress)
        if report.errors:
            raise RuntimeError(report.summary())
        for task, (index, runs) in zip(campaign.tasks, missing):
            result = report.results[task.key]["result"]
            status[index] = "accepted" if result["rejected"] is None else result["rejected"]
            runs_done = [{**run, "timing": timing} for run, timing in zip(result["runs"], result["timing"]["runs"])]
            records[index] = {"runs": runs_done, "runs_asked": runs}
    accepted = [i for i, _ in wanted]
    if len(accepted) < n:
        raise RuntimeError(f"{system}: only {len(accepted)} of {draws} wires of seed {settings['seed']} calibrated "
                           f"({n} needed)")
    by_run: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for index in accepted:
        for run in records[index]["runs"]:
            by_run.setdefault((run["scenario"], run["estimator"], run["controller"]), []).append(run)
    last = accepted[-1]
    rejected = [{"seed": settings["seed"], "index": i, "why": status[i]} for i in sorted(status)
                if status[i] != "accepted" and i < last]
    return by_run, rejected


def stored_runs(runs: list[dict[str, Any]]) -> list[StoredRun]:
    """The run records of one row as :class:`StoredRun` (for :func:`mpc.montecarlo.summarise`)."""
    return [StoredRun({**r["metrics"], **{k: v for k, v in r["timing"].items() if k in TIMING_METRICS}},
                      np.asarray(r["timing"]["compute_s"], dtype=float), float(r["period_s"])) for r in runs]
