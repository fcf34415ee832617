"""The design studies and leave-one-out fits as campaigns: 2 local workers give exactly the serial run's numbers.

One campaign (module fixture, about 30 s): a reduced design study (two sweeps, three points of the
bat front, one of them infeasible and recorded as such) and a leave-one-out over the three Flexinol
logs (a coarse single-crystal fit). The serial references are computed here by the functions the
serial paths call (problems/design_studies.py's ``serial_rows``; ``fit`` and ``predict``), not by the
task code, and every comparison is exact (canonical JSON text, so NaN and infinity compare too).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sma_opt.campaign import campaign_from_dict, load_campaign, run_campaign, task_from_dict
from sma_opt.campaign.tasks import CampaignError, canonical_json
from sma_opt.data import FLEXINOL_CONSTANT_STRESS
from sma_opt.design.studies import BASE, SWEEPS, study_campaign, study_from_results

ROOT = Path(__file__).resolve().parents[2]
SWEPT = {"eps": SWEEPS["eps"], "c": SWEEPS["c"]}  # c: its short joints cannot reach the strain (NaN rows)
LIMITS = (1e5, 120e6, 150e6)  # 0.1 MPa: no bending worth the name (infeasible, recorded)
STARTS, SEED = 2, 11
LOGS = [str(FLEXINOL_CONSTANT_STRESS / f"filtered_data_{s}MPa.txt") for s in (50, 100, 150)]
FOLD = {"type": "leave_one_out", "logs": LOGS, "system": "constant_stress", "params": "furst2012_tensile_100um",
        "fit": ["transformation_stress_low", "hysteresis_width", "transformation_strain"], "every": 16,
        "estimate_start": True}


@pytest.fixture(scope="module")
def campaign_run(tmp_path_factory):
    study = study_campaign(SWEPT, LIMITS, STARTS, SEED, BASE)
    folds = {**FOLD, "sweep": {"held_out": {"range": [0, 3]}}}
    campaign = campaign_from_dict({"name": "use", "tasks": study["tasks"] + [folds]})
    report = run_campaign(campaign, tmp_path_factory.mktemp("store"), workers=2, progress=False)
    return campaign, report


def test_design_study_campaign_equals_the_serial_rows(campaign_run, problem_script):
    campaign, report = campaign_run
    assert report.errors == {} and report.complete
    study = campaign_from_dict(study_campaign(SWEPT, LIMITS, STARTS, SEED, BASE))
    sweeps, front = study_from_results(study, report.results)
    serial_sweeps, serial_front = problem_script("design_studies").serial_rows(SWEPT, LIMITS, STARTS, SEED)
    assert canonical_json(sweeps) == canonical_json(serial_sweeps)
    assert canonical_json(front) == canonical_json(serial_front)
    assert len(sweeps["eps"]) == 21 and np.isnan(sweeps["c"][0][1])  # real rows, NaN where out of reach
    assert np.isnan(front[0][1]) and front[1][1] < front[2][1]  # infeasible at 0.1 MPa; more stress, more bending
    workers = {report.results[t.key]["worker"] for t in campaign.tasks}
    assert len(workers) == 2


def test_infeasible_front_point_is_a_result_not_an_error(campaign_run):
    campaign, report = campaign_run
    (task,) = [t for t in campaign.tasks if t.type == "design" and t.settings["sma_stress_limit"] == 1e5]
    result = report.results[task.key]["result"]
    assert result["feasible"] is False and "no bending worth the name" in result["reason"]
    strict = task_from_dict({**task.to_dict(), "infeasible": "error"})
    from sma_opt.design.bat import DesignError

    with pytest.raises(DesignError):
        strict.run()


def test_leave_one_out_campaign_equals_serial_fits(campaign_run):
    from sma_opt.identify.fit import FitSettings, fit, predict
    from sma_opt.identify.logs import read_flexinol_constant_stress
    from sma_opt.parameters import load_parameters

    campaign, report = campaign_run
    folds = [t for t in campaign.tasks if t.type == "leave_one_out"]
    assert [t.held_out for t in folds] == [0, 1, 2]
    logs = [read_flexinol_constant_stress(p).every(16) for p in LOGS]
    settings = FitSettings(progress=False, estimate_start=True)
    for task in folds:
        result = report.results[task.key]["result"]
        others = [log for i, log in enumerate(logs) if i != task.held_out]
        serial = fit(others, "constant_stress", load_parameters("furst2012_tensile_100um"), FOLD["fit"], {}, settings)
        test = logs[task.held_out]
        assert result["held_out"]["name"] == test.name
        assert result["held_out_rms"] == predict(test, "constant_stress", serial.parameters, settings)["rms"][test.name]
        assert {n: result["parameters"][n]["value"] for n in FOLD["fit"]} == serial.values
        assert set(result["rms"]) == {log.name for log in others}  # fitted on the other two logs only
    rms = [report.results[t.key]["result"]["held_out_rms"]["strain"] for t in folds]
    assert len(set(rms)) == 3 and all(0.0 < r < 0.05 for r in rms)


def test_leave_one_out_fields_are_checked():
    with pytest.raises(CampaignError, match="held_out must be an integer \\[0, 2\\]"):
        task_from_dict({**FOLD, "held_out": 3})
    with pytest.raises(CampaignError, match="at least two logs"):
        task_from_dict({**FOLD, "logs": LOGS[:1]})


def test_joint_sweep_fields_are_checked():
    with pytest.raises(CampaignError, match="joint_sweep.parameter must be one of"):
        task_from_dict({"type": "joint_sweep", "parameter": "d", "values": [1.0]})
    with pytest.raises(CampaignError, match="misses"):
        task_from_dict({"type": "joint_sweep", "base": {"eps": 0.02}, "parameter": "eps", "values": [0.02]})
    with pytest.raises(CampaignError, match="design.infeasible must be one of error, record"):
        task_from_dict({"type": "design", "infeasible": "skip"})


def test_added_design_field_keeps_the_keys_of_earlier_tasks():
    task = task_from_dict({"type": "design", "problem": "bat", "settings": {"sma_stress_limit": 1.5e8}, "starts": 6,
                           "seed": 11})
    assert "infeasible" not in task.to_dict()
    assert task.key == "design-02cbc64da4507cc0"  # the key this task had before the field existed
    recorded = task_from_dict({**task.to_dict(), "infeasible": "record"})
    assert recorded.key != task.key and recorded.to_dict()["infeasible"] == "record"


def test_example_campaign_files_load():
    folds = load_campaign(ROOT / "problems" / "flexinol_leave_one_out.campaign.json")
    assert [t.held_out for t in folds.tasks] == [0, 1, 2]
    assert all(Path(p).is_file() for t in folds.tasks for p in t.logs)
