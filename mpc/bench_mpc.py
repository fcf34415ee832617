"""``sma-opt bench mpc [--quick]``: Monte-Carlo closed-loop tables on a wire population, and the peers.

Closed loop (:mod:`mpc.montecarlo`): per system (single SMA-spring, opposing pair pre-strained,
nozzle), test wires drawn from :mod:`mpc.population` (seed :data:`TEST_SEED`, none used for tuning),
each calibrated by the dissertation's procedure with the observer (nominal constants, started at
the nominal lock) running along; per set point (0.2 / 1 / 2 Hz sinusoids and steps; the nozzle's
Mercedes star and circle) four configurations: the PI/PID on the wire's linear mapping and on the
observer, gains searched (:mod:`mpc.tuning`) on training wires (seed :data:`TRAIN_SEED`) for each
estimator, within the NMPC's power limits; the real-time-iteration NMPC and the converged NMPC
(:mod:`mpc.converged`) on the observer. Each row: median and 90th percentile over the wires of the
true tracking error (set point - plant) and the measurement error (plant - estimate), mm RMS over
the last three quarters, and the estimator plus controller time per sample (median, p99, max; the
share of samples over the 2.5 ms period), which also delays the powers in the plant.

Peers (:mod:`mpc.peers`): state feedback on the nominal rigs, our RTI and converged NMPC, CasADi's
sqpmethod with one iteration, do-mpc as configured and at its best settings; time per sample and
the closed-loop cost and true error of the whole run.

``--quick``: single SMA-spring and opposing pair, the 1.0 Hz set point, 2 test wires and 1
training wire, 2 calibration cycles, 1 s runs, a 4-point gain grid without refinement; the
converged NMPC on the single SMA-spring only, in CasADi's virtual machine (nothing to compile: a
cold cache costs no more than a warm one); peers on the single SMA-spring, 100 samples, their NLPs
not compiled. Its numbers show the machinery works; they are not the tables.

The full run (:data:`FULL`) is :data:`SPECIFIED` (the issue's benchmark) reduced to fit about an
hour of one shared core; ``FULL["reductions"]`` names every reduction, and goes into the JSON's
``details`` and the reports. ``python -m mpc.mc_report`` writes the tables of reports/mpc,
reports/closed_loop and docs/mpc.md from the JSON.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


from sma_opt.bench import BenchResult, machine_info
from sma_opt.progress import progress as progress_bar

REPORT_DIR = Path("reports") / "mpc"
TRAIN_SEED, TEST_SEED = 1, 2
#: Wires drawn at most per wire needed (those whose calibration finds no stroke are rejected).
REJECTION_FACTOR = 3
#: Issue 17's targets: the RTI NMPC on the self-calibrated observer against the tuned PI/PID on the wire's calibrated
#: mapping (true tracking, at most), against the converged NMPC on a perfectly known plant (opposing pair), the
#: self-calibrated observer's measurement error against the mapping's, and the p99 of estimator plus controller (ms).
TARGETS = {"ratio_to_tuned_baseline": 0.5, "ratio_to_converged_known_plant": 1.5,
           "measurement_ratio_to_mapping": 1.0 / 3.0,
           "step_ms_p99": {"single_spring": 1.25, "opposing": 1.25, "nozzle": 2.5}}
#: The set points the tracking targets apply to (the measurement target applies to every set point).
TRACKING_TARGET_SCENARIOS = {"single_spring": ("1.0 Hz", "2.0 Hz", "Step"), "opposing": ("1.0 Hz", "2.0 Hz", "Step"),
                             "nozzle": ("Mercedes star", "circle")}
#: The converged NMPC on a perfectly known plant (:func:`mpc.montecarlo.known_plant_run`) per system: the set points
#: of the targets that compare with it.
KNOWN_PLANT_SCENARIOS = {"opposing": ("1.0 Hz", "2.0 Hz", "Step")}


#: The RTI NMPC's settings tried on the training wires per estimator (:func:`mpc.montecarlo.tune_nmpc`): the
#: defaults, a lighter and a heavier penalty on the power changes, and offset-free tracking (the gains of
#: reports/mpc/rti_tracking_gap.md's best column: 10/s, within 0.1 mm, on estimate errors within 0.05 mm). That
#: study ran on test wires (seed 2): the choice among the candidates is made on the training wires, the list itself
#: is not free of the test wires (said in docs/mpc.md). The converged NMPC keeps the default settings.
NMPC_CANDIDATES = ({}, {"power_change_scale_W": 0.1}, {"power_change_scale_W": 0.5},
                   {"tracking_integral_per_s": 10.0, "tracking_integral_max_m": 1e-4, "tracking_integral_band_m": 5e-5})
#: A prediction grid with 10 fine intervals of 10 ms first (session 20, reports/mpc/prediction_grid.md), alone, with a
#: lighter power-change penalty and with the offset-free integral: measured on the known plants of the single spring
#: and the opposing pair only (not the nozzle, whose coarse intervals would become 190 ms).
FINE_GRID = {"fine_intervals": 10, "fine_interval_s": 0.01}
FINE_GRID_CANDIDATES = (FINE_GRID, {**FINE_GRID, "power_change_scale_W": 1.0}, {**FINE_GRID, **NMPC_CANDIDATES[3]})
#: The candidates per system of a fresh run.
SYSTEM_NMPC_CANDIDATES = {"single_spring": NMPC_CANDIDATES + FINE_GRID_CANDIDATES,
                          "opposing": NMPC_CANDIDATES + FINE_GRID_CANDIDATES, "nozzle": NMPC_CANDIDATES}
#: The converged NMPC's settings changes on the perfectly known plant (:func:`known_plant_rows`), per system: the
#: reference at its best. On the opposing pair the fine grid beats the uniform one at every set point the targets
#: compare with it (reports/mpc/prediction_grid.md, converged rows; tests/mpc/test_prediction_grid_report.py checks it).
KNOWN_PLANT_CHANGES = {"opposing": FINE_GRID}
#: The reduction a plan without peers records (:func:`plan_reductions`); :func:`rerun_peers` replaces it.
PEERS_CARRIED_PREFIX = "peers not run in this campaign"
#: The benchmark as the issue specifies it (10 s per set point, 5 calibration cycles, every system, scenario and
#: configuration, the peers): about a day on one core of this machine (see docs/mpc.md); not what ``run`` does.
SPECIFIED = {"systems": ("single_spring", "opposing", "nozzle"), "test_wires": 30, "train_wires": 3, "peer_steps": 400,
             "compile_dompc": True, "compile_peers": True, "duration_s": 10.0, "calibration_cycles": 5,
             "tuning_scenarios": None, "refine_evaluations": 20, "edge_steps": 3, "grids": "full",
             "polycrystal": True, "nmpc_candidates": SYSTEM_NMPC_CANDIDATES, "backoff": True,
             "known_plant": KNOWN_PLANT_SCENARIOS, "known_plant_changes": KNOWN_PLANT_CHANGES}
#: What ``sma-opt bench mpc`` (not --quick) runs: :data:`SPECIFIED` reduced to fit a session on this shared 2-core
#: machine (:func:`run_parts` runs the nozzle beside the other two); every reduction is named in ``reductions`` (and
#: goes into the JSON's details and the report).
FULL = {"systems": ("single_spring", "opposing", "nozzle"), "test_wires": 30, "train_wires": 2, "peer_steps": 400,
        "compile_dompc": True, "compile_peers": True, "duration_s": 2.0, "calibration_cycles": 2,
        "tuning_scenarios": {"single_spring": ("1.0 Hz",), "opposing": ("1.0 Hz",), "nozzle": ("circle",)},
        "nmpc_tuning_scenarios": TRACKING_TARGET_SCENARIOS, "refine_evaluations": 0, "edge_steps": 3, "grids": "full", "nmpc_candidates": SYSTEM_NMPC_CANDIDATES,
        "backoff": True, "polycrystal": {"single_spring": True, "opposing": True, "nozzle": False},
        "peer_systems": (),
        "converged_scenarios": {"single_spring": ("0.2 Hz", "1.0 Hz", "2.0 Hz", "Step"),
                                "opposing": ("1.0 Hz", "2.0 Hz", "Step"), "nozzle": ()},
        "converged_wires": {"opposing": 10},
        "known_plant": KNOWN_PLANT_SCENARIOS, "known_plant_changes": KNOWN_PLANT_CHANGES, "quiet_timing_wires": 3,
        "set_points": "wire"}


def _per_system(plan: dict, key: str, system: str, default):
    """A plan entry that is one value for every system or a dict by system (``default`` where absent)."""
    value = plan.get(key, default)
    return value.get(system, default) if isinstance(value, dict) else value


def plan_set_points(plan: dict, system: str) -> str:
    """The set-point rule of ``plan``'s ``set_points`` for ``system`` (one rule or one per system,
    :data:`mpc.montecarlo.SET_POINT_RULES`; absent: ``"nominal"``, the benchmark's rule before session 23)."""
    return _per_system(plan, "set_points", system, "nominal")


def plan_task(plan: dict, system: str, cycles: int):
    """The nominal task of ``system`` (:func:`mpc.montecarlo.nominal_task`) with ``plan``'s set-point rule
    (:func:`plan_set_points`)."""
    from dataclasses import replace

    from mpc import montecarlo as mc

    return replace(mc.nominal_task(system, cycles), set_points=plan_set_points(plan, system))


def row_key(row: dict) -> tuple[str, str, str, str]:
    """A row's identity: (system, set point, estimator, controller)."""
    return row["system"], row["scenario"], row["estimator"], row["controller"]


def plan_spread(plan: dict, system: str):
    """The wire population of ``plan``'s ``system``: :class:`mpc.population.WireSpread`'s, polycrystalline plants
    where the plan's ``polycrystal`` says so, else single crystals."""
    from mpc.population import WireSpread

    return WireSpread() if _per_system(plan, "polycrystal", system, False) else WireSpread(polycrystal_stress_spread=None)


def nmpc_tuning_scenarios(plan: dict, system: str, scenarios: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The set points the RTI's settings are chosen on: the plan's ``nmpc_tuning_scenarios`` (one tuple or by
    system), else its ``tuning_scenarios`` (the PI/PID's), else ``scenarios`` (default: the plan's ``scenarios`` of the
    system, else all of them, as :func:`closed_loop_rows` runs); a ValueError for a set point the system does not
    have."""
    from mpc import montecarlo as mc

    if scenarios is None:
        scenarios = tuple(_per_system(plan, "scenarios", system, None) or mc.SCENARIOS[system])
    chosen = tuple(_per_system(plan, "nmpc_tuning_scenarios", system, None)
                   or _per_system(plan, "tuning_scenarios", system, None) or scenarios)
    unknown = [sc for sc in chosen if sc not in mc.SCENARIOS[system]]
    if unknown:
        raise ValueError(f"plan: nmpc_tuning_scenarios {unknown} are not {system}'s ({', '.join(mc.SCENARIOS[system])})")
    return chosen


def _commit_of(checkout: Path) -> str:
    """The short commit of the git working tree ``checkout`` ("unknown" outside one)."""
    import subprocess

    return subprocess.run(["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip() or "unknown"


def plan_reductions(plan: dict) -> tuple[str, ...]:
    """What ``plan`` leaves out of :data:`SPECIFIED`, in words, from the plan's own values."""
    systems = plan["systems"]
    from mpc.montecarlo import SCENARIOS as SCENARIOS_OF, run_duration

    said = [f"{plan['duration_s']:g} s per set point (the issue: {SPECIFIED['duration_s']:g} s); a sinusoid runs at "
            f"least until the RMS window (the last three quarters) holds one whole period (0.2 Hz: "
            f"{run_duration('single_spring', '0.2 Hz', plan['duration_s'], whole_period=True):.2f} s); the nozzle's set points three "
            "times as long, less than one of its 10 s circles",
            f"{plan['calibration_cycles']} calibration cycles per wire (the text: {SPECIFIED['calibration_cycles']})",
            f"{plan['train_wires']} training wires, the PI/PID gains tuned on "
            + "; ".join(f"{s}: {', '.join(_per_system(plan, 'tuning_scenarios', s, None) or ('every set point',))}"
                        for s in systems)
            + ("" if plan["refine_evaluations"] else ", the full grid"
               + (f" and up to {plan['edge_steps']} steps beyond each of its edges" if plan.get("edge_steps") else "")
               + " without Nelder-Mead refinement")]
    if plan.get("nmpc_candidates"):
        said.append("the RTI NMPC's settings chosen among the candidates on "
                    + "; ".join(f"{s}: {', '.join(nmpc_tuning_scenarios(plan, s, ()) or ('every set point',))}"
                                for s in systems))
    else:
        said.append("the RTI NMPC's settings not tuned on the training wires (the defaults of mpc.nmpc.MpcSettings; "
                    f"SPECIFIED tries {len(NMPC_CANDIDATES)} to {len(SYSTEM_NMPC_CANDIDATES['single_spring'])} "
                    "candidates per estimator)")
    from mpc.montecarlo import SELF_CALIBRATING

    unbacked = [s for s in systems if s in SELF_CALIBRATING and not _per_system(plan, "backoff", s, False)]
    if unbacked:
        said.append(f"no constraint back-off measured on {', '.join(unbacked)}: the RTI NMPC on the self-calibrated "
                    "observer plans to the wire's limits (mpc.backoff)")
    single = [s for s in systems if not _per_system(plan, "polycrystal", s, False)]
    if single:
        said.append(f"single-crystal plants for {', '.join(single)} (the others: polycrystals of "
                    "mpc.population.POLYCRYSTAL_GRAIN_COUNT sub-populations): the nozzle's calibration, 2 x 3 "
                    "channels of erase and triangles per wire, with polycrystalline plants did not fit this run")
    for s in systems:
        scenarios = plan.get("converged_scenarios", {}).get(s)
        wires = _per_system(plan, "converged_wires", s, None)
        if scenarios == ():
            said.append(f"no converged NMPC on {s}")
        elif scenarios is not None and (set(scenarios) != set(SCENARIOS_OF[s]) or wires):
            said.append(f"{s}: the converged NMPC on {', '.join(scenarios)} only (its other rows skipped)"
                        + (f", on the first {wires} test wires" if wires else "")
                        + ("; its NLP in CasADi's virtual machine (expanded, not compiled: gcc -O1 did not finish "
                           "the expanded NLP within a session's budget)"
                           if not plan.get("converged_compile", {}).get(s, True) else ""))
    without = [s for s in systems if s not in SELF_CALIBRATING]
    if without:
        said.append(f"no self-calibrated observer (its rows skipped) on {', '.join(without)}: its self-calibration "
                    "is not built")
    if not plan.get("peer_systems", systems):
        said.append(f"{PEERS_CARRIED_PREFIX}: those of the previous benchmark JSON (state feedback on the "
                    "nominal rigs, independent of the plants; details.peers_from)")
    return tuple(said)


FULL["reductions"] = plan_reductions(FULL)
QUICK = {"systems": ("single_spring", "opposing"), "test_wires": 2, "train_wires": 1, "peer_steps": 100,
         "compile_dompc": False, "compile_peers": False, "scenarios": ("1.0 Hz",), "duration_s": 1.0,
         "calibration_cycles": 2, "tuning_scenarios": ("1.0 Hz",), "refine_evaluations": 0, "grids": "quick",
         "polycrystal": False, "peer_systems": ("single_spring",), "set_points": "wire",
         "converged_scenarios": {"single_spring": ("1.0 Hz",), "opposing": ()},
         "converged_compile": {"single_spring": False, "opposing": False},
         "self_calibrate": {"single_spring": True, "opposing": False},
         "reductions": ("quick: the machinery only, not the tables",
                        "the self-calibrated observer on the single SMA-spring only (the opposing pair's "
                        "self-calibration, about a minute per wire, would double the quick run)",
                        "the converged NMPC on the single SMA-spring only, its NLP in the virtual machine (no compile "
                        "on a cold cache); on the opposing pair skipped")}


@dataclass(frozen=True)
class MpcBenchResult(BenchResult):
    """:class:`sma_opt.bench.BenchResult` with the peers' table, the known-plant references and the targets."""

    peers: dict[str, Any] = field(default_factory=dict)
    known_plant: dict[str, Any] = field(default_factory=dict)
    quiet_timing: dict[str, Any] = field(default_factory=dict)
    targets_measured: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "peers": self.peers, "known_plant": self.known_plant,
                "quiet_timing": self.quiet_timing, "targets_measured": self.targets_measured}


