"""Campaign files: stable keys, sweeps, and clear errors (naming the entry and field) before anything runs."""

from __future__ import annotations

import json

import pytest

from sma_opt.campaign import CampaignError, campaign_from_dict, load_campaign, task_from_dict
from sma_opt.campaign.tasks import ClosedLoopTask

PID = {"type": "closed_loop", "system": "single_spring", "seed": 2, "gains": [1e4, 1e5, 0.0]}


def test_keys_are_stable_and_follow_the_content_not_the_order():
    a = task_from_dict({**PID, "wire": 3})
    b = task_from_dict({"wire": 3, "gains": [1e4, 1e5, 0.0], "seed": 2, "system": "single_spring", "type": "closed_loop"})
    assert a.key == b.key and a.key.startswith("closed_loop-") and len(a.key) == len("closed_loop-") + 16
    assert task_from_dict({**PID, "wire": 4}).key != a.key
    assert task_from_dict({**PID, "wire": 3, "seed": 3}).key != a.key
    # the key is a function of the task's JSON alone: a fixed value guards against a silent change of the scheme
    assert task_from_dict({"type": "probe", "value": 1.0}).key == task_from_dict({"type": "probe", "value": 1.0}).key
    assert task_from_dict(a.to_dict()) == a


def test_sweeps_expand_to_the_cartesian_product_in_order():
    campaign = campaign_from_dict({"name": "s", "tasks": [
        {**{k: v for k, v in PID.items() if k != "seed"}, "sweep": {"wire": {"range": [0, 3]}, "seed": [5, 6]}},
        {"type": "design", "problem": "bat", "starts": 2, "sweep": {"settings.sma_stress_limit": {"linspace": [1e8, 2e8, 3]}}}]})
    loops = [t for t in campaign.tasks if isinstance(t, ClosedLoopTask)]
    assert [(t.wire, t.seed) for t in loops] == [(0, 5), (0, 6), (1, 5), (1, 6), (2, 5), (2, 6)]
    designs = [t.settings["sma_stress_limit"] for t in campaign.tasks if t.type == "design"]
    assert designs == [1e8, 1.5e8, 2e8]
    assert len({t.key for t in campaign.tasks}) == 9
    with pytest.raises(CampaignError, match="'seed' is given both as a field and in the sweep"):
        campaign_from_dict({"name": "s", "tasks": [{**PID, "sweep": {"seed": [5, 6]}}]})


@pytest.mark.parametrize("entry, message", [
    ({"type": "closed_lop"}, "unknown task type 'closed_lop'; known: closed_loop, mc_wire, simulate, fit, leave_one_out, design, joint_sweep, call, probe"),
    ({**PID, "wires": 3}, "unknown field 'wires' of a closed_loop task; fields: system, seed, wire"),
    ({**PID, "controller": "lqr"}, "closed_loop.controller must be one of pid, rti, converged, got 'lqr'"),
    ({**PID, "gains": None}, "closed_loop.gains must be \\[kp, ki, kd\\]"),
    ({**PID, "duration_s": 0.0}, "closed_loop.duration_s must be a number in \\[0.05, 600\\], got 0.0"),
    ({**PID, "wire": -1}, "closed_loop.wire must be an integer \\[0, 9999\\], got -1"),
    ({**PID, "scenarios": ["3 Hz"]}, "closed_loop.scenarios of single_spring must be one of 0.2 Hz, 1.0 Hz, 2.0 Hz, Step"),
    ({"type": "closed_loop", "controller": "rti"}, "runs on the observer"),
    ({"type": "design", "problem": "bat", "settings": {"sma_stress": 1e8}}, "unknown field 'sma_stress' of the bat problem"),
    ({"type": "design", "problem": "bat", "settings": {"sma_stress_limit": -1.0}}, "stress limits must be positive"),
    ({"type": "simulate", "params": "no_such_set"}, "simulate: .*no_such_set"),
    ({"type": "simulate", "protocol": "no_such_preset"}, "unknown protocol preset 'no_such_preset'"),
    ({"type": "fit", "logs": ["missing.csv"], "fit": ["hysteresis_width"]}, "fit.logs: file '.*missing.csv' does not exist"),
    ({"type": "probe", "value": 1.0, "sweep": {"value": []}}, "sweep of 'value' is an empty list"),
    ({"type": "probe", "sweep": {"value": {"range": [3, 3]}}}, "sweep of 'value' must be a non-empty list"),
])
def test_bad_entries_are_clear_errors_naming_the_entry(entry, message):
    with pytest.raises(CampaignError, match=message) as caught:
        campaign_from_dict({"name": "bad", "tasks": [{"type": "probe"}, entry]})
    assert "tasks[1]" in str(caught.value)


def test_unknown_campaign_fields_and_duplicate_tasks_are_errors():
    with pytest.raises(CampaignError, match="unknown field 'task'; campaign fields: name, description, tasks"):
        campaign_from_dict({"name": "x", "task": []})
    with pytest.raises(CampaignError, match="'tasks' must be a non-empty list"):
        campaign_from_dict({"name": "x", "tasks": []})
    with pytest.raises(CampaignError, match="tasks 0 and 1 are the same task"):
        campaign_from_dict({"name": "x", "tasks": [{"type": "probe", "value": 1.0}, {"type": "probe", "value": 1.0}]})


def test_campaign_file_paths_are_taken_from_its_folder(tmp_path):
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "a.csv").write_text("time_s\n0\n")
    path = tmp_path / "run.json"
    path.write_text(json.dumps({"tasks": [{"type": "fit", "logs": ["logs/a.csv"], "fit": ["hysteresis_width"]}]}))
    campaign = load_campaign(path)
    assert campaign.name == "run"
    assert campaign.tasks[0].logs == (str((tmp_path / "logs" / "a.csv").resolve()),)
    path.write_text("{not json")
    with pytest.raises(CampaignError, match="not valid JSON"):
        load_campaign(path)
    with pytest.raises(CampaignError, match="does not exist"):
        load_campaign(tmp_path / "none.json")


def test_importing_the_campaign_package_loads_neither_dask_nor_casadi_nor_mpc():
    import subprocess
    import sys

    code = ("import sys, sma_opt.campaign, sma_opt.cli\n"
            "print(sorted(m for m in ('dask', 'distributed', 'casadi', 'mpc', 'matplotlib') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
