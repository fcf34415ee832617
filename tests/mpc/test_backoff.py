"""Constraint back-off (issue 'Self-sensing ...', items 3 and 4): the NMPCs plan to the limits less the back-off, and
:func:`mpc.backoff.measure_backoff` finds a back-off with which every closed loop keeps the limits."""

from __future__ import annotations

import numpy as np
import pytest

from mpc import backoff
from mpc.converged import ConvergedMPC, ConvergedSettings
from mpc.nmpc import MpcError, MpcSettings, NonlinearMPC
from mpc.plant import single_spring_plant

LIMITS = [(0.06, 0.43)]


def test_settings_give_the_planned_bounds_and_check_the_back_offs():
    s = MpcSettings(temperature_backoff_K=12.0, stress_backoff_Pa=40e6)
    assert s.temperature_bound_K == pytest.approx(411.0) and s.stress_bound_Pa == pytest.approx(560e6)
    with pytest.raises(MpcError, match=r"MpcSettings.temperature_backoff_K must lie in \[0, 37.5\]"):
        MpcSettings(temperature_backoff_K=40.0)
    with pytest.raises(MpcError, match=r"MpcSettings.stress_backoff_Pa must lie in \[0, 3e\+08\]"):
        MpcSettings(stress_backoff_Pa=-1.0)


def test_rti_and_converged_nmpcs_constrain_the_backed_off_bounds():
    """The RTI's QP and the converged NMPC's NLP bound the predicted stress (1e8 Pa units) and temperature (100 K
    units) by the limits less the back-offs: exactly 0.5 and 0.2 of their units lower than without."""
    plant = single_spring_plant()
    meta = {"stress_Pa": float(plant.truth()["stress_Pa"]), "initial_state": list(plant.state)}
    plain = MpcSettings(compile=False, horizon=5)
    backed = MpcSettings(compile=False, horizon=5, stress_backoff_Pa=50e6, temperature_backoff_K=20.0)
    state = plant.state.copy()
    uba = []
    for settings in (plain, backed):
        rti = NonlinearMPC(plant.system.params, "single_spring", meta, LIMITS, settings=settings)
        rti.reset(state, [0.1])
        data = rti._qp_data(state, rti.X, rti.Z, rti.U, rti._references(0.0), rti.u_prev)
        uba.append(np.ravel(np.array(data[4])))
    n = plain.horizon  # one wire: N stress rows, then N temperature rows
    np.testing.assert_allclose(uba[0][:n] - uba[1][:n], 0.5, atol=1e-12)
    np.testing.assert_allclose(uba[0][n:] - uba[1][n:], 0.2, atol=1e-12)
    ubg = [ConvergedMPC(plant.system.params, "single_spring", meta, LIMITS, settings=settings,
                        solver=ConvergedSettings(compile=False))._ubg for settings in (plain, backed)]
    finite = np.isfinite(ubg[0]) & (ubg[0] > 0)  # the stress and temperature rows (the equalities' bounds are 0)
    np.testing.assert_allclose(np.sort(ubg[0][finite] - ubg[1][finite]), [0.2] * n + [0.5] * n, atol=1e-12)


def test_next_backoff_adds_the_excess_and_margin_over_the_response_and_refuses_beyond_the_range():
    assert backoff.next_backoff(5.0, -3.0, 2.0, 30.0) == 5.0  # held with the margin: unchanged
    assert backoff.next_backoff(5.0, -1.0, 2.0, 30.0) == pytest.approx(6.0)  # inside the limit, not the margin
    assert backoff.next_backoff(5.0, 3.0, 2.0, 30.0) == pytest.approx(10.0)
    assert backoff.next_backoff(5.0, 3.0, 2.0, 30.0, response=0.5) == pytest.approx(15.0)
    assert backoff.next_backoff(5.0, 3.0, 2.0, 30.0, response=0.01) == pytest.approx(25.0)  # at least 0.25
    assert backoff.next_backoff(5.0, 3.0, 2.0, 30.0, response=3.0) == pytest.approx(10.0)  # at most 1
    assert backoff.next_backoff(5.0, 30.0, 2.0, 30.0) is None


