"""Nothing lost: resume skips finished tasks, a failing task is reported while the others finish, a killed
worker's task is rerun and the campaign ends with the serial run's results."""

from __future__ import annotations

import json

import pytest

from sma_opt.campaign import ResultStore, campaign_from_dict, run_campaign


def _executions(folder, key=None):
    """Executions recorded by probe tasks (one file per run) in ``folder``: all, or of task ``key``."""
    if not folder.exists():
        return 0
    return sum(1 for p in folder.iterdir() if key is None or p.name.startswith(f"{key}."))


def _probes(values, record_dir, **extra):
    return {"name": "probes", "tasks": [{"type": "probe", "work": 1000, "record_dir": str(record_dir), **extra,
                                         "sweep": {"value": list(values)}}]}


def test_resume_runs_only_the_unfinished_tasks(tmp_path):
    record = tmp_path / "ran"
    store = ResultStore(tmp_path / "store")
    first = campaign_from_dict(_probes([1.0, 2.0, 3.0], record))
    report = run_campaign(first, store, progress=False)
    assert len(report.executed) == 3 and _executions(record) == 3
    assert len(store.finished()) == 3
    # the same tasks and two more: only the two new ones run, the old results come from the store
    second = campaign_from_dict(_probes([1.0, 2.0, 3.0, 4.0, 5.0], record))
    report = run_campaign(second, store, progress=False)
    assert _executions(record) == 5
    assert set(report.skipped) == {t.key for t in first.tasks}
    assert len(report.executed) == 2 and report.complete
    assert [report.results[k]["result"]["square"] for k in report.keys] == [1.0, 4.0, 9.0, 16.0, 25.0]
    # nothing left to do: nothing runs
    report = run_campaign(second, store, progress=False)
    assert report.executed == () and _executions(record) == 5 and report.complete


def test_store_files_are_whole_json_with_the_task(tmp_path):
    store = ResultStore(tmp_path / "store")
    campaign = campaign_from_dict(_probes([2.0], tmp_path / "ran"))
    run_campaign(campaign, store, progress=False)
    (task,) = campaign.tasks
    record = json.loads((tmp_path / "store" / "results" / f"{task.key}.json").read_text())
    assert record["key"] == task.key and record["task"] == task.to_dict() and record["result"]["square"] == 4.0
    assert json.loads((tmp_path / "store" / "campaign.json").read_text())["tasks"] == [task.to_dict()]
    assert not any(p.name.endswith(".tmp") for p in (tmp_path / "store").rglob("*"))


def test_a_failing_task_is_reported_with_its_key_and_error_and_the_others_finish(tmp_path):
    spec = {"name": "one-fails", "tasks": [{"type": "probe", "sweep": {"value": [1.0, 2.0, 3.0]}},
                                           {"type": "probe", "value": 9.0, "fail": "no luck today"}]}
    campaign = campaign_from_dict(spec)
    store = ResultStore(tmp_path / "store")
    report = run_campaign(campaign, store, progress=False)
    bad = campaign.tasks[3].key
    assert set(report.errors) == {bad}
    assert report.errors[bad]["error"] == "ProbeFailure: no luck today"
    assert "ProbeFailure" in report.errors[bad]["traceback"]
    assert len(report.results) == 3 and not report.complete
    assert store.failed() == {bad} and store.error(bad)["error"] == "ProbeFailure: no luck today"
    assert bad in report.summary() and "no luck today" in report.summary()
    # a rerun retries the failed task only (it fails again), the finished ones stay finished
    again = run_campaign(campaign, store, progress=False)
    assert again.executed == (bad,) and len(again.skipped) == 3


def test_a_worker_killed_mid_task_loses_nothing(tmp_path):
    """One task kills its own worker process (SIGKILL) on its first attempt; another task raises.

    The nanny restarts the worker, the scheduler reruns the killed task, every other task finishes, and
    the results equal a serial run of the same campaign (run after: the marker now exists, so the task
    no longer kills anything).
    """
    record, marker = tmp_path / "ran", tmp_path / "killed-once"
    tasks = [{"type": "probe", "work": 5000, "sleep_s": 0.3, "record_dir": str(record), "sweep": {"value": [1.0, 2.0, 3.0, 4.0, 5.0]}},
             {"type": "probe", "value": 6.0, "sleep_s": 0.3, "record_dir": str(record), "crash_marker": str(marker)},
             {"type": "probe", "value": 7.0, "fail": "raised on purpose", "record_dir": str(record)}]
    campaign = campaign_from_dict({"name": "kill", "tasks": tasks})
    crashing, failing = campaign.tasks[5].key, campaign.tasks[6].key
    distributed = run_campaign(campaign, tmp_path / "distributed", workers=2, progress=False)
    assert marker.exists()  # the worker really was killed
    assert _executions(record, crashing) >= 2  # killed once, then rerun
    assert set(distributed.errors) == {failing}
    assert distributed.errors[failing]["error"] == "ProbeFailure: raised on purpose"
    assert set(distributed.results) == {t.key for t in campaign.tasks} - {failing}
    assert ResultStore(tmp_path / "distributed").finished() == set(distributed.results)
    serial = run_campaign(campaign, tmp_path / "serial", workers=0, progress=False)
    assert serial.deterministic_results() == distributed.deterministic_results()
    assert distributed.results[crashing]["result"]["square"] == 36.0


def test_run_options_are_checked():
    campaign = campaign_from_dict(_probes([1.0], "ran"))
    with pytest.raises(ValueError, match="workers must be an integer in \\[0, 1024\\]"):
        run_campaign(campaign, None, workers=-1, progress=False)
    with pytest.raises(ValueError, match="not both"):
        run_campaign(campaign, None, workers=2, scheduler="tcp://127.0.0.1:8786", progress=False)
    with pytest.raises(ValueError, match="tcp://HOST:8786"):
        run_campaign(campaign, None, scheduler="localhost", progress=False)
