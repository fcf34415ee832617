"""simulate(): force balance at every sample, rest states, agreement with scipy Radau, results and CSV."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

from sma_opt.parameters import load_parameters
from sma_opt.protocols import (AlternatingActuation, ConstantOpposingPower, PowerSeries, PreStrain, PreStress, PreTreatment,
                               Protocol, Rest, TrianglePower, preset)
from sma_opt.simulate import SimulationError, SimulationSettings, simulate
from sma_opt.systems import OpposingPair


@pytest.fixture(scope="module")
def opposing_params():
    return load_parameters("furst2012_opposing")


@pytest.fixture(scope="module")
def opposing_run(opposing_params):
    protocol = Protocol((PreTreatment(0.3), PreStrain(0.0333), Rest(2.0), AlternatingActuation(0.3, 0.2, 2)))
    return simulate("opposing", opposing_params, protocol)


def test_opposing_force_balance_at_every_sample(opposing_run, opposing_params):
    df = opposing_run.to_dataframe()
    locked = df[df.segment == df.segment.max()]
    eps_p = locked.strain_1.iloc[0]
    k, length = opposing_params["spring_stiffness"], opposing_params["wire_length"]
    np.testing.assert_allclose(locked.strain_1 + locked.strain_2, 2 * eps_p, atol=1e-12)
    spring = k * length * (locked.strain_1 - eps_p)
    np.testing.assert_allclose(locked.force_N_1, locked.force_N_2 - spring, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(locked.displacement_m, length * locked.strain_1, rtol=1e-12)


def test_opposing_stroke_and_fractions(opposing_run):
    df = opposing_run.to_dataframe()
    locked = df[df.segment == df.segment.max()]
    stroke = locked.strain_1.max() - locked.strain_1.min()
    assert stroke > 0.02  # both wires actuate in turn
    for wire in (1, 2):
        assert df[f"x_plus_{wire}"].min() >= -1e-7 and df[f"x_minus_{wire}"].min() >= -1e-7
        assert (df[f"x_plus_{wire}"] + df[f"x_minus_{wire}"]).max() <= 1 + 1e-7
    assert np.all(np.diff(df.time_s) > 0)


def test_solver_statistics_per_segment(opposing_run, opposing_params):
    stats = opposing_run.solver_stats
    assert len(stats) == len(opposing_run.segment_labels) == 6  # pre-treatment and pre-strain are two segments each
    for segment in stats:
        # BDF: at least one Newton iteration (one rhs evaluation) per step, a Jacobian only now and then
        assert segment["steps"] > 0 and segment["rhs_evaluations"] >= segment["steps"]
        assert 0 < segment["jacobian_evaluations"] <= segment["steps"]
    totals = opposing_run.solver_totals
    assert totals["steps"] == sum(segment["steps"] for segment in stats)
    # the same run at a 100x tighter tolerance must take more steps (the statistics are this run's, not cached)
    tight = simulate("opposing", opposing_params, opposing_run.protocol,
                     settings=SimulationSettings(rtol=1e-9, atol=1e-11))
    assert tight.solver_totals["steps"] > 1.5 * totals["steps"]


def test_single_spring_force_balance_at_every_sample():
    params = load_parameters("furst2012_single_spring")
    result = simulate("single_spring", params, preset("single_spring_triangle", params).__class__(
        (PreTreatment(0.64), PreStress(150e6), TrianglePower(0.43, 0.5, 2)), "short"))
    df = result.to_dataframe()
    locked = df[df.segment == df.segment.max()]
    eps_p, sigma_p = locked.strain.iloc[0], locked.stress_Pa.iloc[0]
    assert sigma_p == pytest.approx(150e6, rel=1e-6)  # the stated pre-stress at the locked pre-strain
    modulus = params["spring_stiffness"] * params["wire_length"] / (np.pi * params["wire_radius"] ** 2)
    np.testing.assert_allclose(locked.stress_Pa, sigma_p + modulus * (eps_p - locked.strain), rtol=1e-9)
    assert locked.strain.max() - locked.strain.min() > 0.01


def test_zero_power_room_temperature_no_load_stays_put():
    params = load_parameters("furst2012_opposing")
    for start in ([0.0, 0.0, 295.0], [0.5, 0.5, 295.0], [1.0, 0.0, 295.0]):
        result = simulate("single_wire", params, Protocol((Rest(100.0),)), initial_state=start)
        for name, value in zip(("x_plus", "x_minus", "temperature_K"), start):
            assert np.max(np.abs(result[name] - value)) < 1e-9
        assert np.max(np.abs(result["force_N"])) == 0.0


def test_agrees_with_scipy_radau(opposing_params):
    """The constant-opposing-power segment against solve_ivp(Radau, rtol 1e-10) on the same right-hand side."""
    system = OpposingPair(opposing_params)
    x_plus = 0.86  # partly detwinned martensite, stress-free: eps = eps_T (x+ - x-) = 2.95 %
    start = [x_plus, 1 - x_plus, 295.0] * 2
    step = ConstantOpposingPower(0.15, 0.25, 0.2, 2, 2.0)
    ours = simulate(system, None, Protocol((step,)), initial_state=start,
                    settings=SimulationSettings(sample_rate_hz=50.0))
    # Same equations, built independently of simulate(): lock at the start state, closed form, powers of t.
    x, t = ca.SX.sym("x", 6), ca.SX.sym("t")
    stresses0 = system.stresses(ca.DM(start), "stress", 0.0, [])  # simulate() starts stress-free
    strains0 = system.strains(ca.DM(start), stresses0)
    lock = system.lock_values([float(e) for e in strains0], [float(s) for s in stresses0])
    stresses = system.stresses(x, "coupled", 0.0, lock)
    phase = 0.2 * (t - 2.0)
    wave = 1 - ca.fabs(2 * (phase - ca.floor(phase)) - 1)
    powers = [ca.if_else(t >= 2.0, 0.25 * wave, 0.0), 0.15]
    rhs = ca.Function("rhs", [t, x], [system.rhs(x, stresses, powers)])
    jac = ca.Function("rhs_jacobian", [t, x], [ca.jacobian(system.rhs(x, stresses, powers), x)])
    strain_1 = ca.Function("strain_1", [x], [system.strains(x, stresses)[0]])
    times = ours.time
    reference = solve_ivp(lambda s, y: np.array(rhs(s, y)).ravel(), (0, times[-1]), start, method="Radau",
                          jac=lambda s, y: np.array(jac(s, y)), t_eval=times, rtol=1e-10, atol=1e-12, max_step=0.05)
    assert reference.success
    ref_strain = np.array([float(strain_1(reference.y[:, i])) for i in range(times.size)])
    assert np.max(np.abs(ours["strain_1"] - ref_strain)) < 1e-4
    assert np.max(np.abs(ours["strain_1"] - ref_strain)) < 1e-5  # in fact far inside the 1e-4 asked for


def test_tensile_test_on_single_wire():
    params = load_parameters("furst2012_tensile_100um")
    result = simulate("single_wire", params, preset("tensile_test", params), settings=SimulationSettings(sample_rate_hz=20))
    df = result.to_dataframe()
    cycles = df[df.segment == df.segment.max()]
    assert cycles.strain.max() == pytest.approx(0.06, abs=1e-6)
    assert cycles.stress_Pa.max() > 300e6  # pulled onto the M+ line


def test_power_series_matches_triangle_step(opposing_params):
    protocol_a = Protocol((PreTreatment(0.3), PreStrain(0.03), TrianglePower(0.3, 0.5, 1, wire=1)))
    times = np.linspace(0, 2.0, 201)
    tri = 0.3 * (1 - np.abs(2 * (0.5 * times % 1.0) - 1))
    protocol_b = Protocol((PreTreatment(0.3), PreStrain(0.03), PowerSeries(tuple(times), (tuple(tri), tuple(0 * times)))))
    a = simulate("opposing", opposing_params, protocol_a)
    b = simulate("opposing", opposing_params, protocol_b)
    assert np.max(np.abs(a["strain_1"] - b["strain_1"])) < 1e-5


def test_csv_columns_follow_log_format(opposing_run, tmp_path):
    path = tmp_path / "run.csv"
    opposing_run.to_csv(path)
    df = pd.read_csv(path)
    assert list(df.columns[:8]) == ["time_s", "power_W_1", "power_W_2", "resistance_ohm_1", "resistance_ohm_2",
                                    "force_N_1", "force_N_2", "displacement_m"]
    np.testing.assert_allclose(df.resistance_ohm_1, opposing_run["resistance_ohm_1"], rtol=1e-9)
    with pytest.raises(KeyError, match="columns"):
        opposing_run["nope"]


def test_protocol_prints_and_round_trips(opposing_params):
    protocol = preset("opposing_alternating", opposing_params)
    text = str(protocol)
    assert "1. pre-treatment" in text and "alternating actuation" in text
    again = Protocol.from_dict(protocol.to_dict())
    assert again == protocol


def test_bad_inputs_raise_clear_errors(opposing_params):
    with pytest.raises(ValueError, match="PreStrain.strain"):
        PreStrain(3.0)
    with pytest.raises(ValueError, match="initial_state needs 6"):
        simulate("opposing", opposing_params, Protocol((Rest(1.0),)), initial_state=[0, 0, 295])
    with pytest.raises(KeyError, match="available"):
        simulate("nozzle_typo", opposing_params, Protocol((Rest(1.0),)))
    with pytest.raises(ValueError, match="ConstantOpposingPower needs an opposing pair"):
        simulate("single_spring", load_parameters("furst2012_single_spring"), Protocol((ConstantOpposingPower(0.1),)))
    assert issubclass(SimulationError, RuntimeError)