def _toy_round(peak_K: float, peak_MPa: float, gain: float = 0.8):
    """A plant whose peaks fall by ``gain`` times the back-off (K per K, MPa per MPa), two closed loops per round."""
    calls = []

    def run_round(changes):
        calls.append(dict(changes))
        b_K, b_MPa = changes["temperature_backoff_K"], 1e-6 * changes["stress_backoff_Pa"]
        return [{"peak_temperature_K": peak_K - gain * b_K - d, "peak_stress_MPa": peak_MPa - gain * b_MPa - d,
                 "true_tracking_rms_mm": 0.05 + 0.001 * b_K} for d in (0.0, 3.0)]

    return run_round, calls


def test_measure_backoff_raises_each_back_off_until_every_loop_keeps_the_limits():
    run_round, calls = _toy_round(433.0, 650.0)
    result = backoff.measure_backoff(run_round)
    assert result.held
    last = result.rounds[-1]
    assert last["peak_temperature_K"] <= 421.0 + 1e-9 and last["peak_stress_MPa"] <= 590.0 + 1e-9  # with the margins
    # first round: 10 K and 50 MPa beyond -> 12 K, 60 MPa; the plant gives back 0.8 of it: 423.4 K, 602 MPa; the
    # response measured, 0.8: +(0.4 + 2) / 0.8 K, +(2 + 10) / 0.8 MPa -> 15 K, 75 MPa: 421 K, 590 MPa
    assert result.temperature_backoff_K == pytest.approx(15.0) and result.stress_backoff_Pa == pytest.approx(75e6)
    assert len(calls) == 3 and calls[0] == {"temperature_backoff_K": 0.0, "stress_backoff_Pa": 0.0}
    assert result.changes == {"temperature_backoff_K": pytest.approx(15.0), "stress_backoff_Pa": pytest.approx(75e6)}


def test_a_round_just_inside_a_limit_is_raised_to_keep_the_margin():
    """422 K and 595 MPa keep the limits but not 2 K and 10 MPa inside them: both back-offs are raised until they do
    (session 16's opposing stress back-off stopped at 598 MPa on the training wires, and test wires went beyond)."""
    run_round, calls = _toy_round(422.0, 595.0, gain=1.0)
    result = backoff.measure_backoff(run_round)
    assert result.held and len(calls) >= 2
    assert result.temperature_backoff_K == pytest.approx(1.0, abs=1e-6)
    assert result.stress_backoff_Pa == pytest.approx(5e6, rel=1e-6)
    last = result.rounds[-1]
    assert last["peak_temperature_K"] <= 421.0 + 1e-9 and last["peak_stress_MPa"] <= 590.0 + 1e-9
    assert result.to_dict()["margin_K"] == backoff.MARGIN_K and result.to_dict()["margin_Pa"] == backoff.MARGIN_PA
    from mpc.bench_mpc import backoff_lines

    line = backoff_lines({"opposing": {"backoff": result.to_dict()}})[-1]
    assert line.startswith("- opposing: 1.0 K and 5 MPa, every limit held with 2 K and 10 MPa to spare on the training")


def test_a_limit_already_kept_gets_no_back_off():
    run_round, _ = _toy_round(410.0, 650.0)
    result = backoff.measure_backoff(run_round)
    assert result.held and result.temperature_backoff_K == 0.0 and result.stress_backoff_Pa > 0.0
    assert "temperature_backoff_K" not in result.changes


