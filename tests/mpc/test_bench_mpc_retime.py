"""Rerunning the timing alone on the machine into a committed benchmark JSON (mpc.bench_mpc.retime)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from mpc import bench_mpc

ROOT = Path(__file__).resolve().parents[2]


def test_retime_replaces_the_quiet_timing_and_the_targets_p99_and_keeps_the_rows(tmp_path, monkeypatch):
    """A stand-in for the timing run (the real one calibrates wires for minutes): what retime asks for (the plan's
    wires, cycles and duration, the settings the old timing names) and what it writes (the new p99 in the targets,
    the rows untouched, the note in details.retimed, the report rewritten)."""
    path = tmp_path / "mpc.json"
    shutil.copy(ROOT / "reports" / "bench" / "mpc.json", path)
    before = json.loads(path.read_text())
    asked = []

    def fake_time_checkout(checkout, systems, wires, cycles, duration_s, scenario, changes, progress=True):
        asked.append(dict(checkout=checkout, systems=systems, wires=wires, cycles=cycles, duration_s=duration_s,
                          scenario=scenario, changes=changes))
        out = json.loads(json.dumps({s: before["quiet_timing"][s] for s in systems}))
        for by in out.values():
            for v in by.values():
                v["p99"], v["median"] = (0.5, 0.25) if checkout == ROOT else (0.7, 0.35)
        return ("ours" if checkout == ROOT else "old"), out

    monkeypatch.setattr(bench_mpc, "time_checkout", fake_time_checkout)
    bench_mpc.retime(path, ("opposing",), "a test", report_dir=tmp_path / "report", progress=False,
                     baseline=tmp_path, rounds=2)
    after = json.loads(path.read_text())
    plan = before["details"]["plan"]
    assert [a["checkout"] for a in asked] == [tmp_path.resolve(), ROOT, tmp_path.resolve(), ROOT]  # alternating
    first = asked[1]
    assert first["systems"] == ("opposing",) and first["wires"] == plan["quiet_timing_wires"]
    assert first["cycles"] == plan["calibration_cycles"] and first["duration_s"] == plan["duration_s"]
    assert first["scenario"] == {"opposing": before["quiet_timing"]["opposing"]["adaptive/rti"]["scenario"]}
    rows_rti = next(r for r in before["rows"] if r["system"] == "opposing" and r["estimator"] == "adaptive"
                    and r["controller"] == "rti")
    assert first["changes"]["opposing"]["adaptive"] == rows_rti["nmpc_settings"]  # the rows' settings, back-off too
    assert after["rows"] == before["rows"]
    assert after["quiet_timing"]["single_spring"] == before["quiet_timing"]["single_spring"]
    assert after["quiet_timing"]["opposing"]["adaptive/rti"]["p99"] == 0.5
    for entry in after["targets_measured"]:
        if entry["system"] == "opposing" and "skipped" not in entry:
            assert entry["step_ms_p99"] == 0.5 and entry["met"]["step_ms_p99"]
    retimed = after["details"]["retimed"][-1]
    assert retimed["note"] == "a test" and [r["commit"] for r in retimed["rounds"]] == ["old", "ours", "old", "ours"]
    report = (tmp_path / "report" / "mpc.md").read_text()
    assert "0.50" in report and "(opposing; `python -m mpc.bench_mpc retime`): a test" in report
    assert "round 2, baseline (old): opposing adaptive/pid p99 0.70 ms" in report
    without = json.loads(path.read_text())
    del without["quiet_timing"]["nozzle"]  # a JSON whose nozzle was never timed alone
    path.write_text(json.dumps(without))
    with pytest.raises(ValueError, match="no quiet timing of nozzle"):
        bench_mpc.retime(path, ("nozzle",), "a test", report_dir=tmp_path / "report", progress=False)


def test_rerun_known_plant_replaces_the_reference_and_the_ratios_and_keeps_what_it_replaced(tmp_path, monkeypatch):
    """A stand-in for the converged runs (the real ones take half an hour): what rerun_known_plant asks for (the
    plan's set points, duration, cycles and compile flags, the given settings) and what it writes (the new reference,
    the targets' ratios against it, the plan's settings, the replaced references in details and the report)."""
    path = tmp_path / "mpc.json"
    shutil.copy(ROOT / "reports" / "bench" / "mpc.json", path)
    before = json.loads(path.read_text())
    plan, asked = before["details"]["plan"], []

    def fake_rows(scenarios, duration_s, cycles, compile_nlp=True, progress=True, changes=None):
        asked.append(dict(scenarios=scenarios, duration_s=duration_s, cycles=cycles, compile_nlp=compile_nlp,
                          changes=changes))
        return {s: {sc: {**before["known_plant"][s][sc], "true_tracking_rms_mm": 0.5 * before["known_plant"][s][sc][
            "true_tracking_rms_mm"], "changes": dict(changes[s])} for sc in names} for s, names in scenarios.items()}

    monkeypatch.setattr(bench_mpc, "known_plant_rows", fake_rows)
    grid = {"fine_intervals": 10, "fine_interval_s": 0.01}
    bench_mpc.rerun_known_plant(path, ("opposing",), "a test", changes={"opposing": grid},
                                report_dir=tmp_path / "report", progress=False)
    after = json.loads(path.read_text())
    (one,) = asked
    assert one["scenarios"] == {"opposing": tuple(plan["known_plant"]["opposing"])}
    assert one["duration_s"] == plan["duration_s"] and one["cycles"] == plan["calibration_cycles"]
    assert one["compile_nlp"] == plan.get("converged_compile", {}) and one["changes"]["opposing"] == grid
    assert after["rows"] == before["rows"] and after["quiet_timing"] == before["quiet_timing"]
    assert after["details"]["plan"]["known_plant_changes"]["opposing"] == grid
    for entry_before, entry_after in zip(before["targets_measured"], after["targets_measured"]):
        if "ratio_to_converged_known_plant" in entry_before:  # the reference halved: every ratio doubles
            for key in ("median", "p90"):
                assert entry_after["ratio_to_converged_known_plant"][key] == pytest.approx(
                    2 * entry_before["ratio_to_converged_known_plant"][key], rel=1e-9)
    record = after["details"]["known_plant_reruns"][-1]
    old = before["known_plant"]["opposing"]["1.0 Hz"]
    assert record["note"] == "a test" and record["replaced"]["opposing"]["1.0 Hz"]["true_tracking_rms_mm"] == \
        old["true_tracking_rms_mm"]
    report = (tmp_path / "report" / "mpc.md").read_text()
    assert (f"  - opposing 1.0 Hz: {old['true_tracking_rms_mm']:.4f} ({bench_mpc._settings_text(old.get('changes', {}))})"
            f" -> {0.5 * old['true_tracking_rms_mm']:.4f} (fine_intervals 10, fine_interval_s 0.01)") in report
    with pytest.raises(ValueError, match="no known-plant set points of nozzle"):
        bench_mpc.rerun_known_plant(path, ("nozzle",), "a test", report_dir=tmp_path / "report", progress=False)
    with pytest.raises(ValueError, match="cannot be changed"):
        bench_mpc.rerun_known_plant(path, ("opposing",), "a test", changes={"opposing": {"horizon_s": 1.0}},
                                    report_dir=tmp_path / "report", progress=False)


def test_the_known_subcommand_hands_its_arguments_and_refuses_changes_that_are_not_an_object(monkeypatch):
    called = []
    monkeypatch.setattr(bench_mpc, "rerun_known_plant", lambda *a, **k: called.append((a, k)))
    bench_mpc.main(["known", "b.json", "why", "opposing"])
    bench_mpc.main(["known", "b.json", "why", "opposing", "--changes", '{"fine_intervals": 5, "fine_interval_s": 0.01}'])
    assert called == [(("b.json", ("opposing",), "why"), {"changes": None}),
                      (("b.json", ("opposing",), "why"),
                       {"changes": {"opposing": {"fine_intervals": 5, "fine_interval_s": 0.01}}})]
    with pytest.raises(SystemExit, match="must be a JSON object"):
        bench_mpc.main(["known", "b.json", "why", "opposing", "--changes", "[1, 2]"])


def test_rerun_peers_replaces_them_and_the_headline_keeps_the_rows_and_says_what_it_replaced(tmp_path, monkeypatch):
    """A stand-in for the peer runs (the real ones compile NLPs for minutes): what rerun_peers asks for (the plan's
    steps, compiled) and what it writes (the new peers, the headline ratio from them, the rows untouched, the
    carried-peers reduction replaced, the peers before in details and the report)."""
    path = tmp_path / "mpc.json"
    shutil.copy(ROOT / "reports" / "bench" / "mpc.json", path)
    before = json.loads(path.read_text())
    asked = []

    def fake_peer_rows(systems, steps=400, dompc_steps=None, compile_dompc=True, compile_nlp=True, progress=None):
        asked.append(dict(systems=systems, steps=steps, compile_dompc=compile_dompc, compile_nlp=compile_nlp))
        out = {s: json.loads(json.dumps(before["peers"][s])) for s in systems}
        for p in out.values():
            p["dompc_best_ms"], p["ours_rti_ms"], p["dompc_best_compiled"] = 10.0, 0.5, True
        return out

    monkeypatch.setattr("mpc.peers.peer_rows", fake_peer_rows)
    bench_mpc.rerun_peers(path, ("opposing",), "a test", report_dir=tmp_path / "report", progress=False)
    after = json.loads(path.read_text())
    assert asked == [dict(systems=("opposing",), steps=before["details"]["plan"]["peer_steps"], compile_dompc=True,
                          compile_nlp=True)]
    assert after["rows"] == before["rows"] and after["known_plant"] == before["known_plant"]
    assert after["peers"]["single_spring"] == before["peers"]["single_spring"]  # not rerun: carried
    assert after["speedup"] == pytest.approx(20.0) and after["baseline_s"] == pytest.approx(0.010)
    record = after["details"]["peer_reruns"][-1]
    assert record["note"] == "a test" and record["compiled"] is True
    assert record["replaced"]["opposing"]["dompc_best"]["ms"] == before["peers"]["opposing"]["dompc_best_ms"]
    reductions = after["details"]["reductions"]
    assert not any(r.startswith(bench_mpc.PEERS_CARRIED_PREFIX) for r in reductions)
    # the single spring's peers come from the last rerun that ran them (session 22's), not from details.peers_from
    last = next(r for r in reversed(before["details"]["peer_reruns"]) if "single_spring" in r["systems"])
    assert any(r.startswith("peers of opposing rerun at commit")
               and f"single_spring carried from the rerun at commit {last['commit']}" in r for r in reductions)
    report = (tmp_path / "report" / "mpc.md").read_text()
    assert "- peers rerun at commit" in report and "(opposing; 400 steps, compiled where it builds" in report
    assert "opposing: ours_converged" in report and "dompc_best True" in report
    with pytest.raises(ValueError, match="steps must be at least 8"):
        bench_mpc.rerun_peers(path, ("opposing",), "a test", steps=2, report_dir=tmp_path / "report", progress=False)
    # do-mpc at its best uncompiled, the others compiled: asked so, recorded and said
    bench_mpc.rerun_peers(path, ("opposing",), "again", report_dir=tmp_path / "report", progress=False,
                          dompc_compiled=False)
    assert asked[-1]["compile_dompc"] is False and asked[-1]["compile_nlp"] is True
    again = json.loads(path.read_text())
    assert again["details"]["peer_reruns"][-1]["dompc_compiled"] is False
    assert "compiled where it builds, do-mpc at its best uncompiled" in again["details"]["reductions"][-1]
    assert "(opposing; 400 steps, compiled where it builds, do-mpc at its best uncompiled" in (
        tmp_path / "report" / "mpc.md").read_text()


def test_the_peers_subcommand_hands_its_arguments(monkeypatch):
    called = []
    monkeypatch.setattr(bench_mpc, "rerun_peers", lambda *a, **k: called.append((a, k)))
    bench_mpc.main(["peers", "b.json", "why", "opposing", "single_spring"])
    bench_mpc.main(["peers", "b.json", "why", "opposing", "--steps", "100", "--uncompiled"])
    bench_mpc.main(["peers", "b.json", "why", "nozzle", "--dompc-uncompiled"])
    assert called == [(("b.json", ("opposing", "single_spring"), "why"), {"steps": None, "compiled": True}),
                      (("b.json", ("opposing",), "why"), {"steps": 100, "compiled": False}),
                      (("b.json", ("nozzle",), "why"), {"steps": None, "compiled": True, "dompc_compiled": False})]
    with pytest.raises(SystemExit):
        bench_mpc.main(["peers", "b.json", "why", "toaster"])