def known_plant_rows(scenarios: dict[str, tuple[str, ...]], duration_s: float, cycles: int,
                     compile_nlp: dict | bool = True, progress: bool = True, changes: dict | None = None) -> dict:
    """``{system: {set point: {"true_tracking_rms_mm", "step_ms", "changes"...}}}``: the converged NMPC on the nominal
    rig with its true state fed back, no computation delay (:func:`mpc.montecarlo.known_plant_run`), per set point of
    ``scenarios`` (system -> set points); ``compile_nlp`` one flag or per system; ``changes``: system -> the converged
    NMPC's settings changes (:func:`mpc.montecarlo.nmpc_settings`; absent: the system's defaults)."""
    import numpy as np

    from mpc import montecarlo as mc

    out: dict = {}
    for system, names in scenarios.items():
        compiled = compile_nlp.get(system, True) if isinstance(compile_nlp, dict) else bool(compile_nlp)
        settings_changes = dict((changes or {}).get(system, {}))
        controller = mc.model_controllers(mc.nominal_task(system, cycles), ("converged",), compiled,
                                          converged_changes=settings_changes)["converged"]
        for scenario in names:
            begin, failures = time.perf_counter(), controller.failures
            result = mc.known_plant_run(system, scenario, duration_s, controller, cycles)
            metrics = result.metrics()
            out.setdefault(system, {})[scenario] = {
                "true_tracking_rms_mm": float(metrics["true_tracking_rms_mm"]),
                "step_ms": {"median": 1e3 * float(np.median(result.compute_s)),
                            "p99": 1e3 * float(np.percentile(result.compute_s, 99))},
                "compiled": bool(controller.compiled), "failures": int(controller.failures - failures),  # this run's
                "changes": settings_changes,
                "wall_s": time.perf_counter() - begin}
            if progress:
                _say(f"known plant {system} {scenario}: converged NMPC, state feedback: true tracking "
                     f"{metrics['true_tracking_rms_mm']:.4f} mm ({time.perf_counter() - begin:.0f} s)")
    return out


#: Configurations timed alone on a quiet machine (:func:`quiet_timing`), per system with self-calibration.
QUIET_TIMING_CONFIGS = (("observer", "pid"), ("adaptive", "pid"), ("observer", "rti"), ("adaptive", "rti"))
#: The set point each system is timed on alone (:func:`quiet_timing`).
QUIET_TIMING_SCENARIOS = {"single_spring": "1.0 Hz", "opposing": "1.0 Hz", "nozzle": "circle"}


def calibrated_rigs(system: str, n: int, seed: int, spread, cycles: int, self_calibrate: bool, progress: bool = False,
                    kind: str = "test", started: float | None = None,
                    keep_recording: bool = False) -> tuple[list, list[dict]]:
    """The first ``n`` wires of the draw (``seed``, ``spread``) whose calibration succeeds, as prepared rigs
    (:func:`mpc.montecarlo.prepare_rig`, ``keep_recording`` passed on), and the rejected ones
    (``{"seed", "index", "why"}``).

    A wire whose calibration finds no stroke (its preparation left it twinned) is rejected, as at incoming
    inspection, and the next one drawn: at most :data:`REJECTION_FACTOR` times ``n`` draws, else a RuntimeError.
    ``progress``: a line per wire on stderr (``kind`` of wire, seconds since ``started``)."""
    from mpc import montecarlo as mc
    from mpc.population import draw

    started = time.perf_counter() if started is None else started
    rigs, rejected = [], []
    for wire in draw(system, REJECTION_FACTOR * n, seed, spread):
        if len(rigs) == n:
            break
        try:
            rigs.append(mc.prepare_rig(system, wire, cycles, self_calibrate=self_calibrate,
                                       keep_recording=keep_recording))
        except ValueError as error:
            rejected.append({"seed": seed, "index": wire.index, "why": str(error)})
            if progress:
                _say(f"{system}: wire {wire.index} of seed {seed} rejected: {error}")
            continue
        if progress:
            _say(f"{system}: calibrated {kind} wire {len(rigs)}/{n} ({time.perf_counter() - started:.0f} s)")
    if len(rigs) < n:
        raise RuntimeError(f"{system}: only {len(rigs)} of {REJECTION_FACTOR * n} wires of seed {seed} calibrated "
                           f"({n} needed)")
    return rigs, rejected


def quiet_timing(systems: tuple[str, ...], wires: int, cycles: int, duration_s: float,
                 scenario: str | dict[str, str] | None = None, progress: bool = True, nmpc_changes: dict | None = None,
                 plan: dict | None = None) -> dict:
    """``{system: {"estimator/controller": {"median", "p99", "max", "over_period_share", "samples"}}}``: the estimator
    plus controller time per sample (ms) of :data:`QUIET_TIMING_CONFIGS` on the first ``wires`` test wires, run one
    after another in this process alone (the campaign's workers stopped): the rows' timing shares the machine with
    the other worker and its tails are mostly the neighbour's; this is the real-time figure. Each configuration's
    samples pooled over the wires; the controllers as in the rows (the tuned gains are irrelevant to timing: the
    PI/PID's cost is the estimator's); the RTIs with the rows' settings, ``nmpc_changes`` (system -> estimator ->
    changes, :func:`rti_changes`; none: the defaults), which each RTI entry names in ``nmpc_settings``.
    ``scenario``: the set point of every system, or system -> set point (default :data:`QUIET_TIMING_SCENARIOS`);
    ``plan``: whose wire population (:func:`plan_spread`, default :data:`FULL`'s)."""
    import numpy as np

    from mpc import montecarlo as mc

    out: dict = {}
    for system in systems:
        chosen = scenario.get(system) if isinstance(scenario, dict) else scenario
        chosen = chosen or QUIET_TIMING_SCENARIOS[system]
        task = plan_task(plan or FULL, system, cycles)
        shared = mc.shared_nmpcs(task)
        changes = (nmpc_changes or {}).get(system, {})
        samples: dict[str, list] = {f"{e}/{c}": [] for e, c in QUIET_TIMING_CONFIGS}
        rigs, _ = calibrated_rigs(system, wires, TEST_SEED, plan_spread(plan or FULL, system), cycles, True)
        for rig in rigs:
            for estimator, controller in QUIET_TIMING_CONFIGS:
                control = mc.controller_for(rig, task, estimator, controller,
                                            {"observer": (1e3, 1e4, 0.0), "adaptive": (1e3, 1e4, 0.0)},
                                            shared, changes)
                result = mc.run_one(rig, task, estimator, control, chosen, duration_s, True, whole_period=True)
                samples[f"{estimator}/{controller}"].append(result.compute_s)
        period = 1.0 / rigs[0].plant.rate_hz
        out[system] = {}
        for name, runs in samples.items():
            t = np.concatenate(runs)
            out[system][name] = {"median": 1e3 * float(np.median(t)), "p99": 1e3 * float(np.percentile(t, 99)),
                                 "max": 1e3 * float(np.max(t)), "over_period_share": float(np.mean(t > period)),
                                 "samples": int(t.size), "wires": len(rigs), "scenario": chosen}
            estimator, controller = name.split("/")
            if controller == "rti" and changes.get(estimator):
                out[system][name]["nmpc_settings"] = changes[estimator]
            if progress:
                v = out[system][name]
                _say(f"quiet timing {system} {name}: median {v['median']:.2f} ms, p99 {v['p99']:.2f} ms, "
                     f"max {v['max']:.2f} ms")
    return out


#: A wire's run counts as at a planned bound when its hottest (most loaded) sample came within this of it (K, MPa).
BOUND_BAND_K, BOUND_BAND_MPA = 2.0, 10.0


def targets_measured(rows: list[dict], known_plant: dict, quiet: dict | None = None) -> list[dict]:
    """Issue 17's targets per system and set point, from the rows' per-wire errors: each ratio is per wire (the same
    test wires, in order, in every row of a system), then its median and 90th percentile over the wires."""
    from dataclasses import replace

    import numpy as np

    from mpc import montecarlo as mc
    from mpc.nmpc import MpcSettings

    by_key = {row_key(r): r for r in rows}

    def spread(values) -> dict:
        values = np.asarray(values, dtype=float)
        return {"median": float(np.median(values)), "p90": float(np.percentile(values, 90))}

    out = []
    for system in [s for s in mc.SCENARIOS if any(r["system"] == s for r in rows)]:
        for scenario in mc.SCENARIOS[system]:
            entry: dict = {"system": system, "scenario": scenario,
                           "tracking_target_applies": scenario in TRACKING_TARGET_SCENARIOS[system]}
            ours = by_key.get((system, scenario, "adaptive", "rti"), {})
            base = by_key.get((system, scenario, "mapping", "pid"), {})
            if not ours and not base:  # a set point the plan does not have
                continue
            if not ours.get("wires") or not base.get("wires") or "per_wire" not in ours:
                entry["skipped"] = ours.get("skipped") or base.get("skipped") or "rows without per-wire errors"
                out.append(entry)
                continue
            mine, theirs = ours["per_wire"], base["per_wire"]
            limits = MpcSettings()  # the NMPC's limits (the defaults every system uses)
            tracking = np.asarray(mine["true_tracking_rms_mm"])
            entry["ratio_to_tuned_baseline"] = spread(tracking / np.asarray(theirs["true_tracking_rms_mm"]))
            entry["measurement_ratio_to_mapping"] = spread(np.asarray(mine["measurement_rms_mm"])
                                                           / np.asarray(theirs["measurement_rms_mm"]))
            known = known_plant.get(system, {}).get(scenario)
            if known is not None:
                entry["ratio_to_converged_known_plant"] = spread(tracking / known["true_tracking_rms_mm"])
            entry["step_ms_p99"] = float(ours["step_ms"]["p99"])  # in the campaign, beside the other worker
            alone = (quiet or {}).get(system, {}).get("adaptive/rti")
            if alone is not None:  # the same configuration alone on the machine (quiet_timing): the target's figure
                entry["step_ms_p99_campaign"] = entry["step_ms_p99"]
                entry["step_ms_p99"] = float(alone["p99"])
                entry["step_ms_p99_source"] = f"alone on the machine, {alone['scenario']}, {alone['wires']} wires"
            entry["wires"] = int(ours["wires"])
            if ours.get("peak_temperature_K") is not None:  # rows of a run that recorded the plant's limits
                entry["peak_temperature_K"], entry["peak_stress_MPa"] = ours["peak_temperature_K"], ours["peak_stress_MPa"]
            if "peak_temperature_K" in mine:  # where the planned bounds (limits less the back-off) are reached, per wire
                planned = replace(limits, **{k: v for k, v in ours.get("nmpc_settings", {}).items()
                                             if k in ("temperature_backoff_K", "stress_backoff_Pa")})
                entry["temperature_bound_K"] = planned.temperature_bound_K
                entry["stress_bound_MPa"] = 1e-6 * planned.stress_bound_Pa
                hottest, loaded = np.asarray(mine["peak_temperature_K"]), np.asarray(mine["peak_stress_MPa"])
                entry["wires_reaching_temperature_bound"] = int(np.sum(hottest >= entry["temperature_bound_K"]
                                                                       - BOUND_BAND_K))
                entry["wires_above_temperature_bound"] = int(np.sum(hottest > entry["temperature_bound_K"]))
                entry["wires_reaching_stress_bound"] = int(np.sum(loaded >= entry["stress_bound_MPa"] - BOUND_BAND_MPA))
                entry["wires_above_stress_bound"] = int(np.sum(loaded > entry["stress_bound_MPa"]))
            if base.get("peak_temperature_K") is not None:  # the baseline has no limits: what it took the wires to
                entry["baseline_peak_temperature_K"] = base["peak_temperature_K"]
                entry["baseline_peak_stress_MPa"] = base["peak_stress_MPa"]
            entry["time_beyond_power_limit_s"] = float(ours["time_beyond_power_limit_s"])
            met = {"measurement_ratio_to_mapping":
                   entry["measurement_ratio_to_mapping"]["median"] <= TARGETS["measurement_ratio_to_mapping"],
                   "step_ms_p99": entry["step_ms_p99"] <= TARGETS["step_ms_p99"][system]}
            if "peak_temperature_K" in entry:  # issue 17 item 4: every wire within the NMPC's limits
                met["limits"] = bool(entry["peak_temperature_K"] <= limits.temperature_max_K
                                     and entry["peak_stress_MPa"] <= 1e-6 * limits.stress_max_Pa
                                     and entry["time_beyond_power_limit_s"] == 0.0)
            if entry["tracking_target_applies"]:
                met["ratio_to_tuned_baseline"] = (entry["ratio_to_tuned_baseline"]["median"]
                                                  <= TARGETS["ratio_to_tuned_baseline"])
                if known is not None:
                    met["ratio_to_converged_known_plant"] = (entry["ratio_to_converged_known_plant"]["median"]
                                                             <= TARGETS["ratio_to_converged_known_plant"])
            entry["met"] = met
            out.append(entry)
    return out


