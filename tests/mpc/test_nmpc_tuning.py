"""The RTI NMPC's settings tuned like the PI/PID's gains: the search, its plumbing to the controllers and tasks."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from mpc import montecarlo as mc
from sma_opt.campaign.tasks import CampaignError, task_from_dict


class _Stub:
    """An NMPC stand-in that remembers its settings."""

    def __init__(self, settings) -> None:
        self.settings = settings


def _fake_runs(monkeypatch, best_scale: float):
    """Stub the NMPC builds and the runs: a run's error is |power_change_scale_W - best_scale| + 0.01 mm."""
    monkeypatch.setattr(mc, "model_controllers",
                        lambda task, kinds, compile_nlp=True, rti_changes=None:
                        {"rti": _Stub(mc.nmpc_settings(task.system, rti_changes))})
    runs = []

    def run_one(rig, task, estimator, control, scenario, duration_s, compute_delay=True, whole_period=False):
        runs.append((rig, estimator, control, scenario))
        error = abs(control.settings.power_change_scale_W - best_scale) + 0.01
        return SimpleNamespace(metrics=lambda: {"true_tracking_rms_mm": error})

    monkeypatch.setattr(mc, "run_one", run_one)
    return runs


class _Rig:
    """A rig stand-in whose adaptive RTI is the stub on its settings (as Rig.adaptive_rti builds them)."""

    system = "single_spring"

    def __init__(self) -> None:
        self.asked = []

    def adaptive_rti(self, task, changes=None):
        self.asked.append(changes)
        return _Stub(mc.nmpc_settings(self.system, changes))


TASK = mc.Task("single_spring", ((0.0, 0.43),))
CANDIDATES = [{}, {"power_change_scale_W": 0.05}, {"power_change_scale_W": 0.8}]


@pytest.mark.parametrize("estimator", ["observer", "adaptive"])
def test_the_search_picks_the_candidate_of_least_true_error(monkeypatch, estimator):
    runs = _fake_runs(monkeypatch, best_scale=0.7)
    rigs = [_Rig(), _Rig()]
    result = mc.tune_nmpc(TASK, rigs, estimator, CANDIDATES, ("1.0 Hz", "Step"), 2.0)
    assert result["changes"] == {"power_change_scale_W": 0.8}
    # two set points with the same errors: their geometric mean is that error
    assert result["cost"] == pytest.approx(0.1 + 0.01)
    assert [e["cost"] for e in result["evaluations"]] == pytest.approx([0.51, 0.66, 0.11])
    assert result["evaluations"][2]["by_scenario"] == pytest.approx({"1.0 Hz": 0.11, "Step": 0.11})
    assert len(runs) == 3 * 2 * 2  # every candidate on every training wire and set point
    if estimator == "adaptive":  # each wire's own calibrated NMPC, with the candidate's settings
        assert rigs[0].asked == [c for c in CANDIDATES for _ in ("1.0 Hz", "Step")]
    else:  # the shared nominal NMPC, built once per candidate
        assert rigs[0].asked == [] and len({id(r[2]) for r in runs}) == 3
    single = mc.tune_nmpc(TASK, rigs, estimator, CANDIDATES, ("1.0 Hz",), 2.0)  # one set point: the mean, in mm
    assert [e["cost"] for e in single["evaluations"]] == pytest.approx([0.51, 0.66, 0.11])
    assert single["cost_rule"] == "mean error (mm)"


def test_a_candidate_outside_the_tunable_settings_fails_before_any_run(monkeypatch):
    runs = _fake_runs(monkeypatch, best_scale=0.2)
    with pytest.raises(ValueError, match=r"NMPC settings \['horizon'\] cannot be changed; allowed: power_change_scale_W"):
        mc.tune_nmpc(TASK, [_Rig()], "observer", [{}, {"horizon": 40}], ("1.0 Hz",), 2.0)
    with pytest.raises(ValueError, match="tune_nmpc estimator must be 'observer' or 'adaptive'"):
        mc.tune_nmpc(TASK, [_Rig()], "mapping", CANDIDATES, ("1.0 Hz",), 2.0)
    assert runs == []


