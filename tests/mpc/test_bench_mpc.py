"""The Monte-Carlo benchmark's rows, JSON schema and report columns (fast: synthetic runs; the real quick run is slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mpc import bench_mpc
from mpc import montecarlo as mc
from mpc.harness import ClosedLoopResult
from mpc.peers import PEERS

ROW_KEYS = {"system", "scenario", "estimator", "controller", "true_tracking_rms_mm", "measurement_rms_mm", "wires",
            "step_ms", "over_period_share"}


def _result(offset_m: float, compute_s: float) -> ClosedLoopResult:
    t = np.arange(400) / 400.0
    true = np.full(400, offset_m)
    return ClosedLoopResult(t, np.zeros(400), true + 1e-5, true, np.full(400, 0.2), np.zeros(400),
                            np.full(400, compute_s), (0.1, 0.3))


def test_summary_is_median_and_p90_over_wires_and_pooled_step_times():
    results = [_result(k * 1e-4, 1e-3 if k < 9 else 3e-3) for k in range(10)]  # 0 ... 0.9 mm; one slow wire
    s = mc.summarise(results)
    assert s["true_tracking_rms_mm"]["median"] == pytest.approx(0.45)
    assert s["true_tracking_rms_mm"]["p90"] == pytest.approx(np.percentile(np.arange(10) * 0.1, 90))
    assert s["measurement_rms_mm"]["median"] == pytest.approx(0.01)
    assert s["wires"] == 10 and s["step_ms"]["median"] == pytest.approx(1.0) and s["step_ms"]["max"] == pytest.approx(3.0)
    assert s["over_period_share"] == pytest.approx(0.1)  # the slow wire's samples, of all samples


def test_the_tuned_pid_gets_the_nmpcs_power_ceiling():
    task = mc.Task("opposing", ((0.05, 0.35), (0.06, 0.35)))
    pid = mc.make_pid(task, (6000.0, 0.0, 0.0), 400.0)
    assert pid.ceiling_W == pid.burst_W == 0.35 and pid.power_min_W == (0.05, 0.06)
    assert pid(0.0, 0.1e-3) == [0.35, 0.06]


def _peers() -> dict:
    row = {}
    for k, name in enumerate(PEERS):
        row.update({f"{name}_ms": 1.0 + k, f"{name}_p99_ms": 2.0 + k, f"{name}_max_ms": 3.0 + k,
                    f"{name}_cost": 10.0 + k, f"{name}_true_tracking_rms_mm": 0.01 * (k + 1)})
    row["dompc_best_compiled"] = False
    return {"single_spring": row, "opposing": row}


def test_run_writes_the_json_schema_and_every_report_column(monkeypatch, tmp_path):
    rows = []
    for scenario in ("1.0 Hz", "Step"):
        for estimator, controller in mc.CONFIGS:
            ours = (estimator, controller) == ("adaptive", "rti")  # half and a fifth of the others' errors
            rows.append({"system": "opposing", "scenario": scenario, "estimator": estimator, "controller": controller,
                         **mc.summarise([_result(1e-4, 1e-3), _result(0.6e-4, 1e-3)] if ours else
                                        [_result(2e-4, 1e-3), _result(3e-4, 2e-3)])})
    tuning = {"opposing": {"mapping": {"kp": 1.0, "ki": 2.0, "kd": 0.0, "cost": 0.1, "evaluations": 4, "grid": {}},
                           "observer": {"kp": 3.0, "ki": 4.0, "kd": 0.0, "cost": 0.2, "evaluations": 4, "grid": {}}}}
    monkeypatch.setattr(bench_mpc, "closed_loop_rows", lambda *a, **k: (rows, tuning))
    monkeypatch.setattr("mpc.peers.peer_rows", lambda *a, **k: _peers())
    known = {"opposing": {sc: {"true_tracking_rms_mm": 0.1, "compiled": False} for sc in ("1.0 Hz", "2.0 Hz", "Step")}}
    monkeypatch.setattr(bench_mpc, "known_plant_rows", lambda *a, **k: known)
    alone = {"median": 0.5, "p99": 1.1, "max": 2.0, "over_period_share": 0.0, "samples": 800, "wires": 3,
             "scenario": "1.0 Hz"}
    monkeypatch.setattr(bench_mpc, "quiet_timing", lambda *a, **k: {"opposing": {"adaptive/rti": alone}})
    plan = {**bench_mpc.FULL, "peer_systems": ("single_spring", "opposing")}
    result = bench_mpc.run(quick=False, report_dir=tmp_path, progress=False, plan=plan)
    data = json.loads(json.dumps(result.to_dict()))
    quick = bench_mpc.run(quick=True, report_dir=tmp_path / "quick", progress=False)
    assert json.loads(json.dumps(quick.to_dict()))["details"]["reductions"]  # the quick plan serialises too
    assert {"name", "ours_s", "baseline", "baseline_s", "speedup", "agreement", "rows", "details", "peers"} <= set(data)
    for row in data["rows"]:
        assert ROW_KEYS <= set(row)
        assert set(row["true_tracking_rms_mm"]) == set(row["measurement_rms_mm"]) == {"median", "p90"}
        assert set(row["step_ms"]) == {"median", "p99", "max"}
    for peers in data["peers"].values():
        for name in PEERS:
            assert {f"{name}_ms", f"{name}_cost"} <= set(peers)
    assert data["ours_s"] == pytest.approx(1e-3) and data["baseline_s"] == pytest.approx(5e-3)
    assert data["agreement"]["opposing: rti_cost_over_converged"] == pytest.approx(10.0 / 11.0)
    report = (tmp_path / "mpc.md").read_text()
    for column in ("true tracking (mm)", "measurement (mm)", "step median / p99 / max (ms)", "over 2.5 ms",
                   "ours RTI", "ours converged", "CasADi sqpmethod 1 it.", "do-mpc default", "do-mpc best"):
        assert column in report
    table, targets = report.split("## Targets")
    assert table.count("| opposing | ") == len(rows) and targets.count("| opposing | ") == 2 + 1  # the peers' line
    # the targets from the per-wire errors: RTI on the self-calibrated observer 0.1 and 0.06 mm, the mapping's PI/PID
    # 0.2 and 0.3 mm (ratios 0.5 and 0.2), the known plant's converged NMPC 0.1 mm (ratios 1.0 and 0.6); measurement
    # errors 0.01 mm everywhere (ratio 1); the RTI's samples 1 ms
    entry = {(e["system"], e["scenario"]): e for e in data["targets_measured"]}[("opposing", "1.0 Hz")]
    assert entry["ratio_to_tuned_baseline"]["median"] == pytest.approx(0.35)
    assert entry["ratio_to_converged_known_plant"]["median"] == pytest.approx(0.8)
    assert entry["measurement_ratio_to_mapping"]["median"] == pytest.approx(1.0)
    # the p99 target judged on the timing alone on the machine (1.1 ms), the campaign row's (2 ms) kept beside it
    assert entry["step_ms_p99"] == pytest.approx(1.1) and entry["step_ms_p99_campaign"] == pytest.approx(1.0, abs=1e-9)
    assert entry["met"] == {"measurement_ratio_to_mapping": False, "step_ms_p99": True,
                            "ratio_to_tuned_baseline": True, "ratio_to_converged_known_plant": True}
    assert "| opposing | 1.0 Hz | observer | converged | 2 | 0.250 / 0.290 |" in report
    assert json.loads((tmp_path / "mpc.json").read_text())["rows"][0]["wires"] == 2
    assert "## Reductions against the specified benchmark" in report and plan["reductions"][0] in report
    assert data["details"]["reductions"] == list(plan["reductions"])
    alone = bench_mpc.run(quick=False, report_dir=tmp_path / "alone", progress=False)  # FULL: no peers
    assert alone.peers == {} and alone.ours_s == pytest.approx(1.5e-3)  # the rows' RTI median (1 and 2 ms)


@pytest.mark.slow
def test_quick_benchmark_runs_and_fills_every_field(tmp_path):
    """The real ``--quick`` run (minutes)."""
    result = bench_mpc.run(quick=True, report_dir=tmp_path, progress=False)
    data = result.to_dict()
    assert len(data["rows"]) == 2 * len(mc.CONFIGS)
    for row in data["rows"]:
        if "skipped" in row:
            continue
        assert ROW_KEYS <= set(row) and row["wires"] == 2
        assert np.isfinite(row["true_tracking_rms_mm"]["median"]) and row["step_ms"]["p99"] > 0
    for peers in data["peers"].values():
        assert all(np.isfinite(peers[f"{name}_ms"]) and np.isfinite(peers[f"{name}_cost"]) for name in PEERS)


def test_a_stopped_run_is_finished_with_its_missing_rows_named_and_peers_merged(monkeypatch, tmp_path):
    rows = [{"system": "opposing", "scenario": "1.0 Hz", "estimator": e, "controller": c,
             **mc.summarise([_result(2e-4, 1e-3 * (k + 1))])} for k, (e, c) in enumerate((("mapping", "pid"), ("observer", "pid"), ("observer", "rti")))]
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({"rows": rows, "details": {
        "plan": {"systems": ["opposing"]}, "tuning": {}, "reductions": ["fewer wires"], "partial": True}}))
    out = tmp_path / "mpc.json"
    result = bench_mpc.finish_partial(partial, out, "stopped at the deadline")
    data = json.loads(out.read_text())
    missing = [r for r in data["rows"] if "skipped" in r]
    assert len(data["rows"]) == 4 * len(mc.CONFIGS) and len(missing) == 4 * len(mc.CONFIGS) - 3
    assert all(r["skipped"] == "stopped at the deadline" for r in missing)
    assert data["details"]["reductions"] == ["fewer wires", "stopped at the deadline"] and data["details"]["partial"]
    assert result.ours_s == pytest.approx(3e-3)  # the RTI's median time on the 1.0 Hz row
    monkeypatch.setattr("mpc.peers.peer_rows", lambda *a, **k: _peers())
    bench_mpc.rerun_peers(out, ("opposing",), "peers after the stop", steps=400, report_dir=tmp_path / "report",
                          progress=False)
    merged = json.loads(out.read_text())
    assert set(merged["peers"]) == {"single_spring", "opposing"} and merged["details"]["peer_reruns"][0]["systems"] == [
        "opposing"]
    assert merged["agreement"]["opposing: rti_cost_over_converged"] == pytest.approx(10.0 / 11.0)


def _part(system: str, scenario: str, offset_m: float, rejected: list) -> dict:
    rows = [{"system": system, "scenario": scenario, "estimator": e, "controller": c,
             **mc.summarise([_result(offset_m, 1e-4)])} for e, c in mc.CONFIGS if c != "converged"]
    rows.append({"system": system, "scenario": scenario, "estimator": "observer", "controller": "converged",
                 "wires": 0, "skipped": "not in this plan"})
    tuning = {system: {"mapping": {"kp": 1.0, "ki": 2.0, "kd": 0.0, "cost": 0.1, "evaluations": 4},
                       "rejected_wires": rejected}}
    return {"rows": rows, "peers": {}, "tuning": tuning,
            "details": {"runtime_s": 10.0 + offset_m, "machine": {}, "partial": False}}


def test_parts_merge_in_the_plans_order_with_rejections_and_the_previous_peers(tmp_path):
    from mpc import bench_mpc

    paths = []
    for name, part in (("b", _part("nozzle", "circle", 3e-4, [{"seed": 2, "index": 0, "why": "no stroke"}])),
                       ("a", _part("single_spring", "1.0 Hz", 1e-4, []))):
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps(part))
    previous = tmp_path / "previous.json"
    previous.write_text(json.dumps({"peers": _peers(), "details": {"peers_added": [{"steps": 9}]}}))
    plan = {**bench_mpc.FULL, "systems": ("single_spring", "nozzle")}
    out = tmp_path / "bench.json"
    result = bench_mpc.merge_parts(paths, plan, previous, tmp_path / "report", out)
    data = json.loads(out.read_text())
    n = len(mc.CONFIGS)
    assert [r["system"] for r in data["rows"]] == ["single_spring"] * n + ["nozzle"] * n  # the plan's order
    assert data["peers"] == _peers() and data["details"]["peers_from"]["peers_added"] == [{"steps": 9}]
    assert data["details"]["runtime_s"] == pytest.approx(10.0 + 3e-4)  # the parts ran side by side: the longest
    assert result.ours_s == pytest.approx(_peers()["opposing"]["ours_rti_ms"] * 1e-3)
    report = (tmp_path / "report" / "mpc.md").read_text()
    assert "- nozzle: wire 0 of seed 2: no stroke" in report
    assert "rejected_wires" not in report  # not a tuned configuration


def test_plan_reductions_follow_the_plans_values():
    from mpc import bench_mpc

    plan = {**bench_mpc.FULL, "duration_s": 3.0, "converged_wires": {"opposing": 4}}
    said = bench_mpc.plan_reductions(plan)
    assert said[0].startswith("3 s per set point (the issue: 10 s")
    assert any("opposing: the converged NMPC on 1.0 Hz, 2.0 Hz, Step only" in s and "first 4 test wires" in s
               for s in said)
    assert not any(s.startswith("single_spring: the converged NMPC") for s in said)  # every set point, every wire
    partial = bench_mpc.plan_reductions({**plan, "converged_scenarios": {"single_spring": ("1.0 Hz",)}})
    assert any(s.startswith("single_spring: the converged NMPC on 1.0 Hz only") for s in partial)
    assert any(s.startswith("single-crystal plants for nozzle") for s in said)
    assert any(s == "no converged NMPC on nozzle" for s in said)
    assert bench_mpc._per_system(plan, "polycrystal", "opposing", False) is True
    assert bench_mpc._per_system({"polycrystal": False}, "polycrystal", "opposing", True) is False


def test_a_carried_part_keeps_its_rows_skips_what_it_lacks_and_says_so(tmp_path):
    """carry_part: the nozzle's rows of an earlier JSON (which had no self-calibrated observer) merged with a new part."""
    previous = _part("nozzle", "circle", 3e-4, [])
    previous["rows"] = [r for r in previous["rows"] if r["estimator"] != "adaptive"]  # an older run's configurations
    previous["details"]["tuning"] = previous.pop("tuning")
    previous["details"]["parts"] = [{"systems": ["nozzle"], "runtime_s": 7.0, "machine": {"cpus": 2}}]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(previous))
    carried = bench_mpc.carry_part(old, ("nozzle",), tmp_path / "carried.json", "nozzle rows of the old run")
    new = tmp_path / "new.json"
    new.write_text(json.dumps(_part("single_spring", "1.0 Hz", 1e-4, [])))
    plan = {**bench_mpc.FULL, "systems": ("single_spring", "nozzle")}
    result = bench_mpc.merge_parts([new, carried], plan, None, tmp_path / "report", tmp_path / "bench.json")
    nozzle = [r for r in result.rows if r["system"] == "nozzle"]
    assert len(nozzle) == 2 * len(mc.CONFIGS)  # both set points, the star's not in the old part: skipped
    skipped = {(r["scenario"], r["estimator"], r["controller"]): r["skipped"] for r in nozzle if "skipped" in r}
    assert mc.skip_reason("nozzle", "adaptive") is None  # every system self-calibrates now: the old run's note says why
    assert skipped[("circle", "adaptive", "pid")] == "nozzle rows of the old run"
    assert skipped[("Mercedes star", "mapping", "pid")] == "nozzle rows of the old run"
    assert ("circle", "mapping", "pid") not in skipped
    assert "nozzle rows of the old run" in result.details["reductions"]
    assert result.details["parts"][1]["carried"]["from"] == str(old) and result.details["parts"][1]["runtime_s"] == 7.0
    assert {(e["system"], e.get("skipped")) for e in result.targets_measured if e["system"] == "nozzle"} == {
        ("nozzle", "nozzle rows of the old run")}