def test_measure_backoff_says_when_the_limits_cannot_be_kept():
    run_round, calls = _toy_round(480.0, 650.0)  # 57 K over: beyond the 37.5 K of the range
    result = backoff.measure_backoff(run_round)
    assert not result.held and len(calls) == 1 and result.temperature_backoff_K == 0.0
    run_round, calls = _toy_round(433.0, 650.0, gain=0.1)  # the plant barely responds: beyond the range after 2
    result = backoff.measure_backoff(run_round)
    assert not result.held and len(calls) == 2
    assert result.rounds[-1]["temperature_backoff_K"] == result.temperature_backoff_K == 12.0  # the last one run
    run_round, calls = _toy_round(433.0, 650.0, gain=0.5)  # the rounds run out
    result = backoff.measure_backoff(run_round, rounds=2)
    assert not result.held and len(calls) == 2 and result.temperature_backoff_K == 12.0
    with pytest.raises(ValueError, match="rounds must be an integer in"):
        backoff.measure_backoff(run_round, rounds=0)
    with pytest.raises(ValueError, match="ran no closed loop"):
        backoff.measure_backoff(lambda changes: [])


def test_the_rows_rti_settings_join_the_tuned_settings_and_the_back_off():
    from mpc.bench_mpc import rti_changes

    tuned = {"observer": {"changes": {"power_change_scale_W": 0.5}}, "adaptive": {"changes": {}}}
    backed = {"temperature_backoff_K": 14.0, "stress_backoff_Pa": 0.0, "held": True, "rounds": []}
    assert rti_changes(tuned) == {"observer": {"power_change_scale_W": 0.5}}
    assert rti_changes(tuned, backed) == {"observer": {"power_change_scale_W": 0.5},
                                          "adaptive": {"temperature_backoff_K": 14.0}}  # the zero one left out
    tuned["adaptive"]["changes"] = {"power_change_scale_W": 0.1}
    assert rti_changes(tuned, backed)["adaptive"] == {"power_change_scale_W": 0.1, "temperature_backoff_K": 14.0}


def test_the_population_back_off_runs_the_self_calibrated_rti_with_its_settings_and_the_back_offs(monkeypatch):
    """mpc.montecarlo.measure_backoff: every rig and set point per round, the RTI of each rig on the tuned settings
    plus the round's back-offs (the zero ones left out), the plant's peaks falling 0.5 K per K of back-off."""
    from types import SimpleNamespace

    from mpc import montecarlo as mc

    asked, runs = [], []

    class Rig:
        def __init__(self, hot_K):
            self.hot_K = hot_K

        def adaptive_rti(self, task, changes=None):
            asked.append(dict(changes or {}))
            return SimpleNamespace(settings=mc.nmpc_settings("opposing", changes), rig=self)

    def run_one(rig, task, estimator, control, scenario, duration_s, compute_delay=True, whole_period=False):
        runs.append((estimator, scenario))
        peak = rig.hot_K - 0.5 * control.settings.temperature_backoff_K
        return SimpleNamespace(metrics=lambda: {"peak_temperature_K": peak, "peak_stress_MPa": 500.0,
                                                "true_tracking_rms_mm": 0.05})

    monkeypatch.setattr(mc, "run_one", run_one)
    task = mc.Task("opposing", ((0.0, 0.35), (0.0, 0.35)))
    result = mc.measure_backoff(task, [Rig(430.0), Rig(420.0)], ("1.0 Hz", "Step"), 2.0,
                                {"power_change_scale_W": 0.5, "temperature_backoff_K": 99.0})
    # 7 K over: 9 K of back-off takes the hotter wire to 425.5 K; the response 0.5: +(2.5 + 2) / 0.5 -> 18 K: 421 K
    assert result.held and result.temperature_backoff_K == pytest.approx(18.0) and result.stress_backoff_Pa == 0.0
    assert len(runs) == 3 * 2 * 2 and {e for e, _ in runs} == {"adaptive"}
    assert asked[0] == {"power_change_scale_W": 0.5}  # the tuned settings; a back-off in them is the rounds' to set
    assert asked[-1] == {"power_change_scale_W": 0.5, "temperature_backoff_K": pytest.approx(18.0)}
