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
    asked = {}

    def fake_quiet_timing(systems, wires, cycles, duration_s, progress=True, nmpc_changes=None):
        asked.update(systems=systems, wires=wires, cycles=cycles, duration_s=duration_s, changes=nmpc_changes)
        out = json.loads(json.dumps({s: before["quiet_timing"][s] for s in systems}))
        for by in out.values():
            for v in by.values():
                v["p99"], v["median"] = 0.5, 0.25
        return out

    monkeypatch.setattr(bench_mpc, "quiet_timing", fake_quiet_timing)
    bench_mpc.retime(path, ("opposing",), "a test", report_dir=tmp_path / "report", progress=False)
    after = json.loads(path.read_text())
    plan = before["details"]["plan"]
    assert asked["systems"] == ("opposing",) and asked["wires"] == plan["quiet_timing_wires"]
    assert asked["cycles"] == plan["calibration_cycles"] and asked["duration_s"] == plan["duration_s"]
    assert asked["changes"]["opposing"]["adaptive"] == before["quiet_timing"]["opposing"]["adaptive/rti"]["nmpc_settings"]
    assert after["rows"] == before["rows"]
    assert after["quiet_timing"]["single_spring"] == before["quiet_timing"]["single_spring"]
    assert after["quiet_timing"]["opposing"]["adaptive/rti"]["p99"] == 0.5
    for entry in after["targets_measured"]:
        if entry["system"] == "opposing" and "skipped" not in entry:
            assert entry["step_ms_p99"] == 0.5 and entry["met"]["step_ms_p99"]
    assert after["details"]["retimed"][-1]["note"] == "a test"
    report = (tmp_path / "report" / "mpc.md").read_text()
    assert "0.50" in report and "(opposing; `python -m mpc.bench_mpc retime`): a test" in report
    with pytest.raises(ValueError, match="no quiet timing of nozzle"):
        bench_mpc.retime(path, ("nozzle",), "a test", report_dir=tmp_path / "report", progress=False)
