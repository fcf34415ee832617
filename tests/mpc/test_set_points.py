"""Set points from each wire's own calibrated stroke (mpc.montecarlo.wire_task; the benchmark's plan "set_points")."""

from __future__ import annotations

import types

import numpy as np
import pytest

from mpc import bench_mpc
from mpc import montecarlo as mc
from sma_opt.campaign.tasks import CampaignError, MonteCarloWireTask
from sma_opt.sensing import LinearMapping

#: The nominal single spring's task as the benchmark has it (0.35 of a 0.997 mm stroke about -0.498 mm).
NOMINAL = mc.Task("single_spring", ((0.06, 0.427),), -0.4984e-3, 0.3488e-3)


def _rig(stroke_m: float, system: str = "single_spring", wire=object()):
    """A rig as far as the set points read it: a calibrated mapping of ``stroke_m`` from the lock, a test wire."""
    mapping = LinearMapping(-1e-3, 1.0, 0.03, 0.426, -stroke_m, 0.0)
    return types.SimpleNamespace(system=system, mapping=mapping, wire=wire, plant=None, start=(np.zeros(3), 7.0))


def test_a_short_wire_is_asked_for_the_share_of_its_own_stroke_that_the_nominal_wire_is_of_its():
    short = _rig(0.6066e-3)  # test wire 3 of the benchmark's seed: the nominal set points go to -0.847 mm
    task = mc.wire_task(mc.replace(NOMINAL, set_points="wire"), short)
    assert task.centre_m == pytest.approx(-0.3033e-3) and task.amplitude_m == pytest.approx(0.35 * 0.6066e-3)
    assert task.limits == NOMINAL.limits and task.set_points == "wire"
    lowest, highest = task.centre_m - task.amplitude_m, task.centre_m + task.amplitude_m
    assert lowest == pytest.approx(-0.85 * 0.6066e-3) and highest == pytest.approx(-0.15 * 0.6066e-3)
    assert NOMINAL.centre_m - NOMINAL.amplitude_m < -short.mapping.full_scale_m  # beyond the wire's stroke


def test_the_nominal_rule_the_nominal_rig_and_the_fixed_set_points_of_the_other_systems_are_left_alone():
    short = _rig(0.6e-3)
    assert mc.wire_task(NOMINAL, short) is NOMINAL
    wired = mc.replace(NOMINAL, set_points="wire")
    assert mc.wire_task(wired, _rig(0.6e-3, wire=None)) is wired
    opposing = mc.Task("opposing", ((0.05, 0.35),) * 2, set_points="wire")
    assert mc.wire_task(opposing, _rig(0.6e-3, system="opposing")) is opposing
    with pytest.raises(ValueError, match="set_points must be one of nominal, wire"):
        mc.Task("single_spring", ((0.06, 0.4),), set_points="stroke")


@pytest.mark.parametrize("rule, centre, amplitude", [("nominal", -0.4984e-3, 0.3488e-3),
                                                      ("wire", -0.35e-3, 0.35 * 0.7e-3)])
def test_a_run_follows_the_wires_set_points_under_the_wire_rule(monkeypatch, rule, centre, amplitude):
    seen = {}

    def loop(plant, estimate, controller, reference, duration_s, limits, **kwargs):
        t = 7.0 + np.linspace(0.0, 1.0, 401)  # one period of the 1 Hz sinusoid from the rig's start
        seen["values"] = np.array([reference(s) for s in t])
        return "ran"

    monkeypatch.setattr(mc, "run_closed_loop", loop)
    assert mc._run_from_start(_rig(0.7e-3), mc.replace(NOMINAL, set_points=rule), lambda r, p: 0.0,
                              lambda target, measured: np.zeros(1), "1.0 Hz", 1.0, False) == "ran"
    values = seen["values"]
    assert values.min() == pytest.approx(centre - amplitude, abs=1e-8)
    assert values.max() == pytest.approx(centre + amplitude, abs=1e-8)


def test_the_benchmark_plans_take_each_wires_stroke_and_a_plan_without_the_key_the_nominal_wires(monkeypatch):
    monkeypatch.setattr(mc, "nominal_task", lambda system, cycles=5: NOMINAL)
    assert bench_mpc.plan_task(bench_mpc.FULL, "single_spring", 2).set_points == "wire"
    assert bench_mpc.plan_task(bench_mpc.QUICK, "single_spring", 2).set_points == "wire"
    assert bench_mpc.plan_task({}, "single_spring", 2).set_points == "nominal"
    assert bench_mpc.plan_task({"set_points": {"single_spring": "wire"}}, "opposing", 2).set_points == "nominal"


def test_a_spliced_system_writes_its_rule_into_the_plan_one_value_while_the_systems_agree():
    plan = {"systems": ["single_spring", "opposing", "nozzle"]}
    bench_mpc._splice_plan_entry(plan, {"set_points": "wire"}, "set_points", "single_spring", "nominal")
    assert plan["set_points"] == {"single_spring": "wire", "opposing": "nominal", "nozzle": "nominal"}
    for system in ("opposing", "nozzle"):
        bench_mpc._splice_plan_entry(plan, {"set_points": "wire"}, "set_points", system, "nominal")
    assert plan["set_points"] == "wire"


def test_the_campaign_task_carries_the_rule_and_refuses_an_unknown_one():
    runs = (("1.0 Hz", "mapping", "pid"),)
    task = MonteCarloWireTask(gains={"mapping": (1.0, 1.0, 0.0)}, runs=runs, set_points="wire")
    assert task.to_dict()["set_points"] == "wire"
    assert "set_points" not in MonteCarloWireTask(gains={"mapping": (1.0, 1.0, 0.0)}, runs=runs).to_dict()
    with pytest.raises(CampaignError, match="set_points"):
        MonteCarloWireTask(gains={"mapping": (1.0, 1.0, 0.0)}, runs=runs, set_points="stroke")
