"""Rerunning some rows of a committed benchmark JSON with its tuning carried (mpc.bench_mpc.rerun_rows)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mpc import bench_mpc
from mpc import montecarlo as mc
from mpc.harness import ClosedLoopResult

ROOT = Path(__file__).resolve().parents[2]


def _result(offset_m: float) -> ClosedLoopResult:
    t = np.arange(400) / 400.0
    true = np.full(400, offset_m)
    return ClosedLoopResult(t, np.zeros(400), true + 1e-5, true, np.full(400, 0.2), np.zeros(400),
                            np.full(400, 1e-3), (0.1, 0.3))


def test_carried_tuning_calibrates_only_test_wires_and_hands_its_settings_and_backoff_to_the_rti(monkeypatch):
    """With ``carried_tuning`` nothing is tuned or measured on training wires: only the test seed is calibrated, and
    the RTI gets the carried settings with the carried back-off (rti_changes of the carried entries)."""
    carried = {"mapping": {"kp": 1.0, "ki": 2.0, "kd": 0.0, "cost": 0.1},
               "adaptive": {"kp": 3.0, "ki": 4.0, "kd": 0.5, "cost": 0.2},
               "nmpc": {"adaptive": {"changes": {"power_change_scale_W": 0.5}}},
               "backoff": {"temperature_backoff_K": 7.0, "stress_backoff_Pa": 2e7, "held": True, "rounds": []},
               "rejected_wires": [{"seed": 1, "index": 4, "why": "no stroke"}]}
    seeds, handed = [], []

    def fake_rigs(system, n, seed, *args, **kwargs):
        seeds.append((seed, n))
        return [f"rig{k}" for k in range(n)], [{"seed": seed, "index": 99, "why": "no stroke"}]

    def forbidden(*args, **kwargs):
        raise AssertionError("a carried tuning must not tune or measure anything")

    def fake_controller(rig, task, estimator, controller, tuned, shared, changes):
        handed.append((estimator, controller, tuned, changes))
        return object()

    monkeypatch.setattr(bench_mpc, "calibrated_rigs", fake_rigs)
    for name in ("tune", "tune_nmpc"):
        monkeypatch.setattr(mc, name, forbidden)
    monkeypatch.setattr(bench_mpc, "backoff_for", forbidden)
    monkeypatch.setattr(mc, "controller_for", fake_controller)
    monkeypatch.setattr(mc, "run_one", lambda *a, **k: _result(2e-4))
    plan = {**bench_mpc.FULL, "systems": ("single_spring", "opposing"), "test_wires": 3, "scenarios": ("1.0 Hz",),
            "configs": [("adaptive", "rti"), ("mapping", "pid")],
            "carried_tuning": {"single_spring": carried, "opposing": carried}}
    rows, tuning = bench_mpc.closed_loop_rows(plan=plan, progress=False)
    assert seeds == [(bench_mpc.TEST_SEED, 3)] * 2
    # the plan's configurations on every system (a loop variable once took their name: the second system ran none)
    assert sorted((r["system"], r["estimator"], r["controller"]) for r in rows) == [
        (s, e, c) for s in ("opposing", "single_spring") for e, c in (("adaptive", "rti"), ("mapping", "pid"))]
    rows = [r for r in rows if r["system"] == "opposing"]
    expected = {"power_change_scale_W": 0.5, "temperature_backoff_K": 7.0, "stress_backoff_Pa": 2e7}
    rti = next(r for r in rows if r["controller"] == "rti")
    assert rti["nmpc_settings"] == expected and rti["wires"] == 3
    assert rti["true_tracking_rms_mm"]["median"] == pytest.approx(0.2)
    assert {h[3]["adaptive"]["temperature_backoff_K"] for h in handed} == {7.0}
    assert handed[0][2]["mapping"] == (1.0, 2.0, 0.0)  # the carried gains reach the PI/PID
    assert next(r for r in rows if r["controller"] == "pid")["gains"] == [1.0, 2.0, 0.0]
    assert tuning["opposing"]["backoff"] == carried["backoff"]
    assert tuning["opposing"]["rejected_wires"] == [carried["rejected_wires"][0],
                                                    {"seed": 2, "index": 99, "why": "no stroke"}]


def test_a_remeasured_backoff_runs_on_training_wires_with_the_carried_settings_and_reaches_the_rti(monkeypatch):
    """``remeasure_backoff``: the training seed is calibrated (``backoff_train_wires`` wires), the back-off measured
    with the carried RTI settings (not retuned), and the RTI of the rows gets the new back-off, not the carried one."""
    from mpc.backoff import BackoffResult

    carried = {"mapping": {"kp": 1.0, "ki": 2.0, "kd": 0.0, "cost": 0.1},
               "nmpc": {"adaptive": {"changes": {"power_change_scale_W": 0.5}}},
               "backoff": {"temperature_backoff_K": 7.0, "stress_backoff_Pa": 2e7, "held": True, "rounds": []}}
    seeds, measured, handed = [], [], []

    def fake_rigs(system, n, seed, *args, **kwargs):
        seeds.append((seed, n))
        return [f"{seed}-rig{k}" for k in range(n)], []

    def fake_backoff(system, task, train, spread, cycles, scenarios, duration, changes, delay, progress, options=None):
        measured.append((list(train), changes))
        return BackoffResult(15.0, 5e7, True, [])

    def forbidden(*args, **kwargs):
        raise AssertionError("a carried tuning must not retune")

    monkeypatch.setattr(bench_mpc, "calibrated_rigs", fake_rigs)
    for name in ("tune", "tune_nmpc"):
        monkeypatch.setattr(mc, name, forbidden)
    monkeypatch.setattr(bench_mpc, "backoff_for", fake_backoff)
    monkeypatch.setattr(mc, "controller_for", lambda rig, task, e, c, tuned, shared, changes:
                        handed.append(changes) or object())
    monkeypatch.setattr(mc, "run_one", lambda *a, **k: _result(2e-4))
    plan = {**bench_mpc.FULL, "systems": ("opposing",), "test_wires": 2, "scenarios": ("1.0 Hz",),
            "configs": [("adaptive", "rti")], "carried_tuning": {"opposing": carried},
            "remeasure_backoff": True, "backoff_train_wires": 4}
    rows, tuning = bench_mpc.closed_loop_rows(plan=plan, progress=False)
    assert seeds == [(bench_mpc.TRAIN_SEED, 4), (bench_mpc.TEST_SEED, 2)]
    assert measured == [([f"{bench_mpc.TRAIN_SEED}-rig{k}" for k in range(4)], {"power_change_scale_W": 0.5})]
    assert {h["adaptive"]["temperature_backoff_K"] for h in handed} == {15.0}
    assert rows[0]["nmpc_settings"] == {"power_change_scale_W": 0.5, "temperature_backoff_K": 15.0,
                                        "stress_backoff_Pa": 5e7}
    assert tuning["opposing"]["backoff"]["temperature_backoff_K"] == 15.0
    assert carried["backoff"]["temperature_backoff_K"] == 7.0  # the carried entry itself is not changed


def test_retuned_rti_settings_are_chosen_on_the_asked_training_wires_and_reach_the_rows_and_the_backoff(monkeypatch):
    """``retune_nmpc``: the training seed is calibrated for the larger of ``nmpc_train_wires`` and the back-off's wires,
    the RTI's settings are chosen on the first ``nmpc_train_wires`` of them for the estimators of the rerun's RTI rows
    (the gains carried, not retuned), the back-off measured again with the new settings, and the rows get both."""
    from mpc.backoff import BackoffResult

    carried = {"mapping": {"kp": 1.0, "ki": 2.0, "kd": 0.0, "cost": 0.1},
               "nmpc": {"adaptive": {"changes": {}}, "observer": {"changes": {"power_change_scale_W": 0.5}}},
               "backoff": {"temperature_backoff_K": 7.0, "stress_backoff_Pa": 2e7, "held": True, "rounds": []}}
    seeds, chosen, measured, handed = [], [], [], []

    def fake_rigs(system, n, seed, *args, **kwargs):
        seeds.append((seed, n))
        return [f"{seed}-rig{k}" for k in range(n)], []

    def fake_tune_nmpc(task, rigs, estimator, candidates, scenarios, duration, delay):
        chosen.append((estimator, list(rigs), len(candidates)))
        assert tuple(scenarios) == bench_mpc.FULL["nmpc_tuning_scenarios"]["opposing"]  # the plan's, not the gains'
        return {"changes": {"power_change_scale_W": 0.5}, "cost": 0.1, "evaluations": []}

    def fake_backoff(system, task, train, spread, cycles, scenarios, duration, changes, delay, progress, options=None):
        measured.append((list(train), changes))
        return BackoffResult(15.0, 5e7, True, [])

    def forbidden(*args, **kwargs):
        raise AssertionError("the gains are carried")

    monkeypatch.setattr(bench_mpc, "calibrated_rigs", fake_rigs)
    monkeypatch.setattr(mc, "tune", forbidden)
    monkeypatch.setattr(mc, "tune_nmpc", fake_tune_nmpc)
    monkeypatch.setattr(bench_mpc, "backoff_for", fake_backoff)
    monkeypatch.setattr(mc, "controller_for", lambda rig, task, e, c, tuned, shared, changes:
                        handed.append(changes) or object())
    monkeypatch.setattr(mc, "run_one", lambda *a, **k: _result(2e-4))
    plan = {**bench_mpc.FULL, "systems": ("opposing",), "test_wires": 2, "scenarios": ("1.0 Hz",),
            "configs": [("adaptive", "rti")], "carried_tuning": {"opposing": carried},
            "remeasure_backoff": True, "backoff_train_wires": 8, "retune_nmpc": True, "nmpc_train_wires": 6}
    rows, tuning = bench_mpc.closed_loop_rows(plan=plan, progress=False)
    assert seeds == [(bench_mpc.TRAIN_SEED, 8), (bench_mpc.TEST_SEED, 2)]
    train = [f"{bench_mpc.TRAIN_SEED}-rig{k}" for k in range(8)]
    assert chosen == [("adaptive", train[:6], len(bench_mpc.SYSTEM_NMPC_CANDIDATES["opposing"]))]  # the rerun rows' estimator
    assert measured == [(train, {"power_change_scale_W": 0.5})]
    assert rows[0]["nmpc_settings"] == {"power_change_scale_W": 0.5, "temperature_backoff_K": 15.0,
                                        "stress_backoff_Pa": 5e7}
    assert tuning["opposing"]["nmpc"]["adaptive"]["training_wires"] == 6
    assert tuning["opposing"]["nmpc"]["observer"] == carried["nmpc"]["observer"]  # not rerun: kept
    assert carried["nmpc"]["adaptive"]["changes"] == {}  # the carried entry itself is not changed
    plan.update(backoff_train_wires=4)  # fewer back-off wires than the choice's: the draw is the choice's
    seeds.clear(), chosen.clear(), measured.clear()
    bench_mpc.closed_loop_rows(plan=plan, progress=False)
    assert seeds[0] == (bench_mpc.TRAIN_SEED, 6) and len(chosen[0][1]) == 6 and len(measured[0][0]) == 4


def test_a_rerun_chooses_again_among_the_candidates_the_carried_choice_tried():
    """The same candidates on more wires: those of the carried choice's evaluations, else the plan's; none is an
    error (the committed JSON's plan records no candidates: a silent choice among nothing kept the old settings)."""
    tried = {"nmpc": {"adaptive": {"changes": {}, "evaluations": [{"changes": {}, "cost": 0.1},
                                                                  {"changes": {"power_change_scale_W": 0.5}, "cost": 0.2}]}}}
    assert bench_mpc.retune_candidates({"nmpc_candidates": None}, "nozzle", tried, "adaptive") == [
        {}, {"power_change_scale_W": 0.5}]
    assert bench_mpc.retune_candidates(bench_mpc.FULL, "nozzle", {}, "adaptive") == list(bench_mpc.NMPC_CANDIDATES)
    with pytest.raises(ValueError, match="no RTI settings candidates for the adaptive"):
        bench_mpc.retune_candidates({"nmpc_candidates": None}, "nozzle", {"nmpc": {}}, "adaptive")
    committed = json.loads((ROOT / "reports" / "bench" / "mpc.json").read_text())["details"]
    assert len(bench_mpc.retune_candidates(committed["plan"], "nozzle", committed["tuning"]["nozzle"], "adaptive")) == 4
    # a rerun's added candidates come after the tried ones, each once
    added = {"nmpc_candidates": None, "added_nmpc_candidates": [{"power_change_scale_W": 0.5}, {"fine_intervals": 10},
                                                                {"fine_intervals": 10}]}
    assert bench_mpc.retune_candidates(added, "nozzle", tried, "adaptive") == [
        {}, {"power_change_scale_W": 0.5}, {"fine_intervals": 10}]


def test_rerun_rows_with_nmpc_wires_records_the_settings_it_replaces(tmp_path, monkeypatch):
    path = tmp_path / "mpc.json"
    shutil.copy(ROOT / "reports" / "bench" / "mpc.json", path)
    before = json.loads(path.read_text())
    asked = {}
    new_nmpc = {**before["details"]["tuning"]["nozzle"]["nmpc"],
                "adaptive": {"changes": {"power_change_scale_W": 0.5}, "cost": 0.05, "evaluations": [],
                             "training_wires": 6}}

    def fake_rows(plan=None, systems=None, progress=True, workers=0, store=None):
        asked.update(plan=plan)
        rows = [{"system": "nozzle", "scenario": sc, "estimator": "adaptive", "controller": "rti",
                 **mc.summarise([_result(1e-5)] * 30), "wall_s": 1.0} for sc in mc.SCENARIOS["nozzle"]]
        return rows, {"nozzle": {**before["details"]["tuning"]["nozzle"], "nmpc": new_nmpc, "rejected_wires": []}}

    monkeypatch.setattr(bench_mpc, "closed_loop_rows", fake_rows)
    bench_mpc.rerun_rows(path, ("nozzle",), (("adaptive", "rti"),), "lost circles", report_dir=tmp_path / "r",
                         progress=False, nmpc_wires=6)
    after = json.loads(path.read_text())
    assert asked["plan"]["retune_nmpc"] is True and asked["plan"]["nmpc_train_wires"] == 6
    assert after["details"]["tuning"]["nozzle"]["nmpc"] == new_nmpc
    old = {e: t["changes"] for e, t in before["details"]["tuning"]["nozzle"]["nmpc"].items()}
    # only the estimator whose RTI was chosen again: the observer's settings are carried, not "before -> after"
    assert after["details"]["reruns"][-1]["nmpc_retuned"] == {"nozzle": {"before": {"adaptive": old["adaptive"]},
                                                                          "training_wires": 6,
                                                                          "scenarios": ["circle"]}}
    assert "gains carried; the RTI settings chosen again on 6 training wires (nozzle)" in \
        after["details"]["reductions"][-1]
    report = (tmp_path / "r" / "mpc.md").read_text()
    assert "  - nozzle RTI settings chosen again on 6 training wires: " in report
    assert f"on the adaptive {bench_mpc._settings_text(old['adaptive'])} -> power_change_scale_W 0.5" in report
    assert "on the observer" not in report.split("  - nozzle RTI settings chosen again")[-1].split("\n")[0]
    bench_mpc.rerun_rows(path, ("nozzle",), (("adaptive", "rti"),), "more", report_dir=tmp_path / "r", progress=False,
                         nmpc_wires=6, added_candidates=[{"power_change_scale_W": 0.3}])
    assert asked["plan"]["added_nmpc_candidates"] == [{"power_change_scale_W": 0.3}]
    again = json.loads(path.read_text())["details"]["reruns"][-1]["nmpc_retuned"]["nozzle"]
    assert again["added_candidates"] == [{"power_change_scale_W": 0.3}]
    bench_mpc.rerun_rows(path, ("nozzle",), (("adaptive", "rti"),), "both", report_dir=tmp_path / "r", progress=False,
                         nmpc_wires=6, nmpc_scenarios=("Mercedes star", "circle"))
    assert asked["plan"]["nmpc_tuning_scenarios"] == ("Mercedes star", "circle")
    again = json.loads(path.read_text())["details"]["reruns"][-1]["nmpc_retuned"]["nozzle"]
    assert again["scenarios"] == ["Mercedes star", "circle"]
    for bad, why in (({"nmpc_wires": 0}, "nmpc_wires must be an integer in \\[1, 30\\]"),
                     ({"nmpc_wires": 6, "configs": (("adaptive", "pid"),)}, "no RTI row"),
                     ({"added_candidates": [{"fine_intervals": 10}]}, "added_candidates need nmpc_wires"),
                     ({"nmpc_wires": 6, "added_candidates": [{"horizon": 40}]}, "cannot be changed"),
                     ({"nmpc_wires": 6, "added_candidates": [5]}, "must be settings changes"),
                     ({"nmpc_scenarios": ("circle",)}, "nmpc_scenarios need nmpc_wires"),
                     ({"nmpc_wires": 6, "nmpc_scenarios": ("2.0 Hz",)}, "are not nozzle's"),
                     ({"nmpc_wires": 6, "added_candidates": [{"fine_intervals": 10.5}]}, "must be a whole number"),
                     ({"nmpc_wires": 6, "added_candidates": [{"fine_intervals": 4, "fine_interval_s": 0.2}]},
                      "fine_interval_s must be shorter than interval_s")):
        configs = bad.pop("configs", (("adaptive", "rti"),))
        with pytest.raises(ValueError, match=why):
            bench_mpc.rerun_rows(path, ("nozzle",), configs, "x", **bad)


def test_rerun_rows_with_backoff_wires_replaces_the_backoff_and_keeps_the_one_before(tmp_path, monkeypatch):
    path = tmp_path / "mpc.json"
    shutil.copy(ROOT / "reports" / "bench" / "mpc.json", path)
    before = json.loads(path.read_text())
    asked = {}
    new_backoff = {"temperature_backoff_K": 20.0, "stress_backoff_Pa": 6e7, "held": True, "rounds": []}

    def fake_rows(plan=None, systems=None, progress=True, workers=0, store=None):
        asked.update(plan=plan)
        rows = [{"system": "opposing", "scenario": sc, "estimator": "adaptive", "controller": "rti",
                 **mc.summarise([_result(1e-5)] * 30), "wall_s": 1.0} for sc in mc.SCENARIOS["opposing"]]
        return rows, {"opposing": {**before["details"]["tuning"]["opposing"], "backoff": new_backoff,
                                   "rejected_wires": []}}

    monkeypatch.setattr(bench_mpc, "closed_loop_rows", fake_rows)
    bench_mpc.rerun_rows(path, ("opposing",), (("adaptive", "rti"),), "limits", report_dir=tmp_path / "r",
                         progress=False, backoff_wires=8)
    after = json.loads(path.read_text())
    assert asked["plan"]["remeasure_backoff"] is True and asked["plan"]["backoff_train_wires"] == 8
    assert after["details"]["tuning"]["opposing"]["backoff"] == new_backoff
    rerun = after["details"]["reruns"][-1]
    assert rerun["backoff_remeasured"] == {"opposing": {"before": before["details"]["tuning"]["opposing"]["backoff"],
                                                        "training_wires": 8}}
    assert "back-off measured again on 8 training wires" in after["details"]["reductions"][-1]
    old = before["details"]["tuning"]["opposing"]["backoff"]
    report = (tmp_path / "r" / "mpc.md").read_text()
    assert (f"  - opposing back-off measured again on 8 training wires and the extreme corner: "
            f"{old['temperature_backoff_K']:.1f} K, {1e-6 * old['stress_backoff_Pa']:.0f} MPa -> 20.0 K, 60 MPa "
            "(held on those wires)") in report
    with pytest.raises(ValueError, match="backoff_wires must be an integer in \\[1, 30\\]"):
        bench_mpc.rerun_rows(path, ("opposing",), (("adaptive", "rti"),), "x", backoff_wires=0)
    bench_mpc.rerun_rows(path, ("opposing",), (("adaptive", "rti"),), "wider margin", report_dir=tmp_path / "r",
                         progress=False, backoff_wires=8, backoff={"backoff_margin_Pa": 20e6, "backoff_rounds": 6})
    assert asked["plan"]["backoff_margin_Pa"] == 20e6 and asked["plan"]["backoff_rounds"] == 6
    assert bench_mpc.backoff_options(asked["plan"], "opposing") == {"margin_Pa": 20e6, "rounds": 6}
    with pytest.raises(ValueError, match="backoff options need backoff_wires"):
        bench_mpc.rerun_rows(path, ("opposing",), (("adaptive", "rti"),), "x", backoff={"backoff_rounds": 6})
    with pytest.raises(ValueError, match="backoff options must be of"):
        bench_mpc.rerun_rows(path, ("opposing",), (("adaptive", "rti"),), "x", backoff_wires=8,
                             backoff={"margin": 1.0})


def test_the_back_off_measurement_takes_the_plans_margins_and_rounds(monkeypatch):
    # the plan's entries reach mpc.backoff.measure_backoff (a per-system dict too); absent, its defaults
    import mpc.backoff

    seen = []
    monkeypatch.setattr(mpc.backoff, "measure_backoff", lambda run_round, say=None, **options: seen.append(options))
    monkeypatch.setattr(mc, "prepare_rig", lambda *a, **k: (_ for _ in ()).throw(ValueError("no stroke")))
    plan = {"backoff_margin_Pa": {"opposing": 25e6}, "backoff_rounds": 6}
    for options in (bench_mpc.backoff_options(plan, "opposing"), bench_mpc.backoff_options({}, "opposing")):
        bench_mpc.backoff_for("opposing", None, [], None, 2, ("1.0 Hz",), 2.0, {}, True, False, options)
    assert seen == [{"margin_Pa": 25e6, "rounds": 6}, {}]
    assert bench_mpc.backoff_options(plan, "single_spring") == {"rounds": 6}


def test_an_earlier_rerun_reads_after_as_the_row_the_next_rerun_replaced():
    """Two reruns of one row: the first's "after" is what the second replaced, not the row now."""
    def summary(mm):
        return {"true_tracking_median_mm": mm, "true_tracking_p90_mm": mm, "step_median_ms": 1.0, "step_p99_ms": 2.0,
                "over_period_share": 0.0, "peak_temperature_K": 400.0, "peak_stress_MPa": 500.0}
    key = "opposing|Step|adaptive|rti"
    def backoff(kelvin):
        return {"opposing": {"before": {"temperature_backoff_K": kelvin, "stress_backoff_Pa": 1e7, "held": True},
                             "training_wires": 8}}
    details = {"reruns": [{"commit": "a", "systems": ["opposing"], "note": "first", "replaced": {key: summary(0.3)},
                           "backoff_remeasured": backoff(1.0)},
                          {"commit": "b", "systems": ["opposing"], "note": "second", "replaced": {key: summary(0.2)},
                           "backoff_remeasured": backoff(2.0)}],
               "tuning": {"opposing": {"backoff": {"temperature_backoff_K": 3.0, "stress_backoff_Pa": 1e7,
                                                   "held": False}}}}
    row = {"system": "opposing", "scenario": "Step", "estimator": "adaptive", "controller": "rti",
           **mc.summarise([_result(1e-4)] * 3)}
    lines = bench_mpc.rerun_lines(details, [row])
    rows = [x for x in lines if x.startswith("  - opposing Step")]
    assert rows[0].startswith("  - opposing Step adaptive rti: 0.300 (0.300) -> 0.200 (0.200); ")
    assert rows[1].startswith("  - opposing Step adaptive rti: 0.200 (0.200) -> 0.100 (0.100); ")
    measured = [x for x in lines if x.startswith("  - opposing back-off")]
    assert [x.split(": ", 1)[1] for x in measured] == ["1.0 K, 10 MPa -> 2.0 K, 10 MPa (held on those wires)",
                                                      "2.0 K, 10 MPa -> 3.0 K, 10 MPa (did NOT hold on those wires)"]


def test_rerun_rows_replaces_only_its_rows_with_the_committed_tuning_and_says_so(tmp_path, monkeypatch):
    path = tmp_path / "mpc.json"
    shutil.copy(ROOT / "reports" / "bench" / "mpc.json", path)
    before = json.loads(path.read_text())
    asked = {}

    def fake_rows(plan=None, systems=None, progress=True, workers=0, store=None):
        asked.update(plan=plan, systems=systems)
        rows = [{"system": "opposing", "scenario": sc, "estimator": "adaptive", "controller": "rti",
                 **mc.summarise([_result(1e-5)] * 30), "wall_s": 1.0}
                for sc in mc.SCENARIOS["opposing"]]
        rows.append({"system": "opposing", "scenario": "1.0 Hz", "estimator": "mapping", "controller": "pid",
                     "wires": 0, "skipped": "not in this plan"})
        return rows, {"opposing": {**before["details"]["tuning"]["opposing"], "rejected_wires": []}}

    monkeypatch.setattr(bench_mpc, "closed_loop_rows", fake_rows)
    result = bench_mpc.rerun_rows(path, ("opposing",), (("adaptive", "rti"),), "a test", report_dir=tmp_path / "r",
                                  progress=False)
    after = json.loads(path.read_text())
    assert asked["systems"] == ("opposing",) and asked["plan"]["configs"] == [["adaptive", "rti"]]
    assert asked["plan"]["carried_tuning"] == {"opposing": before["details"]["tuning"]["opposing"]}
    assert asked["plan"]["test_wires"] == before["details"]["plan"]["test_wires"]
    key = lambda r: (r["system"], r["scenario"], r["estimator"], r["controller"])  # noqa: E731
    old, new = {key(r): r for r in before["rows"]}, {key(r): r for r in after["rows"]}
    assert old.keys() == new.keys()
    for k, row in new.items():
        if k[0] == "opposing" and k[2:] == ("adaptive", "rti"):
            assert row["true_tracking_rms_mm"]["median"] == pytest.approx(0.01)
        else:
            assert row == old[k]  # the mapping's skipped row of the rerun never replaces the measured one
    entry = next(e for e in after["targets_measured"] if e["system"] == "opposing" and e["scenario"] == "1.0 Hz")
    pid = old[("opposing", "1.0 Hz", "mapping", "pid")]["per_wire"]["true_tracking_rms_mm"]
    assert entry["ratio_to_tuned_baseline"]["median"] == pytest.approx(np.median(0.01 / np.array(pid)))
    rerun = after["details"]["reruns"][-1]
    assert rerun["note"] == "a test" and rerun["configs"] == [["adaptive", "rti"]] and rerun["systems"] == ["opposing"]
    assert after["details"]["reductions"][-1].startswith("opposing: the rows of the rti on the adaptive rerun at commit")
    before_step = old[("opposing", "Step", "adaptive", "rti")]
    assert rerun["replaced"]["opposing|Step|adaptive|rti"] == bench_mpc.row_summary(before_step)
    assert set(rerun["replaced"]) == {f"opposing|{sc}|adaptive|rti" for sc in mc.SCENARIOS["opposing"]}
    report = (tmp_path / "r" / "mpc.md").read_text()
    assert "a test" in report
    line = [x for x in report.splitlines() if x.startswith("  - opposing Step adaptive rti: ")][-1]  # this rerun's
    assert line.startswith(f"  - opposing Step adaptive rti: {before_step['true_tracking_rms_mm']['median']:.3f} "
                           f"({before_step['true_tracking_rms_mm']['p90']:.3f}) -> 0.010 (0.010); ")
    assert result.rows == after["rows"]
    with pytest.raises(ValueError, match="configs must be of"):
        bench_mpc.rerun_rows(path, ("opposing",), (("adaptive", "mpc"),), "x", report_dir=tmp_path / "r")


def test_the_command_line_hands_each_subcommand_its_arguments(monkeypatch):
    called = []
    monkeypatch.setattr(bench_mpc, "rerun_rows", lambda *a, **k: called.append(("rerun", a, k)))
    monkeypatch.setattr(bench_mpc, "retime", lambda *a, **k: called.append(("retime", a, k)))
    monkeypatch.setattr(bench_mpc, "run", lambda **k: called.append(("part", (), k)))
    bench_mpc.main(["rerun", "b.json", "why", "observer/rti,adaptive/rti", "single_spring", "opposing", "--workers", "2"])
    bench_mpc.main(["retime", "b.json", "why", "opposing", "--baseline", "old", "--rounds", "3"])
    bench_mpc.main(["part", "single_spring", "opposing", "out"])
    assert called == [
        ("rerun", ("b.json", ("single_spring", "opposing"), (("observer", "rti"), ("adaptive", "rti")), "why"),
         {"workers": 2, "store": None, "backoff_wires": None, "nmpc_wires": None, "backoff": {},
          "added_candidates": None, "nmpc_scenarios": None}),
        ("retime", ("b.json", ("opposing",), "why"), {"baseline": "old", "rounds": 3}),
        ("part", (), {"systems": ("single_spring", "opposing"), "report_dir": "out", "write": False})]
    called.clear()
    bench_mpc.main(["rerun", "b.json", "why", "adaptive/rti", "opposing", "--backoff-wires", "8", "--nmpc-wires", "6"])
    assert called[0][2]["backoff_wires"] == 8 and called[0][2]["nmpc_wires"] == 6
    called.clear()
    bench_mpc.main(["rerun", "b.json", "why", "adaptive/rti", "opposing", "--backoff-wires", "10",
                    "--backoff-margin-mpa", "20", "--backoff-rounds", "6"])
    assert called[0][2]["backoff"] == {"backoff_margin_Pa": 20e6, "backoff_rounds": 6}
    called.clear()
    bench_mpc.main(["rerun", "b.json", "why", "adaptive/rti", "single_spring", "--nmpc-wires", "3", "--add-candidate",
                    '{"fine_intervals": 10, "fine_interval_s": 0.01}', "--add-candidate", '{"power_weight": 0.01}'])
    assert called[0][2]["added_candidates"] == [{"fine_intervals": 10, "fine_interval_s": 0.01}, {"power_weight": 0.01}]
    called.clear()
    bench_mpc.main(["rerun", "b.json", "why", "adaptive/rti", "opposing", "--nmpc-wires", "3", "--nmpc-scenarios",
                    "1.0 Hz", "2.0 Hz", "Step"])
    assert called[0][2]["nmpc_scenarios"] == ("1.0 Hz", "2.0 Hz", "Step")
    monkeypatch.setattr(bench_mpc, "replace_system", lambda *a, **k: called.append(("replace", a, k)))
    called.clear()
    bench_mpc.main(["replace", "b.json", "why", "nozzle", "--workers", "2", "--amend", "no self", "new text",
                    "--drop", "old line"])
    assert called == [("replace", ("b.json", "nozzle", "why"),
                       {"workers": 2, "store": None, "work_dir": None,
                        "amend": (("no self", "new text"), ("old line", None))})]
    monkeypatch.setattr(bench_mpc, "splice_system", lambda *a, **k: called.append(("splice", a, k)))
    called.clear()
    bench_mpc.main(["splice", "b.json", "part.json", "nozzle", "why", "--commit", "abc", "--drop", "old line"])
    assert called == [("splice", ("b.json", "part.json", "nozzle", "why"),
                       {"amend": (("old line", None),), "commit": "abc"})]
    with pytest.raises(SystemExit):
        bench_mpc.main(["rerun", "b.json"])


def _fake_system_run(system: str, mm: float, calls: dict):
    """A stand-in for :func:`mpc.bench_mpc.run` on one system: every configuration's row at ``mm``, a tuning, a quiet
    timing; records its arguments in ``calls``."""
    def fake_run(plan=None, systems=None, report_dir=None, write=True, progress=True, workers=0, store=None, **kw):
        calls.update(plan=plan, systems=systems, write=write, workers=workers, store=store)
        rows = []
        for scenario in mc.SCENARIOS[system]:
            for estimator, controller in mc.CONFIGS:
                if controller == "converged":
                    rows.append({"system": system, "scenario": scenario, "estimator": estimator,
                                 "controller": controller, "wires": 0, "skipped": "no converged NMPC"})
                    continue
                rows.append({"system": system, "scenario": scenario, "estimator": estimator, "controller": controller,
                             **mc.summarise([_result(mm if estimator == "adaptive" else 2 * mm)] * 30), "wall_s": 1.0})
        tuning = {system: {"mapping": {"kp": 1.0, "ki": 2.0, "kd": 0.0, "cost": 0.1, "evaluations": 12},
                           "rejected_wires": []}}
        quiet = {system: {"adaptive/rti": {"median": 1.0, "p99": 2.0, "max": 3.0, "over_period_share": 0.0,
                                           "samples": 10, "wires": 3, "scenario": "circle"}}}
        details = {"tuning": tuning, "runtime_s": 42.0, "machine": {"cpus": 2}}
        result = bench_mpc._bench_result(rows, {}, details, {}, quiet)
        if not write:  # a part: its JSON in report_dir, as run() writes it
            (Path(report_dir) / "mpc.json").write_text(json.dumps(
                {"rows": rows, "peers": {}, "tuning": tuning, "details": details, "known_plant": {},
                 "quiet_timing": quiet, "targets_measured": result.targets_measured}))
        return result
    return fake_run


def test_replace_system_splices_one_systems_rows_tuning_and_timing_and_says_so(tmp_path, monkeypatch):
    path = tmp_path / "mpc.json"
    shutil.copy(ROOT / "reports" / "bench" / "mpc.json", path)
    before = json.loads(path.read_text())
    calls = {}
    fake = _fake_system_run("nozzle", 1e-4, calls)

    def run_while_another_rerun_writes(**kwargs):  # a rerun of another system finishing meanwhile: kept
        meanwhile = json.loads(path.read_text())
        meanwhile["rows"][0]["wall_s"] = 123.0
        path.write_text(json.dumps(meanwhile))
        return fake(**kwargs)

    monkeypatch.setattr(bench_mpc, "run", run_while_another_rerun_writes)
    stale = next(line for line in before["details"]["reductions"] if "nozzle" in line)
    result = bench_mpc.replace_system(path, "nozzle", "self-calibrated", report_dir=tmp_path / "r", progress=False,
                                      workers=2, amend=((stale[:30], None),))
    after = json.loads(path.read_text())
    assert calls["plan"] is bench_mpc.FULL and calls["systems"] == ("nozzle",) and calls["write"] is False
    assert calls["workers"] == 2
    key = lambda r: (r["system"], r["scenario"], r["estimator"], r["controller"])  # noqa: E731
    old, new = {key(r): r for r in before["rows"]}, {key(r): r for r in after["rows"]}
    assert old.keys() == new.keys()
    assert after["rows"][0]["wall_s"] == 123.0 and after["rows"][0]["system"] != "nozzle"
    old[key(after["rows"][0])]["wall_s"] = 123.0
    for k, row in new.items():
        if k[0] != "nozzle":
            assert row == old[k]
        elif k[3] != "converged":
            assert row["true_tracking_rms_mm"]["median"] == pytest.approx(0.1 if k[2] == "adaptive" else 0.2)
    assert after["details"]["tuning"]["nozzle"]["mapping"]["kp"] == 1.0
    assert after["details"]["tuning"]["opposing"] == before["details"]["tuning"]["opposing"]
    assert after["quiet_timing"]["nozzle"]["adaptive/rti"]["p99"] == 2.0
    assert after["quiet_timing"]["opposing"] == before["quiet_timing"]["opposing"]
    star = next(e for e in after["targets_measured"] if e["system"] == "nozzle" and e["scenario"] == "Mercedes star")
    assert "skipped" not in star and star["ratio_to_tuned_baseline"]["median"] == pytest.approx(0.5)
    assert star["step_ms_p99"] == 2.0 and star["met"]["step_ms_p99"]  # the nozzle's 2.5 ms target
    rerun = after["details"]["reruns"][-1]
    assert rerun["retuned"] is True and rerun["systems"] == ["nozzle"] and rerun["runtime_s"] > 0.0
    assert rerun["amended_reductions"] == [{"was": stale, "now": None}]
    assert stale not in after["details"]["reductions"]
    assert after["details"]["reductions"][-1].startswith("nozzle: every row run again at commit")
    measured_before = {k for k, r in old.items() if k[0] == "nozzle" and "skipped" not in r}
    assert set(rerun["replaced"]) == {"|".join(k) for k in measured_before}
    report = (tmp_path / "r" / "mpc.md").read_text()
    assert "`python -m mpc.bench_mpc replace`" in report
    circle = old[("nozzle", "circle", "mapping", "pid")]["true_tracking_rms_mm"]
    assert f"  - nozzle circle mapping pid: {circle['median']:.3f} ({circle['p90']:.3f}) -> 0.200 (0.200); " in report
    assert result.rows == after["rows"]


def test_replace_system_refuses_another_population_an_unknown_system_and_an_ambiguous_amendment(tmp_path,
                                                                                               monkeypatch):
    path = tmp_path / "mpc.json"
    data = json.loads((ROOT / "reports" / "bench" / "mpc.json").read_text())
    data["details"]["plan"]["test_wires"] = 10
    path.write_text(json.dumps(data))
    monkeypatch.setattr(bench_mpc, "run", _fake_system_run("nozzle", 1e-4, {}))
    with pytest.raises(ValueError, match="differ for nozzle in \\['test_wires'\\]"):
        bench_mpc.replace_system(path, "nozzle", "x", report_dir=tmp_path / "r", progress=False)
    shutil.copy(ROOT / "reports" / "bench" / "mpc.json", path)
    with pytest.raises(ValueError, match="'bat' is not a system"):
        bench_mpc.replace_system(path, "bat", "x", report_dir=tmp_path / "r", progress=False)
    with pytest.raises(ValueError, match="0 reduction lines start with 'no such line'"):
        bench_mpc.replace_system(path, "nozzle", "x", report_dir=tmp_path / "r", progress=False,
                                 amend=(("no such line", "y"),))
    assert json.loads(path.read_text()) == json.loads((ROOT / "reports" / "bench" / "mpc.json").read_text())


def test_quiet_timing_takes_each_systems_set_point_and_the_plans_population(monkeypatch):
    seen = []
    monkeypatch.setattr(mc, "nominal_task", lambda system, cycles: mc.Task(system, ((0.0, 1.0),)))
    monkeypatch.setattr(mc, "shared_nmpcs", lambda task: None)
    monkeypatch.setattr(mc, "controller_for", lambda *a: object())

    class FakeRig:
        plant = type("P", (), {"rate_hz": 400.0})()

    def fake_rigs(system, n, seed, spread, cycles, self_calibrate):
        seen.append(("rigs", system, spread.polycrystal_stress_spread is not None))
        return [FakeRig()], []

    def fake_run(rig, task, estimator, control, scenario, duration, delay, whole_period):
        seen.append(("run", task.system, scenario))
        assert task.set_points == "wire"  # FULL's rule: the rows' set points
        return _result(0.0)

    monkeypatch.setattr(bench_mpc, "calibrated_rigs", fake_rigs)
    monkeypatch.setattr(mc, "run_one", fake_run)
    out = bench_mpc.quiet_timing(("opposing", "nozzle"), 1, 2, 1.0, progress=False)
    assert ("rigs", "opposing", True) in seen and ("rigs", "nozzle", False) in seen  # FULL: nozzle single crystals
    assert {s for kind, *rest in seen if kind == "run" for t, s in [rest] if t == "nozzle"} == {"circle"}
    assert {s for kind, *rest in seen if kind == "run" for t, s in [rest] if t == "opposing"} == {"1.0 Hz"}
    assert out["nozzle"]["adaptive/rti"]["scenario"] == "circle"
    seen.clear()
    bench_mpc.quiet_timing(("opposing",), 1, 2, 1.0, scenario={"opposing": "Step"}, progress=False)
    assert {s for kind, *rest in seen if kind == "run" for _, s in [rest]} == {"Step"}


def test_a_part_spliced_later_keeps_its_commit_and_runtime_and_must_be_one_finished_system(tmp_path, monkeypatch):
    path = tmp_path / "mpc.json"
    shutil.copy(ROOT / "reports" / "bench" / "mpc.json", path)
    (tmp_path / "part").mkdir()
    _fake_system_run("nozzle", 1e-4, {})(plan=bench_mpc.FULL, systems=("nozzle",), report_dir=tmp_path / "part",
                                         write=False)
    part = tmp_path / "part" / "mpc.json"
    bench_mpc.splice_system(path, part, "nozzle", "later", report_dir=tmp_path / "r", commit="abc1234")
    rerun = json.loads(path.read_text())["details"]["reruns"][-1]
    assert rerun["commit"] == "abc1234" and rerun["runtime_s"] == 42.0 and rerun["machine"] == {"cpus": 2}
    data = json.loads(part.read_text())
    data["details"]["partial"] = True
    part.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="is not a finished run of nozzle alone"):
        bench_mpc.splice_system(path, part, "nozzle", "x", report_dir=tmp_path / "r")
    data["details"]["partial"] = False
    data["rows"][0]["system"] = "opposing"
    part.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="is not a finished run of nozzle alone"):
        bench_mpc.splice_system(path, part, "nozzle", "x", report_dir=tmp_path / "r")