def test_controller_for_hands_each_estimators_settings_to_its_rti():
    rig, built = _Rig(), []

    def shared(kind, changes=None):
        built.append((kind, changes))
        return _Stub(mc.nmpc_settings("single_spring", changes))

    changes = {"observer": {"power_change_scale_W": 0.4}, "adaptive": {"tracking_integral_per_s": 10.0}}
    assert mc.controller_for(rig, TASK, "observer", "rti", {}, shared, changes).settings.power_change_scale_W == 0.4
    assert mc.controller_for(rig, TASK, "adaptive", "rti", {}, shared, changes).settings.tracking_integral_per_s == 10
    mc.controller_for(rig, TASK, "observer", "converged", {}, shared, changes)
    mc.controller_for(rig, TASK, "observer", "rti", {}, shared, None)
    assert built == [("rti", {"power_change_scale_W": 0.4}), ("converged", None), ("rti", None)]
    assert rig.asked == [{"tracking_integral_per_s": 10.0}]


def test_the_mc_wire_task_checks_its_nmpc_settings_and_leaves_them_out_at_default():
    base = {"type": "mc_wire", "gains": {"mapping": [1.0, 0.0, 0.0]}, "runs": [["1.0 Hz", "mapping", "pid"]]}
    assert "nmpc_settings" not in task_from_dict(base).to_dict()  # the keys of earlier stores stay
    tuned = task_from_dict({**base, "nmpc_settings": {"adaptive": {"power_change_scale_W": 0.4}}})
    assert tuned.to_dict()["nmpc_settings"] == {"adaptive": {"power_change_scale_W": 0.4}}
    backed_off = {"adaptive": {"power_change_scale_W": 0.4, "temperature_backoff_K": 12.0, "stress_backoff_Pa": 8e7}}
    assert task_from_dict({**base, "nmpc_settings": backed_off}).to_dict()["nmpc_settings"] == backed_off  # Pa too
    assert tuned.key != task_from_dict(base).key
    with pytest.raises(CampaignError, match="mc_wire.nmpc_settings.adaptive setting must be one of"):
        task_from_dict({**base, "nmpc_settings": {"adaptive": {"horizon": 40}}})
    with pytest.raises(CampaignError, match="mc_wire.nmpc_settings estimator must be one of"):
        task_from_dict({**base, "nmpc_settings": {"laser": {}}})
    with pytest.raises(CampaignError, match=r"mc_wire.nmpc_settings.observer.power_weight must"):
        task_from_dict({**base, "nmpc_settings": {"observer": {"power_weight": -1.0}}})
    # an estimator without changes is the defaults, and keys the task as they do
    assert task_from_dict({**base, "nmpc_settings": {"observer": {}}}).key == task_from_dict(base).key
    # the settings' own ranges are checked before anything runs (the campaign file is refused)
    from sma_opt.campaign import campaign_from_dict

    with pytest.raises(CampaignError, match=r"mc_wire.nmpc_settings.adaptive: MpcSettings.tracking_integral_max_m "
                                            r"must lie in \[0, 0.01\]"):
        campaign_from_dict({"name": "x", "tasks": [{**base, "nmpc_settings": {
            "adaptive": {"tracking_integral_max_m": 0.5}}}]})


def test_a_campaign_task_hands_its_nmpc_settings_to_the_controllers(monkeypatch):
    """mc_campaign.wire_runs (what an mc_wire task runs) passes the plan's nmpc_settings to controller_for, and the
    shared RTI it builds is keyed by them."""
    import numpy as np

    from mpc import mc_campaign

    asked, built = [], []

    def controller_for(rig, task, estimator, controller, gains, shared, nmpc_changes=None):
        asked.append((estimator, nmpc_changes))
        return shared("rti", (nmpc_changes or {}).get(estimator))

    def nmpc(task, kind, cycles, compile_nlp, changes=None):
        built.append(changes)
        return SimpleNamespace(failures=0, compiled=True)

    monkeypatch.setattr(mc, "controller_for", controller_for)
    monkeypatch.setattr(mc_campaign, "nmpc", nmpc)
    monkeypatch.setattr(mc, "run_one", lambda *a, **k: SimpleNamespace(
        metrics=lambda: {"true_tracking_rms_mm": 0.1}, period_s=0.0025, compute_s=np.zeros(4)))
    changes = {"adaptive": {"power_change_scale_W": 0.5}}
    plan = {"duration_s": 1.0, "calibration_cycles": 2, "compute_delay": False, "gains": {},
            "converged_compile": True, "nmpc_settings": changes}
    mc_campaign.wire_runs(plan, [("1.0 Hz", "adaptive", "rti"), ("1.0 Hz", "observer", "rti")], None, TASK)
    assert asked == [("adaptive", changes), ("observer", changes)]
    assert built == [{"power_change_scale_W": 0.5}, None]