def _say(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def closed_loop_rows(quick: bool = False, test_wires: int | None = None, train_wires: int | None = None,
                     systems: tuple[str, ...] | None = None, progress: bool = True, plan: dict | None = None,
                     on_row=None, workers: int = 0, scheduler: str | None = None,
                     store: str | Path | None = None) -> tuple[list[dict], dict]:
    """The Monte-Carlo rows (see the module docstring) and the tuned gains per system and estimator.

    ``plan`` (default :data:`QUICK` or :data:`FULL`): systems, wires, ``duration_s`` per set point,
    ``calibration_cycles``, ``tuning_scenarios``, ``refine_evaluations``, ``edge_steps``, ``grids`` ("full" or "quick"),
    ``nmpc_candidates`` (the RTI's settings changes tried per estimator on the training wires, tuned as the gains),
    ``backoff`` (measure the constraint back-off of the RTI on the self-calibrated observer, :func:`backoff_for`) on
    ``backoff_train_wires`` training wires (default ``train_wires``; the tuning keeps the first ``train_wires``),
    ``polycrystal`` (the plants: polycrystals of :mod:`mpc.population` or single crystals), ``scenarios``
    (default all of a system's) and ``converged_scenarios`` per system (the converged NMPC's rows; the others
    are written as skipped), ``compute_delay`` (default true: the measured computation time delays the powers).
    ``carried_tuning`` per system (:func:`rerun_rows`): gains, RTI settings and back-off taken as they are, no training
    wires; with ``remeasure_backoff`` for the system the back-off alone is measured again (on ``backoff_train_wires``
    training wires) with the carried RTI settings.
    ``on_row(rows, tuning)`` after every row (the benchmark saves partial results).
    Progress: a line per row on stderr (set point, configuration, median true error, wall time).

    ``workers`` (a local dask cluster of that many processes) or ``scheduler`` (a running one's address): the test
    wires run as campaign tasks (:mod:`mpc.mc_campaign`; ``store``: their results folder, a rerun skips finished
    wires), the training wires and the tuning here as before; the rows are the serial rows (exactly so without the
    computation delay; ``wall_s`` then sums the runs' wall times in the tasks).
    """
    from mpc import montecarlo as mc
    from mpc.tuning import TuningResult

    plan = plan or (QUICK if quick else FULL)
    systems = systems or plan["systems"]
    test_wires = test_wires or plan["test_wires"]
    train_wires = train_wires or plan["train_wires"]
    cycles, duration = plan["calibration_cycles"], plan["duration_s"]
    compute_delay = plan.get("compute_delay", True)
    campaign = bool(workers) or scheduler is not None
    configs = plan.get("configs")
    if configs is not None:
        configs = {tuple(c) for c in configs}
        unknown_configs = sorted(configs - set(mc.CONFIGS))
        if unknown_configs:
            raise ValueError(f"plan: configs {unknown_configs} are not the benchmark's ({mc.CONFIGS})")

    def runs(estimator: str, controller: str) -> bool:
        return configs is None or (estimator, controller) in configs
    grids = mc.GRIDS if plan["grids"] == "full" else mc.QUICK_GRIDS
    rows, tuning, rejected = [], {}, {}
    for system in systems:
        polycrystal = _per_system(plan, "polycrystal", system, False)
        spread = plan_spread(plan, system)
        scenarios = _per_system(plan, "scenarios", system, None) or mc.SCENARIOS[system]
        converged_scenarios = plan.get("converged_scenarios", {}).get(system, scenarios)
        converged_wires = _per_system(plan, "converged_wires", system, None)
        self_calibrate = bool(_per_system(plan, "self_calibrate", system, True))
        started = time.perf_counter()
        task = plan_task(plan, system, cycles)
        train, test = [], []
        measures_backoff = (_per_system(plan, "backoff", system, False) and runs("adaptive", "rti")
                            and mc.skip_reason(system, "adaptive", self_calibrate) is None)
        # the back-off may be measured on more training wires than the tuning (a tail needs more wires than a mean)
        backoff_wires = max(train_wires, int(_per_system(plan, "backoff_train_wires", system, 0) or 0)) \
            if measures_backoff else train_wires
        # a rerun of rows (rerun_rows) carries the gains, settings and back-off of the run it amends: no training wires
        # unless it measures the back-off again
        carried = _per_system(plan, "carried_tuning", system, None)
        remeasure = carried is not None and measures_backoff and bool(_per_system(plan, "remeasure_backoff", system,
                                                                                 False))
        # ... or unless it chooses the RTI's settings again (on that many training wires: rerun_rows' nmpc_wires)
        retune = carried is not None and bool(_per_system(plan, "retune_nmpc", system, False))
        nmpc_wires = int(_per_system(plan, "nmpc_train_wires", system, 0) or 0) if retune else 0
        train_count = max(backoff_wires if carried is None or remeasure else 0, nmpc_wires)
        groups = (([] if carried is not None and not (remeasure or retune) else [(train, train_count, TRAIN_SEED)])
                  + ([] if campaign else [(test, test_wires, TEST_SEED)]))
        for group, n, seed in groups:  # a campaign's tasks calibrate the test wires
            kind = "training" if seed == TRAIN_SEED else "test"
            rigs, why = calibrated_rigs(system, n, seed, spread, cycles, self_calibrate, progress, kind, started)
            group.extend(rigs)
            if why:
                rejected.setdefault(system, []).extend(why)
        if carried is not None:
            gains = {e: TuningResult(tuned_gains(t), t["cost"]) for e, t in carried.items()
                     if e in mc.ESTIMATORS}
            nmpc_tuned, backoff = dict(carried.get("nmpc", {})), None
            if retune:
                choice_scenarios = nmpc_tuning_scenarios(plan, system, scenarios)
                chosen_again = [e for e in ("observer", "adaptive")
                                if mc.skip_reason(system, e, self_calibrate) is None and runs(e, "rti")]
                if not chosen_again:
                    raise ValueError(f"plan: retune_nmpc on {system}, but no RTI row of the plan to choose settings for")
                for estimator in chosen_again:
                    candidates = retune_candidates(plan, system, carried, estimator)
                    if progress:
                        _say(f"{system}: choosing the RTI NMPC's settings on the {estimator} again "
                             f"({len(candidates)} candidates, {nmpc_wires} training wires)")
                    nmpc_tuned[estimator] = {**mc.tune_nmpc(task, train[:nmpc_wires], estimator, list(candidates),
                                                            choice_scenarios, duration, compute_delay),
                                             "training_wires": nmpc_wires}
            if remeasure:
                backoff = backoff_for(system, task, train[:backoff_wires], spread, cycles, scenarios, duration,
                                      rti_changes(nmpc_tuned).get("adaptive"), compute_delay, progress,
                                      backoff_options(plan, system))
            nmpc_changes = rti_changes(nmpc_tuned, backoff.to_dict() if backoff is not None else carried.get("backoff"))
        else:
            backoff_rigs, train = train, train[:train_wires]  # the tuning's training wires: the first of the draw
            grid = grids[system]
            tuning_scenarios = _per_system(plan, "tuning_scenarios", system, None) or scenarios
            unknown = [sc for sc in (*scenarios, *tuning_scenarios) if sc not in mc.SCENARIOS[system]]
            if unknown:
                raise ValueError(f"plan: set points {unknown} are not {system}'s ({', '.join(mc.SCENARIOS[system])})")
            gains = {}
            for estimator in [e for e in mc.ESTIMATORS if mc.skip_reason(system, e, self_calibrate) is None
                              and runs(e, "pid")]:
                if progress:
                    _say(f"{system}: tuning the PI/PID on the {estimator} ({len(grid.points())} grid points, "
                         f"up to {plan.get('edge_steps', 0)} steps beyond each edge, {plan['refine_evaluations']} refinements, "
                         f"{len(train)} training wires)")
                gains[estimator] = mc.tune(task, train, estimator, grid, tuning_scenarios, duration,
                                           plan["refine_evaluations"], compute_delay, edge_steps=plan.get("edge_steps", 0))
            raw = plan.get("nmpc_candidates")
            if isinstance(raw, dict) and not set(raw) <= set(mc.SCENARIOS):
                raise ValueError("plan: nmpc_candidates must be a list of settings changes, or system -> such a list; got "
                                 f"an object with keys {sorted(raw)}")
            candidates = _per_system(plan, "nmpc_candidates", system, None)
            nmpc_tuned = {}
            for estimator in [e for e in ("observer", "adaptive") if candidates
                              and mc.skip_reason(system, e, self_calibrate) is None and runs(e, "rti")]:
                if progress:
                    _say(f"{system}: tuning the RTI NMPC's settings on the {estimator} ({len(candidates)} candidates, "
                         f"{len(train)} training wires)")
                nmpc_tuned[estimator] = mc.tune_nmpc(task, train, estimator, list(candidates),
                                                     nmpc_tuning_scenarios(plan, system, scenarios), duration,
                                                     compute_delay)
            backoff = None
            if measures_backoff:
                backoff = backoff_for(system, task, backoff_rigs, spread, cycles, scenarios, duration,
                                      rti_changes(nmpc_tuned).get("adaptive"), compute_delay, progress,
                                      backoff_options(plan, system))
            nmpc_changes = rti_changes(nmpc_tuned, backoff.to_dict() if backoff is not None else None)
        if campaign:
            from mpc.mc_campaign import runs_of_test_wires

            settings = {"system": system, "seed": TEST_SEED, "polycrystal": bool(polycrystal),
                        "calibration_cycles": cycles, "duration_s": float(duration), "compute_delay": compute_delay,
                        "gains": {k: list(v.gains) for k, v in gains.items()},
                        "converged_compile": plan.get("converged_compile", {}).get(system, True),
                        "scenarios": scenarios, "converged_scenarios": converged_scenarios,
                        "converged_wires": converged_wires, "wires": test_wires, "draws": REJECTION_FACTOR * test_wires,
                        "self_calibrate": self_calibrate, "nmpc_settings": nmpc_changes, "set_points": task.set_points,
                        **({"configs": sorted(configs)} if configs is not None else {})}
            by_run, rejected_test = runs_of_test_wires(system, settings, workers, scheduler, store, progress,
                                                       _say if progress else None)
            rejected.setdefault(system, []).extend(rejected_test)
        tuning[system] = {k: v.to_dict() for k, v in gains.items()} if carried is None else dict(carried)
        earlier = tuning[system].get("rejected_wires", [])
        tuning[system]["rejected_wires"] = earlier + [w for w in rejected.get(system, []) if w not in earlier]
        if nmpc_tuned:
            tuning[system]["nmpc"] = nmpc_tuned
        if backoff is not None:
            tuning[system]["backoff"] = backoff.to_dict()
        if progress and not campaign:
            _say(f"{system}: building the NMPCs")
        mpcs = {} if campaign or not runs("observer", "rti") else mc.model_controllers(task, ("rti",))
        shared = mc.shared_nmpcs(task, mpcs)

        # the converged NMPC's rows last (the slowest: a cut run keeps every other row)
        # (a plan's ``configs``: only those rows, the others left to another part)
        passes = [[c for c in mc.CONFIGS if c[1] != "converged" and runs(*c)],
                  [c for c in mc.CONFIGS if c[1] == "converged" and runs(*c)]]
        for pass_configs in passes:  # (not ``configs``: the plan's, which every system's ``runs`` reads)
            if not pass_configs:
                continue
            if pass_configs == passes[1] and converged_scenarios and not campaign:
                compile_nlp = plan.get("converged_compile", {}).get(system, True)
                mpcs["converged"] = mc.model_controllers(task, ("converged",), compile_nlp)["converged"]
            for number, scenario in enumerate(scenarios):
                if progress:
                    _say(f"{system}: set point {number + 1}/{len(scenarios)}: {scenario} "
                         f"({', '.join(f'{c} on the {e}' for e, c in pass_configs)})")
                for estimator, controller in pass_configs:
                    why = mc.skip_reason(system, estimator, self_calibrate)
                    if why is not None:
                        rows.append({"system": system, "scenario": scenario, "estimator": estimator,
                                     "controller": controller, "wires": 0, "skipped": why})
                        continue
                    if controller == "converged" and scenario not in converged_scenarios:
                        rows.append({"system": system, "scenario": scenario, "estimator": estimator,
                                     "controller": controller, "wires": 0,
                                     "skipped": "not in this plan (converged NMPC on "
                                                f"{', '.join(converged_scenarios) or 'no set point'} only)"})
                        continue
                    begin = time.perf_counter()
                    if campaign:
                        rows.append(_stored_row(system, scenario, estimator, controller, by_run, gains, nmpc_changes))
                        if on_row is not None:
                            on_row(rows, tuning)
                        continue
                    results, failures = [], 0
                    wires = test[:converged_wires] if controller == "converged" and converged_wires else test
                    tuned = {k: v.gains for k, v in gains.items()}
                    for rig in progress_bar(wires, f"{system} {scenario}: {controller} on the {estimator}", "wire",
                                            progress):
                        control = mc.controller_for(rig, task, estimator, controller, tuned, shared, nmpc_changes)
                        before = getattr(control, "failures", 0)
                        results.append(mc.run_one(rig, task, estimator, control, scenario, duration, compute_delay,
                                                  whole_period=True))
                        failures += getattr(control, "failures", 0) - before  # this row's samples
                    row = {"system": system, "scenario": scenario, "estimator": estimator, "controller": controller,
                           **mc.summarise(results), "wall_s": time.perf_counter() - begin}
                    if controller == "pid":
                        row["gains"] = list(gains[estimator].gains)
                    else:
                        row["failures"] = int(failures)
                        if controller == "rti" and nmpc_changes.get(estimator):
                            row["nmpc_settings"] = nmpc_changes[estimator]
                        if controller == "converged":
                            row["compiled"] = bool(mpcs[controller].compiled)
                    rows.append(row)
                    if progress:
                        _say(f"{system}: {scenario}, {controller} on the {estimator}: true tracking median "
                             f"{row['true_tracking_rms_mm']['median']:.3f} mm over {row['wires']} wires, "
                             f"{row['wall_s']:.0f} s")
                    if on_row is not None:
                        on_row(rows, tuning)
        if progress:
            _say(f"{system}: done in {time.perf_counter() - started:.0f} s")
    _sort_rows(rows, systems)
    return rows, tuning


def tuned_gains(entry: dict) -> tuple[float, float, float]:
    """``(kp, ki, kd)`` (W/m, W/(m s), W s/m) of one PI/PID tuning entry (``tuning[system][estimator]``)."""
    return entry["kp"], entry["ki"], entry["kd"]


def rti_changes(nmpc_tuned: dict, backoff: dict | None = None) -> dict:
    """Estimator -> the RTI NMPC's settings changes of a system's tuning: the settings tuned per estimator
    (``tuning[system]["nmpc"]``) and, on the self-calibrated observer, the constraint back-off
    (``tuning[system]["backoff"]``, :meth:`mpc.backoff.BackoffResult.to_dict`; its zero back-offs left out)."""
    from mpc.backoff import settings_changes

    changes = {e: dict(t["changes"]) for e, t in nmpc_tuned.items() if t["changes"]}
    margins = settings_changes(backoff) if backoff is not None else {}
    if margins:
        changes["adaptive"] = {**changes.get("adaptive", {}), **margins}
    return changes


def retune_candidates(plan: dict, system: str, carried: dict, estimator: str) -> list[dict]:
    """The RTI settings a rerun chooses among again for ``estimator`` (:func:`rerun_rows`' ``nmpc_wires``): those the
    carried choice tried (its ``evaluations``: the same candidates on more wires), else the plan's
    ``nmpc_candidates``, and then the plan's ``added_nmpc_candidates`` not among them (new candidates of a rerun); a
    ValueError if none is named (a choice among nothing would silently keep the old one)."""
    tried = [dict(e["changes"]) for e in carried.get("nmpc", {}).get(estimator, {}).get("evaluations", ())]
    candidates = tried or list(_per_system(plan, "nmpc_candidates", system, None) or ())
    for added in plan.get("added_nmpc_candidates", ()):  # a rerun's added candidates (rerun_rows'), each once
        if dict(added) not in candidates:
            candidates.append(dict(added))
    if not candidates:
        raise ValueError(f"plan: retune_nmpc on {system}: no RTI settings candidates for the {estimator} (neither the "
                         "carried tuning's evaluations nor the plan's nmpc_candidates)")
    return candidates


def backoff_for(system: str, task, train: list, spread, cycles: int, scenarios: tuple[str, ...], duration_s: float,
                changes: dict | None, compute_delay: bool, progress: bool, options: dict | None = None):
    """The RTI NMPC's constraint back-offs on the self-calibrated observer (:func:`mpc.montecarlo.measure_backoff`),
    measured on the training rigs and the population's extreme corner (:func:`mpc.population.extreme_wire`, with
    ``spread``'s plants) over ``scenarios``; the corner is left out, and said, if its calibration finds no stroke.
    ``options``: the measurement's ``rounds``, ``margin_K`` and ``margin_Pa`` (:func:`backoff_options` of the plan;
    default :mod:`mpc.backoff`'s)."""
    from mpc import montecarlo as mc
    from mpc.population import extreme_wire

    rigs = list(train)
    try:
        rigs.append(mc.prepare_rig(system, extreme_wire(system, spread), cycles, self_calibrate=True))
    except ValueError as error:
        if progress:
            _say(f"{system}: the extreme corner wire is left out of the back-off: {error}")
    if progress:
        _say(f"{system}: measuring the RTI NMPC's constraint back-off on {len(rigs)} wires "
             f"({len(rigs) - len(train)} extreme), {len(scenarios)} set points")
    return mc.measure_backoff(task, rigs, tuple(scenarios), duration_s, changes, compute_delay,
                              say=_say if progress else None, **(options or {}))


#: Plan entries (one value or a dict by system) that change how :func:`backoff_for` measures, and the
#: :func:`mpc.backoff.measure_backoff` argument each sets.
BACKOFF_OPTIONS = {"backoff_rounds": "rounds", "backoff_margin_K": "margin_K", "backoff_margin_Pa": "margin_Pa"}


def backoff_options(plan: dict, system: str) -> dict:
    """The back-off measurement's options the plan sets for ``system`` (:data:`BACKOFF_OPTIONS`; absent: none)."""
    values = {argument: _per_system(plan, key, system, None) for key, argument in BACKOFF_OPTIONS.items()}
    return {argument: value for argument, value in values.items() if value is not None}


def _stored_row(system: str, scenario: str, estimator: str, controller: str, by_run: dict, gains: dict,
                nmpc_changes: dict | None = None) -> dict:
    """A row from the campaign tasks' runs of its test wires (:func:`mpc.mc_campaign.runs_of_test_wires`), as the serial row."""
    from mpc import montecarlo as mc
    from mpc.mc_campaign import stored_runs

    runs = by_run[(scenario, estimator, controller)]
    row = {"system": system, "scenario": scenario, "estimator": estimator, "controller": controller,
           **mc.summarise(stored_runs(runs)), "wall_s": sum(r["timing"]["wall_s"] for r in runs)}
    if controller == "pid":
        row["gains"] = list(gains[estimator].gains)
    else:
        row["failures"] = sum(r["failures"] for r in runs)
        if controller == "converged":
            row["compiled"] = runs[0]["compiled"]
        if controller == "rti" and (nmpc_changes or {}).get(estimator):
            row["nmpc_settings"] = nmpc_changes[estimator]
    return row


def _sort_rows(rows: list[dict], systems) -> None:
    """Sort ``rows`` in place: by system (in ``systems``' order), set point, then configuration (mc.CONFIGS)."""
    from mpc import montecarlo as mc

    order = {(s, sc, c): (i, j, k) for i, s in enumerate(systems) for j, sc in enumerate(mc.SCENARIOS[s])
             for k, c in enumerate(mc.CONFIGS)}
    rows.sort(key=lambda r: order[(r["system"], r["scenario"], (r["estimator"], r["controller"]))])


def _skip_missing_rows(rows: list[dict], systems, note: str) -> None:
    """Append a skipped row (``note`` says why) for every (set point, configuration) of ``systems`` not in ``rows``."""
    from mpc import montecarlo as mc

    done = {row_key(r) for r in rows}
    for system in systems:
        for scenario in mc.SCENARIOS[system]:
            for estimator, controller in mc.CONFIGS:
                if (system, scenario, estimator, controller) not in done:
                    rows.append({"system": system, "scenario": scenario, "estimator": estimator,
                                 "controller": controller, "wires": 0,
                                 "skipped": mc.skip_reason(system, estimator) or note})


def gain_lines(tuning: dict, names: dict | None = None) -> list[str]:
    """Markdown lines of the tuned PI/PID gains per system and estimator (``names``: system -> its name in the
    lines; default the system's key). A tuning's other entries (rejected wires, the NMPC's settings, the back-off)
    have their own lines."""
    from mpc.montecarlo import ESTIMATORS

    lines = []
    for system, by_estimator in tuning.items():
        for estimator, t in by_estimator.items():
            if estimator not in ESTIMATORS:
                continue
            lines.append(f"- {(names or {}).get(system, system)}, {estimator}: ({t['kp']:.4g}, {t['ki']:.4g}, "
                         f"{t['kd']:.4g}), {t['cost']:.4f} mm after {t['evaluations']} evaluations")
    return lines


def nmpc_tuning_lines(tuning: dict) -> list[str]:
    """Markdown lines of the RTI NMPC's tuned settings per system and estimator (none when nothing was tuned): each
    candidate's cost (mm; chosen on several set points, also each set point's mean error)."""
    def said(evaluation: dict) -> str:
        by = evaluation.get("by_scenario", {})
        return f"{evaluation['cost']:.4f} mm" + (
            " (" + ", ".join(f"{sc} {v:.4f}" for sc, v in by.items()) + ")" if len(by) > 1 else "")

    lines = []
    for system, by_estimator in tuning.items():
        for estimator, t in by_estimator.get("nmpc", {}).items():
            chosen = next((e for e in t["evaluations"] if e["changes"] == t["changes"]), t)
            tried = "; ".join(f"{_changes_text(e['changes'])}: {said(e)}" for e in t["evaluations"])
            rule = f"; cost: {t['cost_rule']}" if "cost_rule" in t else ""
            lines.append(f"- {system}, RTI on the {estimator}: {_changes_text(t['changes'])}, {said(chosen)} "
                         f"(tried{rule}: {tried})")
    head = (["", "RTI NMPC settings tuned on the training wires (mean true tracking error; on several set points "
             "their geometric mean):", ""] + lines) if lines else []
    return head + backoff_lines(tuning)


def backoff_lines(tuning: dict) -> list[str]:
    """Markdown lines of the constraint back-offs measured per system (:mod:`mpc.backoff`), round by round."""
    lines = []
    for system, by_estimator in tuning.items():
        b = by_estimator.get("backoff")
        if b is None:
            continue
        rounds = "; ".join(f"{r['temperature_backoff_K']:.1f} K, {1e-6 * r['stress_backoff_Pa']:.0f} MPa -> "
                           f"{r['peak_temperature_K']:.1f} K, {r['peak_stress_MPa']:.0f} MPa, {r['tracking_rms_mm']:.3f} mm"
                           for r in b["rounds"])
        kept = (f" with {b['margin_K']:g} K and {1e-6 * b['margin_Pa']:g} MPa to spare" if "margin_K" in b else "")
        lines.append(f"- {system}: {b['temperature_backoff_K']:.1f} K and {1e-6 * b['stress_backoff_Pa']:.0f} MPa, "
                     f"{'every limit held' if b['held'] else 'NOT every limit held'}{kept} on the training wires and "
                     f"the extreme corner (rounds: back-offs -> peaks, mean tracking: {rounds})")
    return (["", "Constraint back-off of the RTI NMPC on the self-calibrated observer (mpc.backoff):", ""] + lines
            if lines else [])


def _changes_text(changes: dict) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in sorted(changes.items())) or "defaults"


