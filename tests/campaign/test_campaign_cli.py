"""``sma-opt campaign RUN.json``: runs, stores, resumes; a bad file is exit code 2 before anything runs."""

from __future__ import annotations

import json

from click.testing import CliRunner

from sma_opt.cli import main


def _write(path, tasks):
    path.write_text(json.dumps({"name": "cli", "tasks": tasks}))
    return path


def test_campaign_command_runs_stores_and_resumes(tmp_path):
    run = _write(tmp_path / "run.json", [{"type": "probe", "record_dir": "ran", "sweep": {"value": [1.0, 2.0]}}])
    first = CliRunner().invoke(main, ["campaign", str(run), "--workers", "0", "--no-progress"])
    assert first.exit_code == 0, first.output
    assert "2 tasks, 0 already in the store, 2 run now, 0 failed" in first.output
    assert len(list((tmp_path / "run.results" / "results").glob("*.json"))) == 2
    assert len(list((tmp_path / "ran").iterdir())) == 2  # record_dir is taken from the campaign file's folder
    second = CliRunner().invoke(main, ["campaign", str(run), "--workers", "0", "--no-progress"])
    assert second.exit_code == 0 and "2 already in the store, 0 run now" in second.output
    assert len(list((tmp_path / "ran").iterdir())) == 2


def test_a_failed_task_is_exit_code_1_and_named(tmp_path):
    run = _write(tmp_path / "run.json", [{"type": "probe", "value": 1.0}, {"type": "probe", "value": 2.0, "fail": "bad wire"}])
    result = CliRunner().invoke(main, ["campaign", str(run), "--workers", "0", "--no-progress", "--store",
                                       str(tmp_path / "s")])
    assert result.exit_code == 1
    assert "1 failed" in result.output and "ProbeFailure: bad wire" in result.output and "probe-" in result.output


def test_a_bad_campaign_file_is_exit_code_2_and_nothing_runs(tmp_path):
    run = _write(tmp_path / "run.json", [{"type": "probe", "value": 1.0, "record_dir": "ran"},
                                         {"type": "probe", "valu": 2.0}])
    result = CliRunner().invoke(main, ["campaign", str(run), "--workers", "0"])
    assert result.exit_code == 2
    assert "unknown field 'valu' of a probe task" in result.output
    assert not (tmp_path / "ran").exists() and not (tmp_path / "run.results").exists()
    both = CliRunner().invoke(main, ["campaign", str(run), "--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"])
    assert both.exit_code == 2 and "not both" in both.output
