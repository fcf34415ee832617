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
         {"workers": 2, "store": None}),
        ("retime", ("b.json", ("opposing",), "why"), {"baseline": "old", "rounds": 3}),
        ("part", (), {"systems": ("single_spring", "opposing"), "report_dir": "out", "write": False})]
    with pytest.raises(SystemExit):
        bench_mpc.main(["rerun", "b.json"])