def write_report(report_dir: Path, rows: list[dict], peers: dict, tuning: dict, details: dict,
                 known_plant: dict | None = None, targets: list[dict] | None = None,
                 quiet: dict | None = None) -> None:
    from sma_opt.atomic import write_json_atomic, write_text_atomic

    lines = ["# Model predictive control of the wire systems: Monte-Carlo tables", "",
             "Generated by `sma-opt bench mpc` (mpc/bench_mpc.py). Errors in mm RMS over the last three quarters, "
             "median / 90th percentile over the test wires (never used for tuning): true tracking error = set point "
             "- plant position, measurement error = plant position - estimate. Time per sample: estimator plus "
             "controller, pooled over the wires (the 400 Hz loop has 2.5 ms).", "",
             "| system | set point | estimator | controller | wires | true tracking (mm) | measurement (mm) | "
             "step median / p99 / max (ms) | over 2.5 ms |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "skipped" in r:
            lines.append(f"| {r['system']} | {r['scenario']} | {r['estimator']} | {r['controller']} | 0 | skipped: "
                         f"{r['skipped']} | | | |")
            continue
        t, m, s = r["true_tracking_rms_mm"], r["measurement_rms_mm"], r["step_ms"]
        lines.append(f"| {r['system']} | {r['scenario']} | {r['estimator']} | {r['controller']} | {r['wires']} | "
                     f"{t['median']:.3f} / {t['p90']:.3f} | {m['median']:.4f} / {m['p90']:.4f} | "
                     f"{s['median']:.2f} / {s['p99']:.2f} / {s['max']:.2f} | {100 * r['over_period_share']:.1f} % |")
    lines += [""] + target_lines(targets or [], known_plant or {}, quiet or {})
    lines += retimed_lines(details) + known_plant_rerun_lines(details, known_plant or {}) + rerun_lines(details, rows)
    lines += ["", "## Reductions against the specified benchmark (issue 16; mpc/bench_mpc.py SPECIFIED)", ""]
    lines += [f"- {why}" for why in details.get("reductions", ())] or ["- none"]
    lines += ["", "## Tuned PI/PID gains (kp W/m, ki W/(m s), kd W s/m; mean true tracking error on the training wires)",
              ""]
    lines += gain_lines(tuning)
    lines += nmpc_tuning_lines(tuning)
    rejected = [f"- {system}: wire {w['index']} of seed {w['seed']}: {w['why']}" for system, by in tuning.items()
                for w in by.get("rejected_wires", [])]
    lines += ["", "## Wires rejected at calibration (no stroke found; the next wire drawn instead)", ""]
    lines += rejected or ["- none"]
    lines += ["", "## Peers (state feedback, the nominal rig; median ms per sample; closed-loop cost per sample; "
              "true tracking mm RMS)", "",
              "| system | " + " | ".join(("ours RTI", "ours converged", "CasADi sqpmethod 1 it.", "do-mpc default",
                                           "do-mpc best")) + " |", "|---" * 6 + "|"]
    from mpc.peers import PEERS

    for system, p in peers.items():
        cells = [f"{p[f'{n}_ms']:.2f} ms; {p[f'{n}_cost']:.3g}; {p[f'{n}_true_tracking_rms_mm']:.4f}" for n in PEERS]
        lines.append(f"| {system} | " + " | ".join(cells) + " |")
    if peers:
        lines += ["", "Compiled (the NLP's C built and loaded; else CasADi's virtual machine): " + "; ".join(
            f"{system}: " + ", ".join(f"{n} {p[f'{n}_compiled']}" for n in PEERS if f"{n}_compiled" in p)
            for system, p in peers.items())]
    lines += peer_rerun_lines(details)
    write_text_atomic("\n".join(lines) + "\n", Path(report_dir) / "mpc.md")
    write_json_atomic({"rows": rows, "peers": peers, "tuning": tuning, "details": details,
                       "known_plant": known_plant or {}, "quiet_timing": quiet or {},
                       "targets_measured": targets or []},
                      Path(report_dir) / "mpc.json")


def target_lines(targets: list[dict], known_plant: dict, quiet: dict | None = None) -> list[str]:
    """The markdown of issue 17's targets (:func:`targets_measured`), the known-plant references and the timing
    alone on the machine (:func:`quiet_timing`)."""
    def cell(entry, key, target):
        if key not in entry:
            return "-"
        value = entry[key]
        said = f"{value['median']:.2f} / {value['p90']:.2f}" if isinstance(value, dict) else f"{value:.2f}"
        met = entry.get("met", {}).get(key)
        return said + ("" if met is None else (" (met)" if met else f" (target {target:.3g}: not met)"))

    lines = ["## Targets (issue 17): RTI NMPC on the self-calibrated observer", "",
             "Per-wire ratios, median / 90th percentile over the test wires; the tracking targets apply to the set "
             "points marked; the measurement target to every set point; p99 of estimator plus controller per sample. The "
             "planned bounds are the limits less the back-off (the NMPC's constraints, on its predicted state); a wire "
             f"reaches one when its hottest (most loaded) sample came within {BOUND_BAND_K:g} K ({BOUND_BAND_MPA:g} MPa) "
             "of it or beyond, and is above it when beyond (the back-off is what keeps it below the limit then). The "
             "last column is the tuned PI/PID's on the mapping, which has no temperature or stress limit: what its "
             "tracking took the wires to.",
             "", "| system | set point | tracking / tuned PI/PID on the mapping | tracking / converged NMPC, known "
             "plant | measurement / mapping's | step p99 (ms) | hottest wire K / highest stress MPa | wires reaching the "
             "planned temperature / stress bound | the PI/PID's hottest K / highest MPa |",
             "|---|---|---|---|---|---|---|---|---|"]
    for e in targets:
        if "skipped" in e:
            lines.append(f"| {e['system']} | {e['scenario']} | skipped: {e['skipped']} | | | | | | |")
            continue
        mark = "" if e["tracking_target_applies"] else " (no tracking target)"
        lines.append(f"| {e['system']} | {e['scenario']}{mark} | "
                     f"{cell(e, 'ratio_to_tuned_baseline', TARGETS['ratio_to_tuned_baseline'])} | "
                     f"{cell(e, 'ratio_to_converged_known_plant', TARGETS['ratio_to_converged_known_plant'])} | "
                     f"{cell(e, 'measurement_ratio_to_mapping', TARGETS['measurement_ratio_to_mapping'])} | "
                     f"{cell(e, 'step_ms_p99', TARGETS['step_ms_p99'].get(e['system'], float('nan')))} | "
                     + (f"{e['peak_temperature_K']:.0f} / {e['peak_stress_MPa']:.0f}"
                        + (" (met)" if e["met"]["limits"] else " (a limit exceeded)")
                        if "peak_temperature_K" in e else "not recorded") + " | "
                     + (f"{e['wires_reaching_temperature_bound']} ({e['wires_above_temperature_bound']} above) / "
                        f"{e['wires_reaching_stress_bound']} ({e['wires_above_stress_bound']} above) of {e['wires']}; "
                        f"bounds {e['temperature_bound_K']:.1f} K / {e['stress_bound_MPa']:.0f} MPa"
                        if "wires_reaching_temperature_bound" in e else "not recorded") + " | "
                     + (f"{e['baseline_peak_temperature_K']:.0f} / {e['baseline_peak_stress_MPa']:.0f}"
                        if "baseline_peak_temperature_K" in e else "not recorded") + " |")
    if not targets:
        lines.append("| - | none measured | | | | | | | |")
    lines += ["", "Converged NMPC on a perfectly known plant (the nominal rig, its own model; true state fed back; no "
              "computation delay): true tracking mm RMS.", ""]
    for system, by in known_plant.items():
        lines += [f"- {system}, {sc}: {v['true_tracking_rms_mm']:.4f} mm (settings: "
                  f"{_settings_text(v.get('changes', {}))}; compiled: {v['compiled']}; "
                  f"{v.get('failures', 0)} samples where Ipopt did not converge)" for sc, v in by.items()]
    if not known_plant:
        lines.append("- none run")
    lines += ["", "Estimator plus controller per sample, alone on the machine (the campaign's workers stopped; ms, "
              "median / p99 / max; share of samples over the 2.5 ms period):", ""]
    for system, by in (quiet or {}).items():
        lines += [f"- {system}, {name} ({v['scenario']}, {v['wires']} wires, {v['samples']} samples): "
                  f"{v['median']:.2f} / {v['p99']:.2f} / {v['max']:.2f}, {100 * v['over_period_share']:.2f} %"
                  for name, v in by.items()]
    if not quiet:
        lines.append("- not measured")
    return lines


def retimed_lines(details: dict) -> list[str]:
    """The list items saying when the timing alone on the machine was rerun (:func:`retime`), why, and each round's
    estimator plus controller p99 (median) of the configurations on the self-calibrated observer."""
    lines = []
    for r in details.get("retimed", ()):
        lines.append(f"- rerun alone on the machine ({', '.join(r['systems'])}; `python -m mpc.bench_mpc retime`): "
                     f"{r['note']}")
        for one in r.get("rounds", ()):
            cells = [f"{system} {name} p99 {v['p99']:.2f} ms (median {v['median']:.2f}, over the period "
                     f"{100 * v['over_period_share']:.1f} %)" for system, by in one["quiet_timing"].items()
                     for name, v in by.items() if name.startswith("adaptive/")]
            lines.append(f"  - round {one['round']}, {one['checkout']} ({one['commit']}): " + "; ".join(cells))
    return lines


def row_summary(row: dict) -> dict:
    """A measured row's headline figures (what a rerun records of the row it replaces): true tracking and the time
    per sample (median, p99; ms), the share over the period, the hottest wire (K) and the most loaded (MPa)."""
    wires = row.get("per_wire", {})
    return {"true_tracking_median_mm": row["true_tracking_rms_mm"]["median"],
            "true_tracking_p90_mm": row["true_tracking_rms_mm"]["p90"],
            "step_median_ms": row["step_ms"]["median"], "step_p99_ms": row["step_ms"]["p99"],
            "over_period_share": row["over_period_share"],
            "peak_temperature_K": max(wires.get("peak_temperature_K", [float("nan")])),
            "peak_stress_MPa": max(wires.get("peak_stress_MPa", [float("nan")]))}


def _figure(value: float, spec: str) -> str:
    """``value`` formatted by ``spec``, or "-" where the row did not record it (NaN)."""
    return format(value, spec) if value == value else "-"


def rerun_lines(details: dict, rows: list[dict]) -> list[str]:
    """The list items of each rerun of rows (:func:`rerun_rows`): why, at which commit, a back-off it measured again
    (before -> after), and per row its figures before (the row replaced) and after (the row a later rerun replaced,
    else the row now)."""
    now = {"|".join(row_key(r)): row_summary(r) for r in rows if "skipped" not in r}
    reruns = list(details.get("reruns", ()))
    lines = []
    for number, r in enumerate(reruns):
        how = ("every row run again, tuning included; `python -m mpc.bench_mpc replace`" if r.get("retuned")
               else "`python -m mpc.bench_mpc rerun`")
        lines.append(f"- rows rerun at commit {r['commit']} ({', '.join(r['systems'])}; "
                     f"{how}): {r['note']}. Per row, before -> after: true tracking median "
                     "(p90) mm; time per sample median / p99 ms and the share over the period; hottest K / most "
                     "loaded MPa")
        for system, change in r.get("backoff_remeasured", {}).items():
            was, new = change["before"] or {}, details.get("tuning", {}).get(system, {}).get("backoff") or {}
            later = [x["backoff_remeasured"][system]["before"] for x in reruns[number + 1:]
                     if system in x.get("backoff_remeasured", {})]
            new = later[0] if later else new
            lines.append(f"  - {system} back-off measured again on {change['training_wires']} training wires and the "
                         f"extreme corner: {was.get('temperature_backoff_K', 0.0):.1f} K, "
                         f"{1e-6 * was.get('stress_backoff_Pa', 0.0):.0f} MPa -> {new.get('temperature_backoff_K', 0.0):.1f} K, "
                         f"{1e-6 * new.get('stress_backoff_Pa', 0.0):.0f} MPa "
                         f"({'held on those wires' if new.get('held') else 'did NOT hold on those wires'})")
        for system, change in r.get("nmpc_retuned", {}).items():
            later = [x["nmpc_retuned"][system]["before"] for x in reruns[number + 1:]
                     if system in x.get("nmpc_retuned", {})]
            now_settings = {e: t["changes"] for e, t in details.get("tuning", {}).get(system, {}).get("nmpc", {}).items()}
            new = later[0] if later else now_settings
            rerun_rti = {e for e, c in r.get("configs", ()) if c == "rti"}  # records before session 19 list them all
            cells = [f"on the {e} {_settings_text(was)} -> {_settings_text(new.get(e, {}))}"
                     for e, was in change["before"].items() if e in rerun_rti]
            on = f" at {', '.join(change['scenarios'])}" if change.get("scenarios") else ""
            lines.append(f"  - {system} RTI settings chosen again on {change['training_wires']} training wires{on}: "
                         + "; ".join(cells))
        for key, before in r.get("replaced", {}).items():
            later = [x["replaced"][key] for x in reruns[number + 1:] if key in x.get("replaced", {})]
            after = later[0] if later else now.get(key)
            if after is None:
                continue
            lines.append(
                f"  - {key.replace('|', ' ')}: {before['true_tracking_median_mm']:.3f} ({before['true_tracking_p90_mm']:.3f}) "
                f"-> {after['true_tracking_median_mm']:.3f} ({after['true_tracking_p90_mm']:.3f}); "
                f"{before['step_median_ms']:.2f} / {before['step_p99_ms']:.2f}, {100 * before['over_period_share']:.1f} % "
                f"-> {after['step_median_ms']:.2f} / {after['step_p99_ms']:.2f}, {100 * after['over_period_share']:.1f} %; "
                f"{_figure(before['peak_temperature_K'], '.1f')} / {_figure(before['peak_stress_MPa'], '.0f')} -> "
                f"{_figure(after['peak_temperature_K'], '.1f')} / {_figure(after['peak_stress_MPa'], '.0f')}")
    return lines


def _settings_text(changes: dict) -> str:
    """NMPC settings changes as text ("the defaults" for none)."""
    return ", ".join(f"{k} {v:g}" for k, v in changes.items()) if changes else "the defaults"


def peer_agreement(peers: dict) -> dict:
    """The peers' closed-loop cost ratios per system (the benchmark's agreement figures)."""
    agreement = {}
    for system, p in peers.items():
        agreement[f"{system}: rti_cost_over_converged"] = p["ours_rti_cost"] / p["ours_converged_cost"]
        agreement[f"{system}: sqp1_cost_over_rti"] = p["casadi_sqp1_cost"] / p["ours_rti_cost"]
        agreement[f"{system}: dompc_best_cost_over_converged"] = p["dompc_best_cost"] / p["ours_converged_cost"]
    return agreement


def _details(plan: dict, quick: bool, tuning: dict, began: float) -> dict:
    return {"quick": quick, "train_seed": TRAIN_SEED, "test_seed": TEST_SEED, "tuning": tuning,
            "plan": {k: v for k, v in plan.items() if k != "reductions"},
            "reductions": list(plan.get("reductions", ())), "runtime_s": time.perf_counter() - began,
            "machine": machine_info()}


def run(repeats: int = 1, quick: bool = False, report_dir: str | Path = REPORT_DIR, progress: bool = True,
        test_wires: int | None = None, plan: dict | None = None, systems: tuple[str, ...] | None = None,
        write: bool = True, workers: int = 0, scheduler: str | None = None,
        store: str | Path | None = None) -> MpcBenchResult:
    """The benchmark of the module docstring; ``quick`` for the smoke-test size (reports/ untouched then).

    The full run writes ``report_dir``/mpc.json after every row (``details.partial`` true until the end).
    ``systems``: a part of the plan's systems (:func:`run_parts` runs the parts side by side); ``write=False``
    leaves the report out (a part's JSON is all it writes). ``workers`` / ``scheduler`` / ``store``: the test wires
    as campaign tasks (:func:`closed_loop_rows`; the default, 0 and None, runs everything here as before)."""
    from mpc.peers import peer_rows
    from sma_opt.atomic import write_json_atomic

    began = time.perf_counter()
    plan = plan or (QUICK if quick else FULL)

    def save_partial(rows, tuning):
        if not quick:
            write_json_atomic({"rows": rows, "peers": {}, "tuning": tuning,
                               "details": {**_details(plan, quick, tuning, began), "partial": True}},
                              Path(report_dir) / "mpc.json")

    rows, tuning = closed_loop_rows(quick, test_wires, systems=systems, progress=progress, plan=plan,
                                    on_row=save_partial, workers=workers, scheduler=scheduler, store=store)
    known_scenarios = {s: v for s, v in plan.get("known_plant", {}).items() if s in (systems or plan["systems"])}
    known = known_plant_rows(known_scenarios, plan["duration_s"], plan["calibration_cycles"],
                             plan.get("converged_compile", {}), progress,
                             plan.get("known_plant_changes", {})) if known_scenarios else {}
    from mpc.montecarlo import SELF_CALIBRATING

    timed = tuple(s for s in (systems or plan["systems"]) if s in SELF_CALIBRATING)
    quiet = quiet_timing(timed, plan["quiet_timing_wires"], plan["calibration_cycles"], plan["duration_s"],
                         progress=progress, plan=plan,
                         nmpc_changes={s: rti_changes(tuning.get(s, {}).get("nmpc", {}), tuning.get(s, {}).get("backoff"))
                                       for s in timed}) if plan.get("quiet_timing_wires") and timed else {}
    peer_systems = plan.get("peer_systems", plan["systems"])
    peers = peer_rows(peer_systems, plan["peer_steps"], compile_dompc=plan["compile_dompc"],
                      compile_nlp=plan["compile_peers"], progress=_say if progress else None) if peer_systems else {}
    details = _details(plan, quick, tuning, began)
    result = _bench_result(rows, peers, details, known, quiet)
    if not quick and write:
        write_report(Path(report_dir), rows, peers, tuning, details, known, result.targets_measured, quiet)
    elif not quick:  # a part: its finished rows (details.partial false), for merge_parts
        write_json_atomic({"rows": rows, "peers": peers, "tuning": tuning, "details": details, "known_plant": known,
                           "quiet_timing": quiet, "targets_measured": result.targets_measured},
                          Path(report_dir) / "mpc.json")
    return result


def _bench_result(rows: list[dict], peers: dict, details: dict, known_plant: dict | None = None,
                  quiet: dict | None = None) -> MpcBenchResult:
    """The benchmark's result from its rows and peers: the headline timing, the agreement figures, the targets."""
    agreement = peer_agreement(peers)
    measured = [r for r in rows if "skipped" not in r]
    agreement["max_time_beyond_power_limit_s"] = float(max(r["time_beyond_power_limit_s"] for r in measured))
    agreement["max_over_period_share"] = float(max(r["over_period_share"] for r in measured))
    if peers:
        headline = "opposing" if "opposing" in peers else next(iter(peers))
        p = peers[headline]
        ours_s, baseline_s = p["ours_rti_ms"] * 1e-3, p["dompc_best_ms"] * 1e-3
        baseline = (f"do-mpc 5 at its best (same OCP, Ipopt to 1e-6 warm-started with multipliers, compiled: "
                    f"{p['dompc_best_compiled']}), {headline}, median time per sample against our RTI's")
    else:  # no peers in the plan: our converged NMPC against our RTI, the rows' estimator plus controller time
        timed = {(r["system"], r["controller"]): r["step_ms"]["median"] for r in measured
                 if r["scenario"] == "1.0 Hz" and r["estimator"] == "observer"}
        if not timed:  # a part without the 1.0 Hz sinusoid (the nozzle's): its first set point's rows
            first = measured[0]["scenario"]
            timed = {(r["system"], r["controller"]): r["step_ms"]["median"] for r in measured
                     if r["scenario"] == first and r["estimator"] == "observer"}
        system = "opposing" if ("opposing", "converged") in timed else measured[0]["system"]
        # a part without the RTI on the observer (a plan's configs): no headline timing (NaN; the merged JSON has one)
        ours_s = timed.get((system, "rti"), float("nan")) * 1e-3
        baseline_s = timed.get((system, "converged"), float("nan")) * 1e-3
        baseline = (f"our converged NMPC (Ipopt, compiled), {system}, 1.0 Hz rows: median estimator plus controller "
                    f"time per sample against the RTI's (no peers in this plan)")
    return MpcBenchResult(name="mpc", ours_s=ours_s, baseline=baseline, baseline_s=baseline_s, agreement=agreement,
                          rows=rows, details=details, peers=peers, known_plant=known_plant or {},
                          quiet_timing=quiet or {}, targets_measured=targets_measured(rows, known_plant or {}, quiet))


def _write_result(result: MpcBenchResult, details: dict, path: Path, report_dir: str | Path) -> MpcBenchResult:
    """A maintenance command's end: the report under ``report_dir`` (:func:`write_report`) and the benchmark JSON at
    ``path`` (written whole, then renamed) from ``result`` and ``details``; returns ``result``."""
    from sma_opt.atomic import write_json_atomic

    write_report(Path(report_dir), result.rows, result.peers, details["tuning"], details, result.known_plant,
                 result.targets_measured, result.quiet_timing)
    write_json_atomic(result.to_dict(), path)
    return result


def run_parts(parts: tuple[tuple[str, ...], ...], work_dir: str | Path, plan: dict | None = None,
              peers_from: str | Path | None = None, report_dir: str | Path = REPORT_DIR,
              json_path: str | Path = Path("reports") / "bench" / "mpc.json") -> MpcBenchResult:
    """The full plan with its systems split into ``parts`` run as parallel processes (one core each), merged.

    Each part runs ``python -m mpc.bench_mpc part SYSTEM... DIR`` into its own folder under ``work_dir`` (its
    progress in ``DIR/log.txt``); :func:`merge_parts` then writes ``json_path`` and the report, with the peers
    of ``peers_from`` (a benchmark JSON: the peers are state feedback on the nominal rigs, independent of the
    Monte-Carlo plants) if the plan runs none.
    """
    import subprocess

    plan = plan or FULL
    folders, processes = [], []
    for number, systems in enumerate(parts):
        folder = Path(work_dir) / f"part{number}"
        folder.mkdir(parents=True, exist_ok=True)
        log = open(folder / "log.txt", "w")
        processes.append(subprocess.Popen([sys.executable, "-m", "mpc.bench_mpc", "part", *systems, str(folder)],
                                          stdout=log, stderr=subprocess.STDOUT))
        folders.append(folder)
    codes = [process.wait() for process in processes]
    if any(codes):
        raise RuntimeError(f"parts {[f for f, c in zip(folders, codes) if c]} failed: see their log.txt")
    return merge_parts([f / "mpc.json" for f in folders], plan, peers_from, report_dir, json_path)


def merge_parts(paths: list[Path], plan: dict, peers_from: str | Path | None, report_dir: str | Path,
                json_path: str | Path) -> MpcBenchResult:
    """One benchmark JSON and report from the JSONs of parts of ``plan`` (rows and tunings joined, in the plan's
    order; ``details.parts`` keeps each part's runtime and machine)."""
    import json

    from sma_opt.atomic import write_json_atomic

    loaded = [json.loads(Path(p).read_text()) for p in paths]
    by_key = {}
    for part in loaded:  # a row of a later part replaces the same row of an earlier one (a skipped row never does)
        for r in part["rows"]:
            key = row_key(r)
            if key not in by_key or "skipped" not in r:
                by_key[key] = r
    rows = list(by_key.values())
    stopped = [part for part in loaded if part["details"].get("partial")]
    if stopped:  # a part stopped before its end: the rows it did not reach are written as skipped, and said
        note = "rows not reached: their part of the run was stopped before its end (details.parts)"
        _skip_missing_rows(rows, sorted({r["system"] for part in stopped for r in part["rows"]}), note)
        plan = {**plan, "reductions": (*plan.get("reductions", ()), note)}
    carried = [part["details"]["carried"]["note"] for part in loaded if "carried" in part["details"]]
    if carried:  # parts carried from an earlier run (carry_part): said among the reductions
        plan = {**plan, "reductions": (*plan.get("reductions", ()), *carried)}
    tuning = {}
    for part in loaded:  # per system: a later part's entries beside or over an earlier one's
        for system, entries in part["tuning"].items():
            merged = tuning.setdefault(system, {})
            rejected = merged.get("rejected_wires", []) + [w for w in entries.get("rejected_wires", [])
                                                           if w not in merged.get("rejected_wires", [])]
            merged.update(entries)
            merged["rejected_wires"] = rejected
    known = {k: v for part in loaded for k, v in part.get("known_plant", {}).items()}
    quiet = {k: v for part in loaded for k, v in part.get("quiet_timing", {}).items()}
    _sort_rows(rows, plan["systems"])
    details = {**_details(plan, False, tuning, time.perf_counter()),
               "runtime_s": max(part["details"]["runtime_s"] for part in loaded),
               "parts": [{"systems": sorted({r["system"] for r in part["rows"]}),
                          "runtime_s": part["details"]["runtime_s"], "machine": part["details"]["machine"],
                          "partial": bool(part["details"].get("partial", False)),
                          **({"carried": part["details"]["carried"]} if "carried" in part["details"] else {})}
                         for part in loaded]}
    peers = {}
    if peers_from is not None:
        previous = json.loads(Path(peers_from).read_text())
        peers = previous.get("peers", {})
        details["peers_from"] = {"path": str(peers_from), "peers_added": previous["details"].get("peers_added", [])}
    result = _bench_result(rows, peers, details, known, quiet)
    write_report(Path(report_dir), rows, peers, tuning, details, known, result.targets_measured, quiet)
    write_json_atomic(result.to_dict(), json_path)
    return result


def carry_part(previous_json: str | Path, systems: tuple[str, ...], out_path: str | Path, note: str) -> Path:
    """A part JSON (for :func:`merge_parts`) of ``systems`` from a previous benchmark JSON: its rows, tunings and
    known-plant references of those systems, every configuration it lacks written as skipped (with
    :func:`mpc.montecarlo.skip_reason`, or ``note``), and ``note`` (why they are carried, from which run) in its
    ``details.carried``; :func:`merge_parts` puts that into the reductions."""
    import json

    from sma_opt.atomic import write_json_atomic

    previous = json.loads(Path(previous_json).read_text())
    rows = [r for r in previous["rows"] if r["system"] in systems]
    _skip_missing_rows(rows, systems, note)
    _sort_rows(rows, systems)
    tuning = {k: v for k, v in previous["details"].get("tuning", {}).items() if k in systems}
    parts = [p for p in previous["details"].get("parts", []) if set(p["systems"]) <= set(systems)]
    runtime = max((p["runtime_s"] for p in parts), default=previous["details"].get("runtime_s", 0.0))
    machine = parts[0]["machine"] if parts else previous["details"].get("machine", {})
    part = {"rows": rows, "peers": {}, "tuning": tuning,
            "known_plant": {k: v for k, v in previous.get("known_plant", {}).items() if k in systems},
            "details": {"runtime_s": runtime, "machine": machine, "partial": False,
                        "carried": {"from": str(previous_json), "systems": list(systems), "note": note}}}
    return write_json_atomic(part, out_path)


def rerun_peers(json_path: str | Path, systems: tuple[str, ...], note: str, steps: int | None = None,
                compiled: bool = True, report_dir: str | Path = REPORT_DIR, progress: bool = True,
                dompc_compiled: bool | None = None) -> MpcBenchResult:
    """Run the peers of ``systems`` (:func:`mpc.peers.peer_rows`, ``steps`` per run: default the plan's
    ``peer_steps``; ``compiled``: every NLP compiled where it builds, the peers at their best) again into a benchmark
    JSON.

    The peers are state feedback on the nominal rigs, independent of the test wires, so the rows are kept; ``peers``,
    the agreement figures, the headline timing (do-mpc at its best against our RTI) and the report are rewritten;
    ``details.peer_reruns`` records ``note``, the commit, what each peer measured before (median ms, closed-loop cost,
    true tracking, compiled), the runtime and the machine; the reduction saying the peers were carried from an earlier
    JSON is replaced by one naming this rerun. ``dompc_compiled`` (default ``compiled``): do-mpc at its best with its
    own compiled NLP (do-mpc's ``compile_nlp`` expands the NLP; on the nozzle gcc had not built it after 14 minutes
    and 10.6 GB), recorded and said where it differs from ``compiled``."""
    from mpc.peers import PEERS, peer_rows

    path = Path(json_path)
    data = json.loads(path.read_text())
    details = data["details"]
    steps = int(details["plan"].get("peer_steps", 400) if steps is None else steps)
    if steps < 8:
        raise ValueError(f"rerun_peers: steps must be at least 8 (the RMS window needs a run), got {steps}")
    began = time.perf_counter()
    dompc_compiled = compiled if dompc_compiled is None else bool(dompc_compiled)
    fresh = peer_rows(systems, steps, compile_dompc=dompc_compiled, compile_nlp=compiled,
                      progress=_say if progress else None)
    old = data.get("peers", {})
    replaced = {s: {n: {k: old[s].get(f"{n}_{k}") for k in ("ms", "cost", "true_tracking_rms_mm", "compiled")}
                    for n in PEERS} for s in systems if s in old}
    peers = {**old, **fresh}
    commit = _commit_of(Path(__file__).resolve().parents[1])
    details.setdefault("peer_reruns", []).append({
        "systems": list(systems), "note": note, "commit": commit, "steps": steps, "compiled": compiled,
        "dompc_compiled": dompc_compiled, "replaced": replaced, "runtime_s": time.perf_counter() - began, "machine": machine_info()})
    kept = [r for r in details.get("reductions", []) if not r.startswith(PEERS_CARRIED_PREFIX)]
    carried = [s for s in peers if s not in systems]
    kept.append(f"peers of {', '.join(systems)} rerun at commit {commit} ({note}; {steps} steps, "
                f"{_peer_build_text(compiled, dompc_compiled)}; details.peer_reruns)"
                + (f"; those of {', '.join(f'{s} {_peers_source(details, s)}' for s in carried)}" if carried else ""))
    details["reductions"] = kept
    result = _bench_result(data["rows"], peers, details, data.get("known_plant", {}), data.get("quiet_timing", {}))
    return _write_result(result, details, path, report_dir)


def _peer_build_text(compiled: bool, dompc_compiled: bool) -> str:
    """How a peers rerun built its NLPs, in words."""
    if compiled == dompc_compiled:
        return "compiled where it builds" if compiled else "uncompiled"
    return ("compiled where it builds, do-mpc at its best uncompiled" if compiled
            else "uncompiled but do-mpc at its best, compiled")


def _peers_source(details: dict, system: str) -> str:
    """Where the peers of ``system`` a rerun keeps come from: the last earlier rerun that ran them, else the JSON the
    campaign carried them from."""
    for r in reversed(details.get("peer_reruns", ())[:-1]):
        if system in r["systems"]:
            return f"carried from the rerun at commit {r['commit']}"
    return "carried (details.peers_from)"


def peer_rerun_lines(details: dict) -> list[str]:
    """The list items of each rerun of the peers (:func:`rerun_peers`): why, at which commit, and per peer what it
    measured before (median ms per sample, closed-loop cost, true tracking mm, compiled)."""
    lines = []
    for r in details.get("peer_reruns", ()):
        lines += ["", f"- peers rerun at commit {r['commit']} ({', '.join(r['systems'])}; {r['steps']} steps, "
                      f"{_peer_build_text(r['compiled'], r.get('dompc_compiled', r['compiled']))}; "
                      f"{r['runtime_s'] / 60:.0f} min): "
                      f"{r['note']}. Before (median ms; cost; true tracking mm; compiled):"]
        for system, by in r["replaced"].items():
            lines.append(f"  - {system}: " + "; ".join(
                f"{n} {v['ms']:.2f} ms, {v['cost']:.3g}, {v['true_tracking_rms_mm']:.4f}, {v['compiled']}"
                for n, v in by.items() if v["ms"] is not None))
    return lines


def time_checkout(checkout: Path, systems: tuple[str, ...], wires: int, cycles: int, duration_s: float,
                  scenario: str | dict[str, str], changes: dict, progress: bool = True) -> tuple[str, dict]:
    """``(commit, quiet_timing)`` of the code in ``checkout`` (a git working tree): :func:`quiet_timing` run there in
    a process of its own (its own imports, its own compiled kernels)."""
    import json
    import os
    import subprocess
    import tempfile

    commit = _commit_of(checkout)
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "quiet.json"
        script = ("import json; from mpc.bench_mpc import quiet_timing; "
                  f"json.dump(quiet_timing({systems!r}, {wires!r}, {cycles!r}, {duration_s!r}, scenario={scenario!r}, "
                  f"progress={progress!r}, nmpc_changes={changes!r}), open({str(out)!r}, 'w'))")
        subprocess.run([sys.executable, "-c", script], cwd=checkout, check=True,
                       env={**os.environ, "PYTHONPATH": str(checkout)})
        return commit, json.loads(out.read_text())


def retime(json_path: str | Path, systems: tuple[str, ...], note: str, report_dir: str | Path = REPORT_DIR,
           progress: bool = True, baseline: str | Path | None = None, rounds: int = 1) -> MpcBenchResult:
    """Rerun the timing alone on the machine (:func:`quiet_timing`) of ``systems`` into a benchmark JSON.

    For code that changed the time per sample and nothing else the rows measure: the same configurations, wires,
    calibration and set point as the JSON's timing; ``quiet_timing``,
    ``targets_measured`` and the report are rewritten, the RTIs run with the rows' settings (:func:`rti_changes` of
    ``details.tuning``), the rows are kept (their ``step_ms`` were measured beside the
    other worker, by the code that ran them) and ``details.retimed`` records ``note``, every round, the runtime and
    the machine. ``baseline``: another checkout (the code before) timed the same way in alternating rounds, baseline
    first (``rounds`` of each, every one in a process of its own), so the comparison shares the machine's state of
    the day; the JSON keeps this checkout's last round. Run it alone on the machine."""
    import json

    if rounds < 1:
        raise ValueError(f"retime: rounds must be at least 1, got {rounds}")
    path = Path(json_path)
    data = json.loads(path.read_text())
    details, plan = data["details"], data["details"]["plan"]
    old = data.get("quiet_timing", {})
    unknown = [s for s in systems if s not in old]
    if unknown:
        raise ValueError(f"retime: {json_path} has no quiet timing of {', '.join(unknown)} to rerun "
                         f"(it has: {', '.join(old) or 'none'})")
    tuning = details.get("tuning", {})  # the rows' RTI settings now (a rerun may have changed the back-off since)
    changes = {s: rti_changes(tuning.get(s, {}).get("nmpc", {}), tuning.get(s, {}).get("backoff")) for s in systems}
    scenario = {s: next(iter(old[s].values()))["scenario"] for s in systems}  # each system's, as timed before
    here = Path(__file__).resolve().parents[1]
    checkouts = ([("baseline", Path(baseline).resolve())] if baseline is not None else []) + [("ours", here)]
    began, done = time.perf_counter(), []
    for number in range(rounds):
        for label, checkout in checkouts:
            if progress:
                _say(f"retime round {number + 1}/{rounds}: {label} ({checkout})")
            commit, timed = time_checkout(checkout, tuple(systems), plan["quiet_timing_wires"],
                                          plan["calibration_cycles"], plan["duration_s"], scenario, changes, progress)
            done.append({"round": number + 1, "checkout": label, "commit": commit, "quiet_timing": timed})
    quiet = [r for r in done if r["checkout"] == "ours"][-1]["quiet_timing"]
    merged = {**old, **quiet}
    details.setdefault("retimed", []).append({"systems": list(systems), "note": note, "rounds": done,
                                              "runtime_s": time.perf_counter() - began, "machine": machine_info()})
    return _write_result(_bench_result(data["rows"], data.get("peers", {}), details, data.get("known_plant", {}),
                                       merged), details, path, report_dir)


def rerun_known_plant(json_path: str | Path, systems: tuple[str, ...], note: str, changes: dict | None = None,
                      report_dir: str | Path = REPORT_DIR, progress: bool = True) -> MpcBenchResult:
    """Run the converged NMPC on the perfectly known plant (:func:`known_plant_rows`) of ``systems`` again into a
    benchmark JSON, on the set points of its plan's ``known_plant``, with ``changes`` (system -> the converged NMPC's
    settings changes; default: the plan's ``known_plant_changes``, else :data:`KNOWN_PLANT_CHANGES`).

    For a reference whose settings change (its grid, say): ``known_plant``, ``targets_measured`` and the report are
    rewritten, the plan records the settings, and ``details.known_plant_reruns`` records ``note``, the commit, the
    references replaced (their true tracking and settings), the runtime and the machine. The rows are kept (the
    reference is the nominal rig's, independent of the test wires and of the machine's load)."""
    path = Path(json_path)
    data = json.loads(path.read_text())
    details, plan = data["details"], data["details"]["plan"]
    scenarios = plan.get("known_plant", KNOWN_PLANT_SCENARIOS)
    unknown = [s for s in systems if s not in scenarios]
    if unknown:
        raise ValueError(f"rerun_known_plant: {json_path}'s plan has no known-plant set points of "
                         f"{', '.join(unknown)} (it has: {', '.join(scenarios) or 'none'})")
    chosen = dict(plan.get("known_plant_changes", KNOWN_PLANT_CHANGES))
    chosen.update(changes or {})
    from mpc.montecarlo import nmpc_settings

    for system in systems:  # a name or value the system cannot take fails here, before any run
        nmpc_settings(system, chosen.get(system))
    began = time.perf_counter()
    known = known_plant_rows({s: tuple(scenarios[s]) for s in systems}, plan["duration_s"], plan["calibration_cycles"],
                             plan.get("converged_compile", {}), progress, chosen)
    old = data.get("known_plant", {})
    replaced = {s: {sc: {"true_tracking_rms_mm": v["true_tracking_rms_mm"], "changes": v.get("changes", {}),
                         "failures": v.get("failures", 0)} for sc, v in old.get(s, {}).items()} for s in systems}
    merged = {**old, **known}
    plan["known_plant_changes"] = {**plan.get("known_plant_changes", {}), **{s: chosen.get(s, {}) for s in systems}}
    details.setdefault("known_plant_reruns", []).append({
        "systems": list(systems), "note": note, "commit": _commit_of(Path(__file__).resolve().parents[1]),
        "replaced": replaced, "runtime_s": time.perf_counter() - began, "machine": machine_info()})
    result = _bench_result(data["rows"], data.get("peers", {}), details, merged, data.get("quiet_timing", {}))
    return _write_result(result, details, path, report_dir)


def known_plant_rerun_lines(details: dict, known_plant: dict) -> list[str]:
    """The list items of each rerun of the known-plant references (:func:`rerun_known_plant`): why, at which commit,
    and per set point the true tracking and settings before -> after (the reference a later rerun replaced, else the
    one now)."""
    reruns = list(details.get("known_plant_reruns", ()))
    lines = []
    for number, r in enumerate(reruns):
        lines.append(f"- known-plant references rerun at commit {r['commit']} ({', '.join(r['systems'])}; "
                     f"`python -m mpc.bench_mpc known`): {r['note']}. Per set point, before -> after: true tracking "
                     "mm RMS (the converged NMPC's settings)")
        for system, by in r["replaced"].items():
            for scenario, before in by.items():
                later = [x["replaced"][system][scenario] for x in reruns[number + 1:]
                         if scenario in x["replaced"].get(system, {})]
                after = later[0] if later else known_plant.get(system, {}).get(scenario)
                if after is None:
                    continue
                lines.append(f"  - {system} {scenario}: {before['true_tracking_rms_mm']:.4f} "
                             f"({_settings_text(before.get('changes', {}))}) -> {after['true_tracking_rms_mm']:.4f} "
                             f"({_settings_text(after.get('changes', {}))})")
    return lines


def rerun_rows(json_path: str | Path, systems: tuple[str, ...], configs: tuple[tuple[str, str], ...], note: str,
               report_dir: str | Path = REPORT_DIR, progress: bool = True, workers: int = 0,
               store: str | Path | None = None, backoff_wires: int | None = None,
               nmpc_wires: int | None = None, backoff: dict | None = None,
               added_candidates: list[dict] | None = None,
               nmpc_scenarios: tuple[str, ...] | None = None) -> MpcBenchResult:
    """Rerun the rows of ``configs`` ((estimator, controller) pairs) of ``systems`` into a benchmark JSON, every set
    point, on the same test wires (the JSON's plan: seed, wires, plants, calibration, durations), with the gains, RTI
    settings and back-off of the run they replace (``details.tuning``, carried: nothing is retuned).

    For a change of the code that moves those rows and not the tuning's inputs (a controller default, say). The rows
    replace the JSON's rows of the same keys; ``details.reruns`` records ``note``, the commit, the rows, the runtime
    and the machine, and ``details.reductions`` says which rows ran at which commit with carried tuning. ``workers``:
    the test wires as campaign tasks on a local cluster of that many processes (``store``: their results folder).

    ``backoff_wires`` (1 to 30): the RTI's back-off on the self-calibrated observer measured again first, on that many
    training wires and the extreme corner (:func:`backoff_for`, with the carried RTI settings), for a change that moves
    how close the plans go to the limits; the rerun record keeps the back-off it replaces.

    ``nmpc_wires`` (1 to 30): the RTI's settings on the estimators of ``configs`` chosen again first
    (:func:`mpc.montecarlo.tune_nmpc`, the plan's candidates and tuning set points) on that many training wires (the
    first of the training draw; the gains stay carried), for a choice that fewer wires made badly; before a
    back-off measured again, which then uses them. The rerun record keeps the settings it replaces.

    ``added_candidates`` (only with ``nmpc_wires``): RTI settings changes tried beside the carried choice's
    candidates (:func:`retune_candidates`; each a dict of :data:`mpc.montecarlo.NMPC_SETTING_CHANGES`).
    ``nmpc_scenarios`` (only with ``nmpc_wires``): the set points the choice is made on (default the plan's,
    :func:`nmpc_tuning_scenarios`; on several, :func:`mpc.montecarlo.tune_nmpc`'s geometric mean).

    ``backoff``: how that back-off is measured, plan entries of :data:`BACKOFF_OPTIONS` (``backoff_rounds``,
    ``backoff_margin_K``, ``backoff_margin_Pa``; only with ``backoff_wires``); the result records its margins."""
    import json

    from mpc import montecarlo as mc

    path = Path(json_path)
    data = json.loads(path.read_text())
    details = data["details"]
    unknown = [c for c in configs if tuple(c) not in mc.CONFIGS]
    untuned = [s for s in systems if s not in details.get("tuning", {})]
    if unknown or untuned:
        raise ValueError(f"rerun_rows: configs must be of {mc.CONFIGS} (got {unknown}) and systems tuned in "
                         f"{json_path} (untuned: {untuned})")
    if backoff_wires is not None and not (isinstance(backoff_wires, int) and 1 <= backoff_wires <= 30):
        raise ValueError(f"rerun_rows backoff_wires must be an integer in [1, 30] training wires, got {backoff_wires!r}")
    plan = {**details["plan"], "configs": [list(c) for c in configs],
            "carried_tuning": {s: details["tuning"][s] for s in systems}}
    if nmpc_wires is not None and not (isinstance(nmpc_wires, int) and 1 <= nmpc_wires <= 30):
        raise ValueError(f"rerun_rows nmpc_wires must be an integer in [1, 30] training wires, got {nmpc_wires!r}")
    if backoff and backoff_wires is None:
        raise ValueError("rerun_rows backoff options need backoff_wires (the back-off is only measured again with them)")
    unknown_options = sorted(set(backoff or {}) - set(BACKOFF_OPTIONS))
    if unknown_options:
        raise ValueError(f"rerun_rows backoff options must be of {', '.join(BACKOFF_OPTIONS)}, got {unknown_options}")
    if backoff_wires is not None:
        plan.update(remeasure_backoff=True, backoff_train_wires=backoff_wires, **(backoff or {}))
    if nmpc_wires is not None:
        if not any(c[1] == "rti" for c in configs):
            raise ValueError("rerun_rows nmpc_wires: no RTI row among the configs to choose the settings for")
        plan.update(retune_nmpc=True, nmpc_train_wires=nmpc_wires)
    if added_candidates:
        if nmpc_wires is None:
            raise ValueError("rerun_rows added_candidates need nmpc_wires (the settings are only chosen again with them)")
        for changes in added_candidates:  # a name or value a system cannot take fails here, before any run
            if not isinstance(changes, dict):
                raise ValueError(f"rerun_rows added_candidates must be settings changes (objects), got {changes!r}")
            for system in systems:
                mc.nmpc_settings(system, changes)
        plan["added_nmpc_candidates"] = [dict(c) for c in added_candidates]
    if nmpc_scenarios:
        if nmpc_wires is None:
            raise ValueError("rerun_rows nmpc_scenarios need nmpc_wires (the settings are only chosen again with them)")
        plan["nmpc_tuning_scenarios"] = tuple(nmpc_scenarios)
        for system in systems:  # a set point a system does not have fails here, before any run
            nmpc_tuning_scenarios(plan, system)
    old_backoffs = {s: details["tuning"][s].get("backoff") for s in systems}
    old_nmpc = {s: details["tuning"][s].get("nmpc", {}) for s in systems}
    began = time.perf_counter()
    rows, tuning = closed_loop_rows(plan=plan, systems=tuple(systems), progress=progress, workers=workers,
                                    store=store)
    fresh = {row_key(r): r for r in rows if (r["estimator"], r["controller"]) in {tuple(c) for c in configs}}
    replaced = [r for r in data["rows"] if row_key(r) in fresh]
    merged = [fresh.pop(row_key(r), r) for r in data["rows"]]
    merged += list(fresh.values())
    _sort_rows(merged, details["plan"]["systems"])
    commit = _commit_of(Path(__file__).resolve().parents[1])
    remeasured, retuned = {}, {}
    rerun_rti = {e for e, c in configs if c == "rti"}  # the estimators whose RTI settings are chosen again
    for system in systems:  # rejected test wires may be new; the carried tuning is the same but a remeasured back-off
        details["tuning"][system]["rejected_wires"] = tuning[system]["rejected_wires"]
        if backoff_wires is not None and tuning[system].get("backoff") is not None:
            details["tuning"][system]["backoff"] = tuning[system]["backoff"]
            remeasured[system] = {"before": old_backoffs[system], "training_wires": backoff_wires}
        if nmpc_wires is not None:
            retuned[system] = {"before": {e: old_nmpc[system][e]["changes"] for e in tuning[system].get("nmpc", {})
                                          if e in old_nmpc[system] and e in rerun_rti},
                               "training_wires": nmpc_wires,
                               "scenarios": list(nmpc_tuning_scenarios(plan, system)),
                               **({"added_candidates": plan["added_nmpc_candidates"]} if added_candidates else {})}
            details["tuning"][system]["nmpc"] = tuning[system].get("nmpc", {})
    names = ", ".join(f"{c} on the {e}" for e, c in configs)
    _append_rerun(details, systems, configs, note, commit, time.perf_counter() - began, machine_info(), replaced,
                  **({"backoff_remeasured": remeasured} if remeasured else {}),
                  **({"nmpc_retuned": retuned} if retuned else {}))
    kept = [f"the RTI settings chosen again on {nmpc_wires} training wires ({', '.join(retuned)}) at "
            f"{', '.join(next(iter(retuned.values()))['scenarios'])}"] if retuned else []
    kept += [f"the back-off measured again on {backoff_wires} training wires and the extreme corner "
             f"({', '.join(remeasured)})"] if remeasured else []
    kept = ("gains carried; " + "; ".join(kept) if retuned else "gains and RTI settings carried; " + "; ".join(kept)) \
        if kept else "gains, RTI settings and back-off not remeasured"
    details["reductions"] = list(details.get("reductions", ())) + [
        f"{', '.join(systems)}: the rows of the {names} rerun at commit {commit} ({note}), with the tuning of the run "
        f"they replace ({kept})"]
    result = _bench_result(merged, data.get("peers", {}), details, data.get("known_plant", {}),
                           data.get("quiet_timing", {}))
    return _write_result(result, details, path, report_dir)


def _append_rerun(details: dict, systems, configs, note: str, commit: str, runtime_s: float, machine: dict,
                  replaced_rows: list[dict], **extra) -> None:
    """Append a rerun's record to ``details.reruns`` (:func:`rerun_rows`, :func:`splice_system`): systems,
    configurations, note, commit, runtime, machine, the headline figures of the measured rows it replaced
    (:func:`row_summary`, keyed ``system|set point|estimator|controller``) and ``extra``."""
    details.setdefault("reruns", []).append({
        "systems": list(systems), "configs": [list(c) for c in configs], "note": note, "commit": commit,
        "runtime_s": runtime_s, "machine": machine,
        "replaced": {"|".join(row_key(r)): row_summary(r) for r in replaced_rows if "skipped" not in r}, **extra})


#: Plan entries a system's replacement (:func:`replace_system`) must share with the JSON it goes into: the same test
#: wires, plants, calibration and set-point durations.
SAME_WIRES_KEYS = ("test_wires", "duration_s", "calibration_cycles", "polycrystal")


def replace_system(json_path: str | Path, system: str, note: str, report_dir: str | Path = REPORT_DIR,
                   progress: bool = True, workers: int = 0, store: str | Path | None = None,
                   work_dir: str | Path | None = None, amend: tuple[tuple[str, str | None], ...] = ()
                   ) -> MpcBenchResult:
    """Every row of ``system`` run again with the current code on :data:`FULL`'s plan, tuning included (gains, RTI
    settings and back-off on the training wires; its quiet timing and known-plant references), spliced into a
    benchmark JSON (:func:`splice_system`): that system's rows, tuning, quiet timing and known-plant entries replace
    the JSON's, the other systems' stay as they are.

    For a change that moves every row of a system and its tuning (the nozzle's self-calibration: every rig then
    starts after the hot hold). :data:`FULL` must give the system the same test wires as the JSON's plan
    (:data:`SAME_WIRES_KEYS`); ``amend`` is checked against the JSON before the run. ``workers``/``store``: the test
    wires as campaign tasks (:func:`run`); ``work_dir``: where the system's own run writes its JSON (default a
    temporary folder; kept there, it can be spliced again with :func:`splice_system`)."""
    import json
    import tempfile

    data = json.loads(Path(json_path).read_text())
    _check_replacement(data, str(json_path), system)
    _amended_reductions(list(data["details"].get("reductions", ())), amend)  # fails before the run, not after it
    began = time.perf_counter()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(work_dir) if work_dir is not None else Path(scratch)
        run(plan=FULL, systems=(system,), report_dir=folder, write=False, progress=progress, workers=workers,
            store=store)
        return splice_system(json_path, folder / "mpc.json", system, note, report_dir, amend,
                             runtime_s=time.perf_counter() - began)


def _check_replacement(data: dict, source: str, system: str) -> None:
    """That ``system`` is one of the benchmark JSON ``data``'s and :data:`FULL` gives it the same test wires."""
    from mpc import montecarlo as mc

    plan = data["details"]["plan"]
    if system not in plan["systems"] or system not in mc.SCENARIOS:
        raise ValueError(f"replace_system: '{system}' is not a system of {source} ({', '.join(plan['systems'])})")
    differ = [k for k in SAME_WIRES_KEYS if _per_system(FULL, k, system, None) != _per_system(plan, k, system, None)]
    if differ:
        raise ValueError(f"replace_system: FULL's plan and {source}'s differ for {system} in {differ}: the rows "
                         "would not be on the same test wires")


def _amended_reductions(lines: list, amend: tuple[tuple[str, str | None], ...]) -> list[dict]:
    """``amend``'s changes of the reduction ``lines`` (in place; a dropped line becomes None): each ``(start, text)``
    must match exactly one line; returns ``[{"was", "now"}]``."""
    amended = []
    for start, text in amend:
        found = [i for i, line in enumerate(lines) if line is not None and line.startswith(start)]
        if len(found) != 1:
            raise ValueError(f"replace_system: {len(found)} reduction lines start with {start!r} (need exactly one)")
        amended.append({"was": lines[found[0]], "now": text})
        lines[found[0]] = text
    return amended


def splice_system(json_path: str | Path, part_json: str | Path, system: str, note: str,
                  report_dir: str | Path = REPORT_DIR, amend: tuple[tuple[str, str | None], ...] = (),
                  commit: str | None = None, runtime_s: float | None = None) -> MpcBenchResult:
    """The rows, tuning, quiet timing and known-plant entries of ``system`` from a part JSON (:func:`run` with
    ``systems=(system,)``, ``write=False``) in place of a benchmark JSON's, read as it is now.

    ``details.reruns`` records it as a rerun of every configuration (``retuned`` true; ``note``, ``commit``, default
    this checkout's (pass the commit that ran the part when splicing later), ``runtime_s``, default the part's, the
    machine and the replaced rows' figures, which the report lists before -> after), and ``details.reductions`` says
    so; ``amend`` as :func:`replace_system`'s, each change recorded."""
    import json

    from mpc import montecarlo as mc

    path = Path(json_path)
    data, part = json.loads(path.read_text()), json.loads(Path(part_json).read_text())
    _check_replacement(data, str(json_path), system)
    if {r["system"] for r in part["rows"]} != {system} or part["details"].get("partial"):
        raise ValueError(f"splice_system: {part_json} is not a finished run of {system} alone")
    details = data["details"]
    lines = list(details.get("reductions", ()))
    amended = _amended_reductions(lines, amend)
    replaced = [r for r in data["rows"] if r["system"] == system]
    rows = [r for r in data["rows"] if r["system"] != system] + list(part["rows"])
    _sort_rows(rows, details["plan"]["systems"])
    details["tuning"][system] = part["tuning"][system]
    _splice_plan_entry(details["plan"], part["details"].get("plan", {}), "set_points", system, "nominal")
    known, quiet = dict(data.get("known_plant", {})), dict(data.get("quiet_timing", {}))
    for merged, new in ((known, part.get("known_plant", {})), (quiet, part.get("quiet_timing", {}))):
        merged.pop(system, None)
        merged.update({k: v for k, v in new.items() if k == system})
    commit = commit or _commit_of(Path(__file__).resolve().parents[1])
    _append_rerun(details, (system,), mc.CONFIGS, note, commit,
                  part["details"]["runtime_s"] if runtime_s is None else runtime_s,
                  part["details"].get("machine", machine_info()), replaced, retuned=True,
                  **({"amended_reductions": amended} if amended else {}))
    details["reductions"] = [line for line in lines if line is not None] + [
        f"{system}: every row run again at commit {commit} ({note}), on the same test wires, its PI/PID gains, RTI "
        "settings and back-off tuned again on its training wires (mpc.bench_mpc.FULL's plan)"]
    result = _bench_result(rows, data.get("peers", {}), details, known, quiet)
    return _write_result(result, details, path, report_dir)


def _splice_plan_entry(plan: dict, part_plan: dict, key: str, system: str, default) -> None:
    """``plan``'s ``key`` for ``system`` set to the part plan's (the entry then one value per system where the systems
    differ): what a spliced system's rows ran with."""
    systems = plan["systems"]
    per = {s: _per_system(plan, key, s, default) for s in systems}
    per[system] = _per_system(part_plan, key, system, default)
    values = set(per.values())
    plan[key] = values.pop() if len(values) == 1 else per


def finish_partial(partial_json: str | Path, json_path: str | Path, note: str) -> MpcBenchResult:
    """A stopped full run's benchmark JSON from its partial rows (``report_dir``/mpc.json): rows not reached written
    as skipped with ``note``, which also goes into ``details.reductions``; ``details.partial`` stays true."""
    import json

    from sma_opt.atomic import write_json_atomic

    data = json.loads(Path(partial_json).read_text())
    rows, details = data["rows"], data["details"]
    _skip_missing_rows(rows, details["plan"]["systems"], note)
    _sort_rows(rows, details["plan"]["systems"])
    details["reductions"] = list(details.get("reductions", ())) + [note]
    measured = [r for r in rows if "skipped" not in r]
    timed = {(r["system"], r["controller"]): r["step_ms"]["median"] for r in measured
                 if r["scenario"] == "1.0 Hz" and r["estimator"] == "observer"}
    with_rti = [s for s, c in timed if c == "rti"]
    system = "opposing" if ("opposing", "converged") in timed else (
        "single_spring" if ("single_spring", "converged") in timed else with_rti[0])
    result = MpcBenchResult(
        name="mpc", ours_s=timed[(system, "rti")] * 1e-3,
        baseline=f"our converged NMPC (Ipopt), {system}, 1.0 Hz rows: median estimator plus controller time per "
                 f"sample against the RTI's (no peers in this plan)",
        baseline_s=timed.get((system, "converged"), float("nan")) * 1e-3,
        agreement={"max_time_beyond_power_limit_s": float(max(r["time_beyond_power_limit_s"] for r in measured)),
                   "max_over_period_share": float(max(r["over_period_share"] for r in measured))},
        rows=rows, details=details, peers=data.get("peers", {}), known_plant=data.get("known_plant", {}),
        targets_measured=targets_measured(rows, data.get("known_plant", {})))
    write_json_atomic(result.to_dict(), json_path)
    return result


def main(argv: list[str] | None = None) -> None:
    """``python -m mpc.bench_mpc part|retime|known|rerun|replace|splice ...``: the maintenance commands of the committed benchmark."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m mpc.bench_mpc", description=main.__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    part = commands.add_parser("part", help="one part of the full plan into DIR (run_parts)")
    part.add_argument("systems", nargs="+", metavar="SYSTEM")
    part.add_argument("dir", metavar="DIR")
    again = commands.add_parser("retime", help="the timing alone on the machine rerun into JSON (retime)")
    again.add_argument("json", metavar="JSON")
    again.add_argument("note", metavar="NOTE")
    again.add_argument("systems", nargs="+", metavar="SYSTEM")
    again.add_argument("--baseline", default=None, help="a checkout of the code before, timed in alternating rounds")
    again.add_argument("--rounds", type=int, default=1, help="rounds of each checkout (default 1)")
    reference = commands.add_parser("known", help="the converged NMPC on the known plant rerun into JSON "
                                                  "(rerun_known_plant)")
    reference.add_argument("json", metavar="JSON")
    reference.add_argument("note", metavar="NOTE")
    reference.add_argument("systems", nargs="+", metavar="SYSTEM")
    reference.add_argument("--changes", default=None, metavar="JSON",
                           help="the converged NMPC's settings changes, as JSON (default: the plan's "
                                "known_plant_changes, else KNOWN_PLANT_CHANGES)")
    peers = commands.add_parser("peers", help="the peers (state feedback on the nominal rigs) rerun into JSON "
                                              "(rerun_peers)")
    peers.add_argument("json", metavar="JSON")
    peers.add_argument("note", metavar="NOTE")
    peers.add_argument("systems", nargs="+", metavar="SYSTEM", choices=("single_spring", "opposing", "nozzle"))
    peers.add_argument("--steps", type=int, default=None, help="control steps per peer run (default: the plan's)")
    peers.add_argument("--uncompiled", action="store_true",
                       help="every NLP in CasADi's virtual machine (default: compiled where it builds)")
    peers.add_argument("--dompc-uncompiled", action="store_true",
                       help="do-mpc at its best without its own compiled NLP (the others as --uncompiled says)")
    rows = commands.add_parser("rerun", help="rows of some configurations rerun with the JSON's tuning (rerun_rows)")
    rows.add_argument("json", metavar="JSON")
    rows.add_argument("note", metavar="NOTE")
    rows.add_argument("configs", metavar="ESTIMATOR/CONTROLLER[,...]")
    rows.add_argument("systems", nargs="+", metavar="SYSTEM")
    rows.add_argument("--workers", type=int, default=0, help="a local cluster of this many processes (default 0: here)")
    rows.add_argument("--store", default=None, help="the campaign's results folder (a rerun skips finished wires)")
    rows.add_argument("--backoff-wires", type=int, default=None, metavar="N",
                      help="measure the RTI's back-off again first, on N training wires and the extreme corner")
    rows.add_argument("--backoff-margin-mpa", type=float, default=None, metavar="MPA",
                      help="with --backoff-wires: the stress margin every rig's peak must keep (default 10 MPa)")
    rows.add_argument("--backoff-margin-k", type=float, default=None, metavar="K",
                      help="with --backoff-wires: the temperature margin every rig's peak must keep (default 2 K)")
    rows.add_argument("--backoff-rounds", type=int, default=None, metavar="N",
                      help="with --backoff-wires: rounds of the measurement at most (default 4)")
    rows.add_argument("--nmpc-wires", type=int, default=None, metavar="N",
                      help="choose the RTI's settings again first (the plan's candidates), on N training wires")
    rows.add_argument("--nmpc-scenarios", nargs="+", default=None, metavar="SET_POINT",
                      help="with --nmpc-wires: the set points the settings are chosen on (default the plan's)")
    rows.add_argument("--add-candidate", action="append", default=[], metavar="JSON",
                      help='with --nmpc-wires: an RTI settings candidate tried beside them, as JSON '
                           '(e.g. \'{"fine_intervals": 10, "fine_interval_s": 0.01}\'; repeatable)')
    whole = commands.add_parser("replace", help="every row of a system run again, tuning included (replace_system)")
    whole.add_argument("json", metavar="JSON")
    whole.add_argument("note", metavar="NOTE")
    whole.add_argument("system", metavar="SYSTEM")
    whole.add_argument("--workers", type=int, default=0, help="a local cluster of this many processes (default 0: here)")
    whole.add_argument("--store", default=None, help="the campaign's results folder (a rerun skips finished wires)")
    whole.add_argument("--work-dir", default=None, help="where the system's own run writes its JSON")
    joined = commands.add_parser("splice", help="a system's part JSON spliced into JSON (splice_system)")
    joined.add_argument("json", metavar="JSON")
    joined.add_argument("part", metavar="PART_JSON")
    joined.add_argument("system", metavar="SYSTEM")
    joined.add_argument("note", metavar="NOTE")
    joined.add_argument("--commit", default=None, help="the commit that ran the part (default this checkout's)")
    for sub in (whole, joined):
        sub.add_argument("--amend", nargs=2, action="append", default=[], metavar=("START", "TEXT"),
                         help="the reduction line starting with START becomes TEXT (repeatable)")
        sub.add_argument("--drop", action="append", default=[], metavar="START",
                         help="the reduction line starting with START is dropped (repeatable)")
    args = parser.parse_args(argv)
    amend = tuple((start, text) for start, text in getattr(args, "amend", ())) + tuple(
        (start, None) for start in getattr(args, "drop", ()))
    if args.command == "splice":
        splice_system(args.json, args.part, args.system, args.note, amend=amend, commit=args.commit)
    elif args.command == "replace":
        replace_system(args.json, args.system, args.note, workers=args.workers, store=args.store,
                       work_dir=args.work_dir, amend=amend)
    elif args.command == "part":
        run(systems=tuple(args.systems), report_dir=args.dir, write=False)
    elif args.command == "peers":
        rerun_peers(args.json, tuple(args.systems), args.note, steps=args.steps, compiled=not args.uncompiled,
                    **({"dompc_compiled": False} if args.dompc_uncompiled else {}))
    elif args.command == "known":
        given = json.loads(args.changes) if args.changes is not None else None
        if given is not None and not isinstance(given, dict):
            raise SystemExit(f"--changes must be a JSON object of settings changes, got {args.changes!r}")
        rerun_known_plant(args.json, tuple(args.systems), args.note,
                          changes=None if given is None else {s: given for s in args.systems})
    elif args.command == "retime":
        retime(args.json, tuple(args.systems), args.note, baseline=args.baseline, rounds=args.rounds)
    else:
        pairs = tuple(tuple(c.split("/")) for c in args.configs.split(","))
        options = {"backoff_margin_Pa": None if args.backoff_margin_mpa is None else 1e6 * args.backoff_margin_mpa,
                   "backoff_margin_K": args.backoff_margin_k, "backoff_rounds": args.backoff_rounds}
        rerun_rows(args.json, tuple(args.systems), pairs, args.note, workers=args.workers, store=args.store,
                   backoff_wires=args.backoff_wires, nmpc_wires=args.nmpc_wires,
                   backoff={k: v for k, v in options.items() if v is not None},
                   added_candidates=[json.loads(c) for c in args.add_candidate] or None,
                   nmpc_scenarios=tuple(args.nmpc_scenarios) if args.nmpc_scenarios else None)


if __name__ == "__main__":
    main()