def test_a_later_part_replaces_the_rows_it_reran_and_adds_its_tuning(tmp_path):
    """A part of some configurations only (plan ``configs``: the RTI on the self-calibrated observer rerun with a
    back-off) merged over a carried run: its rows replace those rows, every other row stays the earlier one's, a
    skipped row never replaces a measured one, and its tuning entries join the system's."""
    earlier = _part("single_spring", "1.0 Hz", 1e-4, [{"seed": 2, "index": 5, "why": "no stroke"}])
    later = _part("single_spring", "1.0 Hz", 3e-4, [])
    later["rows"] = [r for r in later["rows"] if (r["estimator"], r["controller"]) == ("adaptive", "rti")]
    later["rows"].append({"system": "single_spring", "scenario": "1.0 Hz", "estimator": "mapping", "controller": "pid",
                          "wires": 0, "skipped": "not in this part"})
    later["tuning"] = {"single_spring": {"backoff": {"temperature_backoff_K": 5.0, "stress_backoff_Pa": 0.0,
                                                     "held": True, "rounds": []}, "rejected_wires": []}}
    paths = [tmp_path / "earlier.json", tmp_path / "later.json"]
    for path, part in zip(paths, (earlier, later)):
        path.write_text(json.dumps(part))
    plan = {**bench_mpc.FULL, "systems": ("single_spring",)}
    result = bench_mpc.merge_parts(paths, plan, None, tmp_path / "report", tmp_path / "bench.json")
    rows = {(r["estimator"], r["controller"]): r for r in result.rows}
    assert len(result.rows) == len(mc.CONFIGS)
    assert rows[("adaptive", "rti")]["true_tracking_rms_mm"]["median"] == pytest.approx(0.3)
    assert rows[("mapping", "pid")]["true_tracking_rms_mm"]["median"] == pytest.approx(0.1)
    assert rows[("observer", "rti")]["true_tracking_rms_mm"]["median"] == pytest.approx(0.1)
    tuning = result.details["tuning"]["single_spring"]
    assert tuning["mapping"]["kp"] == 1.0 and tuning["backoff"]["temperature_backoff_K"] == 5.0
    assert tuning["rejected_wires"] == [{"seed": 2, "index": 5, "why": "no stroke"}]
    report = (tmp_path / "report" / "mpc.md").read_text()
    assert "- single_spring: 5.0 K and 0 MPa, every limit held" in report