def test_model_controllers_builds_the_converged_nmpc_on_its_settings_changes():
    """The known-plant reference (mpc.bench_mpc.known_plant_rows) reaches the converged NMPC's grid through
    ``converged_changes``; without them it keeps the system's defaults; a name it cannot take is refused."""
    task = mc.nominal_task("single_spring", 2)
    fine = mc.model_controllers(task, ("converged",), False,
                                converged_changes={"fine_intervals": 10, "fine_interval_s": 0.01})["converged"]
    assert fine.settings.fine_intervals == 10 and fine.settings.interval_lengths_s[0] == pytest.approx(0.01)
    assert fine.settings.horizon_s == pytest.approx(mc.nmpc_settings("single_spring").horizon_s, rel=1e-12)
    default = mc.model_controllers(task, ("converged",), False)["converged"]
    assert default.settings == mc.nmpc_settings("single_spring")
    with pytest.raises(ValueError, match="cannot be changed"):
        mc.model_controllers(task, ("converged",), False, converged_changes={"horizon": 40})


def test_on_several_set_points_a_large_error_set_point_does_not_outweigh_the_others(monkeypatch):
    """2 Hz errors ten times 1 Hz's: the arithmetic mean would choose by 2 Hz alone; the geometric mean weighs a 20 %
    gain at 1 Hz as a 20 % gain at 2 Hz, whatever the candidates' order; a candidate lost on one set point loses."""
    errors = {"1.0 Hz": {0.3: 0.010, 0.5: 0.005}, "2.0 Hz": {0.3: 0.100, 0.5: 0.110}}
    monkeypatch.setattr(mc, "model_controllers",
                        lambda task, kinds, compile_nlp=True, rti_changes=None:
                        {"rti": _Stub(mc.nmpc_settings(task.system, rti_changes))})

    def run_one(rig, task, estimator, control, scenario, duration_s, compute_delay=True, whole_period=False):
        error = errors[scenario][control.settings.power_change_scale_W]
        return SimpleNamespace(metrics=lambda: {"true_tracking_rms_mm": error})

    monkeypatch.setattr(mc, "run_one", run_one)
    candidates = [{"power_change_scale_W": 0.3}, {"power_change_scale_W": 0.5}]
    result = mc.tune_nmpc(TASK, [_Rig()], "observer", candidates, ("1.0 Hz", "2.0 Hz"), 2.0)
    assert result["changes"] == {"power_change_scale_W": 0.5}  # 1 Hz halved, 2 Hz 10 % worse
    assert result["cost"] == pytest.approx((0.005 * 0.110) ** 0.5)
    assert result["cost_rule"] == "geometric mean over the set points of the mean error (mm)"
    reordered = mc.tune_nmpc(TASK, [_Rig()], "observer", candidates[::-1], ("1.0 Hz", "2.0 Hz"), 2.0)
    assert reordered["changes"] == result["changes"]  # the candidates' order does not matter
    errors["2.0 Hz"][0.3] = float("inf")  # lost on one set point: out, however good elsewhere
    errors["1.0 Hz"][0.3] = 0.0001
    errors["2.0 Hz"][0.5] = 0.5
    assert mc.tune_nmpc(TASK, [_Rig()], "observer", candidates, ("1.0 Hz", "2.0 Hz"), 2.0)["changes"] == \
        {"power_change_scale_W": 0.5}
    with pytest.raises(ValueError, match="at least one set point"):
        mc.tune_nmpc(TASK, [_Rig()], "observer", candidates, (), 2.0)
