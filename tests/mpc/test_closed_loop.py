"""Closed-loop harness, PI baseline and the single SMA-spring scenarios (2.2.1, Table 11)."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.controllers import PIController
from mpc.plant import SensorOptions, single_spring_plant
from mpc.scenarios import single_spring_scenarios


def test_pi_output_stays_within_the_limits_and_does_not_wind_up():
    pi = PIController(3000.0, 30000.0, 0.06, 0.43, 400.0)
    powers = [pi(-1e-3, 0.0) for _ in range(4000)]  # 10 s asking for more contraction than possible
    assert max(powers) == 0.43 and min(powers) >= 0.06
    # the moment the error reverses, the output leaves the ceiling (no integral stored while saturated)
    assert pi(0.0, -1e-3) < 0.43


def test_sensor_delay_noise_and_quantisation():
    plant = single_spring_plant(sensor=SensorOptions(delay_steps=2, quantisation_ohm=0.1))
    first = plant.measure()
    truth = plant.truth()["resistance_ohm"]
    assert first[0] == pytest.approx(round(truth / 0.1) * 0.1)
    for _ in range(2):
        plant.step([0.43])
        assert plant.measure()[0] == first[0]  # two steps late
    with pytest.raises(ValueError, match="powers must be 1 finite values >= 0 W"):
        plant.step([-0.1])


def test_single_spring_baseline_reproduces_table_11_trends_within_its_power_limits():
    results = {s.name: s for s in single_spring_scenarios(duration_s=5.0)}
    rows = {name: s.row() for name, s in results.items()}
    for name, s in results.items():  # the limits are never exceeded
        assert rows[name]["time_beyond_power_limit_s"] == 0.0
        assert np.max(s.result.power_W) <= s.mapping.power_max_W + 1e-12
        assert np.min(s.result.power_W) >= s.mapping.power_min_W - 1e-12
    tracking = [rows[f]["true_tracking_rms_mm"] for f in ("0.2 Hz", "1.0 Hz", "2.0 Hz")]
    assert tracking == sorted(tracking)  # error grows with frequency (Table 11)
    assert tracking[0] < 0.03 and tracking[2] > 0.1
    for row in rows.values():  # the mapping's error: tens of um, nearly independent of the set point
        assert 0.005 < row["measurement_rms_mm"] < 0.06


def test_observer_halves_the_measurement_error_of_the_mapping():
    sensor = SensorOptions(noise_ohm=0.01, seed=2)
    mapped = single_spring_scenarios(4.0, sensor, ("1.0 Hz",), "mapping")[0].result
    observed = single_spring_scenarios(4.0, sensor, ("1.0 Hz",), "observer")[0].result
    assert observed.measurement_rms_m < 0.5 * mapped.measurement_rms_m
    assert np.max(observed.power_W) <= 0.5  # limits hold with the observer too


def test_opposing_pid_choose_rule_minimum_ceiling_and_burst():
    from mpc.controllers import OpposingPID

    pid = OpposingPID(600.0, 0.0, 0.0, (0.06, 0.07), 400.0)
    # junction above the set point (negative tracking error): power to wire 1, wire 2 at its minimum
    p1, p2 = pid(0.0, 0.1e-3)
    assert p1 == pytest.approx(max(600.0 * 0.1e-3, 0.06)) and p2 == 0.07
    # below the set point: wire 2
    p1, p2 = pid(0.0, -0.15e-3)
    assert p1 == 0.06 and p2 == pytest.approx(0.09)
    # large errors: up to the 0.35 W burst; small ones: at most the 0.32 W ceiling
    assert pid(0.0, 1e-3)[0] == 0.35
    assert pid(0.0, 0.19e-3 * 1.0)[0] <= 0.32
    with pytest.raises(ValueError, match="minimum powers"):
        OpposingPID(1.0, 0.0, 0.0, (0.4, 0.0), 400.0)


def test_opposing_pid_ceiling_below_the_burst_error_and_burst_above():
    """|e| <= 0.2 mm: at most the 0.32 W ceiling even when the PID asks for more; beyond: the 0.35 W burst."""
    from mpc.controllers import OpposingPID

    pid = OpposingPID(6000.0, 0.0, 0.0, (0.05, 0.05), 400.0)
    assert pid(0.0, 0.1e-3) == [0.32, 0.05]  # asks 0.6 W at 0.1 mm
    assert pid(0.0, -0.19e-3) == [0.05, 0.32]
    assert pid(0.0, 0.3e-3) == [0.35, 0.05]  # asks 1.8 W at 0.3 mm
    same = OpposingPID(6000.0, 0.0, 0.0, (0.05, 0.05), 400.0, ceiling_W=0.35, burst_W=0.35)
    assert same(0.0, 0.1e-3) == [0.35, 0.05]  # the tuned baseline's single ceiling (the NMPC's)


def test_opposing_pid_does_not_wind_up():
    """4 s saturated on wire 1; when the error reverses, wire 2 is powered at once (no stored integral)."""
    from mpc.controllers import OpposingPID

    pid = OpposingPID(600.0, 6000.0, 0.0, (0.05, 0.05), 400.0)
    for _ in range(1600):
        powers = pid(0.0, 1e-3)
    assert powers == [0.35, 0.05]
    p1, p2 = pid(0.0, -0.1e-3)
    assert p1 == 0.05 and p2 == pytest.approx(600.0 * 1e-4 + 6000.0 * 1e-4 / 400.0, rel=1e-9)


def test_opposing_mapping_uses_the_powered_wire_and_averages_four_samples():
    from sma_opt.sensing import LinearMapping, OpposingMapping

    m1 = LinearMapping(1e-3, 0.0, 0.05, 0.32, -1e-3, 0.0)
    m2 = LinearMapping(-1e-3, 0.0, 0.05, 0.32, 0.0, 1e-3)
    convert = OpposingMapping(m1, m2)
    assert convert([0.5, 0.2], [0.2, 0.05]) == pytest.approx(0.5e-3)  # wire 1 powered: its reading
    assert convert([0.5, 0.2], [0.05, 0.2]) == pytest.approx(0.5 * (0.5e-3 - 0.2e-3))  # average of the two so far
    for _ in range(4):
        value = convert([0.5, 0.2], [0.05, 0.2])
    assert value == pytest.approx(-0.2e-3)  # the window holds only wire 2's readings now


def test_opposing_pair_observer_beats_the_mapping_within_the_power_limits():
    from mpc.scenarios import opposing_scenarios

    sensor = SensorOptions(noise_ohm=0.01, seed=5)
    mapped = opposing_scenarios("pre-strain", 4.0, sensor, ("1.0 Hz",), "mapping")[0]
    observed = opposing_scenarios("pre-strain", 4.0, sensor, ("1.0 Hz",), "observer")[0]
    assert observed.result.measurement_rms_m < 0.5 * mapped.result.measurement_rms_m
    for run in (mapped, observed):
        powers = run.result.power_W
        assert powers.max() <= 0.35 + 1e-12
        assert np.all(powers >= np.array(run.mapping.power_min_W) - 1e-12)
    # the opposing pair's mapping is worse than the single wire's (2.2.2.4)
    single = single_spring_scenarios(4.0, sensor, ("1.0 Hz",), "mapping")[0]
    assert mapped.result.measurement_rms_m > single.result.measurement_rms_m


def test_observer_follows_a_drifting_contact_resistance():
    """A contact resistance drifting by 1 mohm/s (eq. 1.31's parasitic term): the offset state takes it up."""
    sensor = SensorOptions(noise_ohm=0.01, drift_ohm_per_s=1e-3, seed=2)
    mapped = single_spring_scenarios(6.0, sensor, ("1.0 Hz",), "mapping")[0].result
    observed = single_spring_scenarios(6.0, sensor, ("1.0 Hz",), "observer")[0].result
    assert observed.measurement_rms_m < 0.5 * mapped.measurement_rms_m


def test_nozzle_calibration_and_uncoupled_mapping():
    """2.2.3.1's procedure on the simulated joint: three lines of negative slope (Table 13's sign) and a tip estimate."""
    from mpc.plant import nozzle_plant
    from mpc.nozzle_scenarios import calibrate_nozzle

    plant = nozzle_plant(sensor=SensorOptions(noise_ohm=0.01, seed=1))
    mapping = calibrate_nozzle(plant, cycles=3)
    for channel in mapping.channels:
        assert channel.slope_m_per_ohm < 0  # contraction lowers the resistance and deflects the tip (Table 13)
        assert 0.0 <= channel.power_min_W < channel.power_max_W <= 0.27
        assert channel.full_scale_m > 6e-3  # the channel reaches the 6 mm the text asks for
    # drive channel 2 within its limits: the mapped tip follows the true one along actuator 2's axis
    lo, hi = mapping.channels[1].power_min_W, mapping.channels[1].power_max_W
    errors, tips = [], []
    for k in range(int(6 * plant.rate_hz)):
        t = k / plant.rate_hz
        estimate = mapping(plant.measure())
        truth = plant.truth()
        errors.append(np.hypot(estimate[0] - truth["tip_x_m"], estimate[1] - truth["tip_y_m"]))
        tips.append((truth["tip_x_m"], truth["tip_y_m"]))
        plant.step([0.0, lo + (hi - lo) * 0.5 * (1 + np.sin(2 * np.pi * 0.25 * t)), 0.0])
    tips = np.array(tips)
    assert np.ptp(tips[:, 0]) > 3e-3  # it moved, along +x and -y (actuator 2's axis)
    assert np.sqrt(np.mean(np.square(errors[400:]))) < 2e-3  # the text's uncoupled mapping: errors up to 4 mm


def test_nozzle_three_channel_pi_follows_the_mercedes_star_within_its_limits():
    from mpc.nozzle_scenarios import nozzle_scenarios

    runs = nozzle_scenarios(8.0, SensorOptions(noise_ohm=0.01, seed=3), ("Mercedes star",), calibration_cycles=3)
    star = runs["mapping"]["nozzle, Mercedes star"]
    result = star.result
    limits = [(c.power_min_W, c.power_max_W) for c in star.mapping.channels]
    for channel, (lo, hi) in enumerate(limits):  # every channel within its own limits
        assert result.power_W[:, channel].min() >= lo - 1e-12 and result.power_W[:, channel].max() <= hi + 1e-12
    # the tip goes out along actuator 1's axis (first 2.5 s), then back, then along actuator 2's
    t = result.time_s - result.time_s[0]
    first = result.true_m[(t > 1.5) & (t < 2.5)].mean(axis=0)
    third = result.true_m[(t > 6.5) & (t < 7.5)].mean(axis=0)
    assert first[1] > 2e-3 and abs(first[0]) < 1e-3
    assert third[0] > 1.5e-3 and third[1] < 0
    assert result.metrics()["measurement_rms_mm"] < 4.0  # the text's uncoupled mapping: errors up to 4 mm
