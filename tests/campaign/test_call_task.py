"""The ``call`` task: a study's own functions as campaign tasks (the Flexinol fit's five fits run this way)."""

from __future__ import annotations

import sys

import pytest

from sma_opt.campaign import campaign_from_dict, run_campaign
from sma_opt.campaign.tasks import CampaignError, task_from_dict

STUDY = '''
import numpy as np

def fold(left, scale=1.0):
    """A stand-in for one fit of a study: a deterministic function of its arguments (numpy in, lists out)."""
    x = np.arange(5.0) * scale
    return {"left": left, "value": float(np.sum(x ** 2) + left), "curve": x}
'''


@pytest.fixture()
def study(tmp_path, monkeypatch):
    (tmp_path / "toy_study.py").write_text(STUDY)
    monkeypatch.syspath_prepend(str(tmp_path))  # as a study script's folder is (problems/)
    yield "toy_study"
    sys.modules.pop("toy_study", None)


def test_a_call_task_returns_the_functions_value_and_its_key_follows_the_arguments(study):
    task = task_from_dict({"type": "call", "function": f"{study}:fold", "kwargs": {"left": 2, "scale": 0.5}})
    task.check()
    result = task.run()
    assert result["value"] == {"left": 2, "value": 0.25 * 30 + 2, "curve": [0.0, 0.5, 1.0, 1.5, 2.0]}
    assert result["timing"]["wall_s"] >= 0.0
    other = task_from_dict({"type": "call", "function": f"{study}:fold", "kwargs": {"left": 3, "scale": 0.5}})
    assert other.key != task.key and task_from_dict(task.to_dict()).key == task.key


def test_call_tasks_on_two_workers_equal_the_serial_run(study, tmp_path):
    spec = {"name": "toy", "tasks": [{"type": "call", "function": f"{study}:fold", "kwargs": {"left": k}}
                                     for k in range(4)]}
    serial = run_campaign(campaign_from_dict(spec), None, 0, progress=False)
    spread = run_campaign(campaign_from_dict(spec), tmp_path / "store", 2, progress=False)
    assert not serial.errors and not spread.errors
    values = {k: r["result"]["value"] for k, r in serial.results.items()}
    assert {k: r["result"]["value"] for k, r in spread.results.items()} == values
    assert sorted(v["left"] for v in values.values()) == [0, 1, 2, 3]


@pytest.mark.parametrize("function, says", [("no_colon", "must be 'module:name'"), ("a b:c", "must be 'module:name'"),
                                            ("math:", "must be 'module:name'"), (3, "must be 'module:name'")])
def test_a_malformed_function_is_named(function, says):
    with pytest.raises(CampaignError, match=says):
        task_from_dict({"type": "call", "function": function})


def test_what_the_function_names_is_checked_before_anything_runs(study):
    with pytest.raises(CampaignError, match="module 'no_such_study' cannot be imported"):
        task_from_dict({"type": "call", "function": "no_such_study:fold"}).check()
    with pytest.raises(CampaignError, match=f"module '{study}' has no 'unfold'"):
        task_from_dict({"type": "call", "function": f"{study}:unfold"}).check()
    with pytest.raises(CampaignError, match="is not a function"):
        task_from_dict({"type": "call", "function": "math:pi"}).check()
    with pytest.raises(CampaignError, match="call.kwargs must be an object"):
        task_from_dict({"type": "call", "function": "math:sqrt", "kwargs": [1]})