def test_a_plan_of_some_configurations_is_checked():
    plan = {**bench_mpc.QUICK, "configs": [("adaptive", "mpc")]}
    with pytest.raises(ValueError, match=r"plan: configs \[\('adaptive', 'mpc'\)\] are not the benchmark's"):
        bench_mpc.closed_loop_rows(plan=plan, progress=False)
    from mpc.mc_campaign import run_order

    assert run_order("opposing", ("1.0 Hz", "Step"), ("Step",), True, only=[("adaptive", "rti"), ("observer", "converged")]) \
        == [("1.0 Hz", "adaptive", "rti"), ("Step", "adaptive", "rti"), ("Step", "observer", "converged")]


def test_the_back_off_is_measured_on_its_own_number_of_training_wires(monkeypatch):
    """plan ``backoff_train_wires``: that many training wires calibrated, the first ``train_wires`` of them for the
    tuning, all of them for the back-off, whose changes reach the rows' RTIs on the self-calibrated observer."""
    from mpc.backoff import BackoffResult

    calibrated, seen = {}, {}

    def rigs(system, n, seed, spread, cycles, self_calibrate, progress=False, kind="test", started=None):
        calibrated[seed] = n
        return [f"{kind} {i}" for i in range(n)], []

    def backoff_for(system, task, train, *args):
        seen["backoff"] = list(train)
        return BackoffResult(4.0, 0.0, True, [])

    def tune_nmpc(task, train, estimator, candidates, *args):
        seen["tuning"] = list(train)
        return {"changes": {"power_change_scale_W": 0.5}, "cost": 0.1, "evaluations": []}

    def controller_for(rig, task, estimator, controller, gains, shared, nmpc_changes=None):
        seen.setdefault("changes", []).append(nmpc_changes[estimator])
        return None

    monkeypatch.setattr(bench_mpc, "calibrated_rigs", rigs)
    monkeypatch.setattr(bench_mpc, "backoff_for", backoff_for)
    monkeypatch.setattr(mc, "nominal_task", lambda system, cycles: mc.Task(system, ((0.0, 0.35), (0.0, 0.35))))
    monkeypatch.setattr(mc, "tune_nmpc", tune_nmpc)
    monkeypatch.setattr(mc, "controller_for", controller_for)
    monkeypatch.setattr(mc, "run_one", lambda *a, **k: _result(1e-4, 1e-4))
    plan = {**bench_mpc.QUICK, "systems": ("opposing",), "test_wires": 2, "train_wires": 2, "scenarios": ("1.0 Hz",),
            "self_calibrate": True, "configs": [("adaptive", "rti")], "backoff": True, "backoff_train_wires": 5,
            "nmpc_candidates": [{}], "converged_scenarios": {"opposing": ()}}
    rows, tuning = bench_mpc.closed_loop_rows(plan=plan, progress=False)
    assert calibrated == {bench_mpc.TRAIN_SEED: 5, bench_mpc.TEST_SEED: 2}
    assert seen["tuning"] == ["training 0", "training 1"] and len(seen["backoff"]) == 5
    assert seen["changes"] == [{"power_change_scale_W": 0.5, "temperature_backoff_K": 4.0}] * 2
    assert [(r["estimator"], r["controller"]) for r in rows] == [("adaptive", "rti")]
    assert rows[0]["nmpc_settings"] == {"power_change_scale_W": 0.5, "temperature_backoff_K": 4.0}
    assert tuning["opposing"]["backoff"]["temperature_backoff_K"] == 4.0
