"""Joint state and constant estimation, self-calibration without a laser, and sensor dropouts.

The plants are :mod:`mpc.plant`'s (CasADi's CVODES on the wire system's equations): an independent
simulator from the observer's and the calibration's Radau IIA steps.
"""

from __future__ import annotations

import numpy as np
import pytest

from mpc import montecarlo as mc
from mpc.plant import SensorOptions
from mpc.population import WireSpread, build_plant, nominal_lock, wire_plant
from mpc.self_calibration import calibrate_rig, hot_hold
from sma_opt.parameters import load_parameters
from sma_opt.sensing.adaptive import (CalibrationError, CalibrationRecorder, _thinned, calibrate_observer,
                                     cauchy_residuals)
from sma_opt.sensing.observer import STUCK_SAMPLES, ObserverNoise, ResistanceObserver

SYSTEM = "single_spring"
RESISTIVITIES = ("resistivity_austenite", "resistivity_martensite")
#: The perturbed wire of the recovery tests (factors on the nominal constants).
TRUE_FACTORS = {"resistivity_austenite": 1.015, "resistivity_martensite": 0.99, "convection_coefficient": 0.9,
                "resistivity_tempco_austenite": 1.08, "resistivity_tempco_martensite": 0.93}


@pytest.fixture(scope="module")
def nominal():
    return load_parameters("furst2012_single_spring")


def _perturbed(nominal, factors):
    return nominal.with_values(source="perturbed test wire", **{k: nominal[k] * f for k, f in factors.items()})


def test_a_constant_the_recording_does_not_reach_is_reported_unidentified(nominal):
    # the mapping's cycling alone never takes the single spring to pure austenite (the hot hold does): the austenite
    # resistivity and its temperature coefficient keep their priors, and the calibration says so
    from sma_opt.sensing.adaptive import DEFAULT_PRIOR, UNIDENTIFIED_SHARE

    plant = build_plant(SYSTEM, _perturbed(nominal, TRUE_FACTORS), SensorOptions(noise_ohm=0.01, seed=5))
    recorder = CalibrationRecorder(plant.rate_hz)
    mc.calibrate_wire(SYSTEM, plant, recorder, 2)
    calibration = calibrate_observer(nominal, SYSTEM, nominal_lock(SYSTEM), *recorder.arrays())
    assert set(calibration.unidentified) == {"resistivity_austenite", "resistivity_tempco_austenite"}
    for name in calibration.unidentified:
        assert calibration.factor_std[name] >= UNIDENTIFIED_SHARE * DEFAULT_PRIOR[name]
        assert any(w.startswith(f"{name} not identified") for w in calibration.warnings)
    assert calibration.factor_std["resistivity_martensite"] < 0.5 * DEFAULT_PRIOR["resistivity_martensite"]


@pytest.mark.slow
def test_the_hold_is_repeated_for_a_wire_that_stays_short_of_austenite():
    # single-spring test wire 3 of the benchmark (seed 2): convection 1.13, spring 1.07, hysteresis 1.07 times
    # nominal. At the nominal wire's hold powers it stays short of pure austenite for the fit's margins and the
    # austenite resistivity kept its prior (measured 1.000 +- 2 %, drawn 0.989: the observer read 0.03 mm off); the
    # hold repeated at the calibrated wire's powers identifies it (measured 0.992 +- 0.4 %)
    from mpc.bench_mpc import TEST_SEED
    from mpc.population import draw

    wire = draw(SYSTEM, 4, TEST_SEED, WireSpread())[3]
    rig = mc.prepare_rig(SYSTEM, wire, 2, self_calibrate=True)
    calibration = rig.calibration
    assert not calibration.unidentified, calibration.warnings
    assert calibration.factors["resistivity_austenite"] == pytest.approx(wire.factors["resistivity_austenite"],
                                                                        rel=0.006)


def _cycled(plant, observer, nominal):
    """The mapping's calibration cycling (2 cycles) and the hot hold, with ``observer`` running along; the recorder."""
    recorder = CalibrationRecorder(plant.rate_hz, forward=observer)
    mc.calibrate_wire(SYSTEM, plant, recorder, 2)
    hot_hold(plant, recorder, nominal)
    return recorder


def _joint_observer(nominal, plant):
    observer = ResistanceObserver(nominal, SYSTEM, nominal_lock(SYSTEM), plant.rate_hz, estimated=RESISTIVITIES,
                                  noise=ObserverNoise(initial_offset_ohm=0.1))
    observer.zero(plant.measure())
    return observer


@pytest.fixture(scope="module")
def noise_free_joint(nominal):
    plant = build_plant(SYSTEM, _perturbed(nominal, {k: TRUE_FACTORS[k] for k in RESISTIVITIES}))
    observer = _joint_observer(nominal, plant)
    _cycled(plant, observer, nominal)
    return observer


def test_joint_estimates_converge_to_the_plants_resistivities_noise_free(noise_free_joint):
    # measured: 1.0150 and 0.9900 within 3e-4 (the offset is zero: nothing to confuse with rho_M)
    for name in RESISTIVITIES:
        assert noise_free_joint.factors[name] == pytest.approx(TRUE_FACTORS[name], abs=1.5e-3), name
    assert abs(noise_free_joint.offsets_ohm[0]) < 0.03


def test_joint_estimates_three_sigma_cover_the_error_under_noise(nominal):
    plant = build_plant(SYSTEM, _perturbed(nominal, {k: TRUE_FACTORS[k] for k in RESISTIVITIES}),
                        SensorOptions(noise_ohm=0.01, quantisation_ohm=5e-3, offset_ohm=0.05, seed=3))
    observer = _joint_observer(nominal, plant)
    _cycled(plant, observer, nominal)
    for name in RESISTIVITIES:
        error = abs(observer.factors[name] - TRUE_FACTORS[name])
        assert error <= 3.0 * observer.factor_std[name], (name, error, observer.factor_std[name])
        assert observer.factor_std[name] < 0.01  # and the data did narrow the 3 % prior


@pytest.fixture(scope="module")
def calibrated(nominal):
    plant = build_plant(SYSTEM, _perturbed(nominal, TRUE_FACTORS),
                        SensorOptions(noise_ohm=0.01, quantisation_ohm=5e-3, offset_ohm=0.05, delay_steps=1, seed=5))
    mapping, calibration, observer = calibrate_rig(SYSTEM, plant, nominal, nominal_lock(SYSTEM))
    return plant, mapping, calibration, observer


def _measurement_errors(plant, mapping, observer, duration_s: float, wire=None, start=None) -> dict[str, float]:
    """Measurement error (mm RMS) of the calibrated observer and of the wire's mapping, the PI tracking 1.0 Hz from
    ``start`` (the plant's state and time; default its current ones)."""
    start = start or (plant.state.copy(), plant.time_s)
    task = mc.nominal_task(SYSTEM, 2)
    errors = {}
    for name, estimator in (("calibrated", observer), ("mapping", None)):
        rig = mc.Rig(SYSTEM, plant, mapping, estimator, start, wire)
        run = mc.run_one(rig, task, "observer" if estimator else "mapping", mc.make_pid(task, (1e4, 1e5, 0.0), 400.0),
                         "1.0 Hz", duration_s)
        errors[name] = run.metrics()["measurement_rms_mm"]
    return errors


def test_self_calibration_recovers_a_perturbed_wires_resistance_levels(calibrated, nominal):
    plant, _, calibration, _ = calibrated
    # the position is read from the resistance levels: the martensite level at room temperature (rho_M and the
    # offset together, which only the prior splits) and the austenite resistivity
    assert calibration.factors["resistivity_austenite"] == pytest.approx(TRUE_FACTORS["resistivity_austenite"],
                                                                        abs=2.5e-3)
    r_m = nominal["resistivity_martensite"] * nominal["wire_length"] / (np.pi * nominal["wire_radius"] ** 2)
    level = calibration.factors["resistivity_martensite"] * r_m + calibration.offsets_ohm[0]
    assert level == pytest.approx(TRUE_FACTORS["resistivity_martensite"] * r_m + 0.05, abs=0.02)
    assert calibration.residual_rms_ohm < 0.015  # the sensor's noise and quantisation
    assert not calibration.warnings


def test_calibrated_observer_reads_position_far_better_than_the_nominal_one(calibrated, nominal):
    plant, mapping, _, observer = calibrated
    errors = _measurement_errors(plant, mapping, observer, 3.0)
    assert errors["calibrated"] < errors["mapping"] / 3.0, errors


def test_drifting_contact_is_calibrated_and_the_observer_stays_within_a_fifth_of_the_mapping(nominal):
    # the drift case: 1 mohm/s on the contact resistance; measured: drift 0.988 mohm/s, ratio 0.17 (10 s run).
    # With the drift carried as a state (from the calibration's fit) the offsets follow the contact at its rate:
    # measured 0.0045 against 0.0059 mm without (10 s run; the mapping 0.036), the drift estimate 1.005 mohm/s at the end
    from mpc.calibration import calibrate_wire
    from mpc.self_calibration import self_calibrate
    from sma_opt.sensing.adaptive import calibrated_observer

    plant = build_plant(SYSTEM, _perturbed(nominal, TRUE_FACTORS),
                        SensorOptions(noise_ohm=0.01, quantisation_ohm=5e-3, offset_ohm=0.05, delay_steps=1, seed=5,
                                      drift_ohm_per_s=1e-3))
    recorder = CalibrationRecorder(plant.rate_hz)
    mapping = calibrate_wire(SYSTEM, plant, recorder, 2)
    calibration, observer = self_calibrate(SYSTEM, plant, recorder, nominal, nominal_lock(SYSTEM))
    assert calibration.drifts_ohm_per_s[0] == pytest.approx(1e-3, abs=1e-4)
    assert 0.0 < calibration.drift_std_ohm_per_s[0] < 1e-4
    carrying = calibrated_observer(calibration, SYSTEM, nominal_lock(SYSTEM), recorder, carry_drift=True)
    assert carrying.drift_states and not observer.drift_states and observer.drifts_ohm_per_s.size == 0
    start = (plant.state.copy(), plant.time_s)  # where both observers' replays of the calibration end
    errors = _measurement_errors(plant, mapping, observer, 10.0, start=start)
    assert errors["calibrated"] < errors["mapping"] / 5.0, errors
    carried = _measurement_errors(plant, mapping, carrying, 10.0, start=start)
    assert carrying.drifts_ohm_per_s[0] == pytest.approx(1e-3, rel=0.1)
    assert carried["calibrated"] < 0.9 * errors["calibrated"], (carried, errors)


def test_polycrystal_wire_self_calibrates_to_a_third_of_the_mappings_error(nominal):
    wire = WireSpread().draw(SYSTEM, 1, 1000)[0]  # polycrystalline; nominal observer: 0.046 mm, mapping 0.035 mm
    plant = wire_plant(wire, compiled=True)
    mapping, _, observer = calibrate_rig(SYSTEM, plant, nominal, nominal_lock(SYSTEM))
    errors = _measurement_errors(plant, mapping, observer, 4.0, wire)
    assert errors["calibrated"] < errors["mapping"] / 3.0, errors  # measured 0.008 against 0.035


def test_prediction_jacobian_in_the_constants_matches_finite_differences(nominal):
    # F's constant columns carry the state-constant correlation the update needs; a dropped dz/dtheta block leaves the
    # joint estimates above nearly unchanged on this rig, so it is checked here directly
    observer = ResistanceObserver(nominal, SYSTEM, nominal_lock(SYSTEM), 400.0, estimated=RESISTIVITIES + (
        "convection_coefficient",))
    power = np.array([0.35])
    for _ in range(600):  # into the transformation, where the constants move the state
        observer.predict(power)
    ns = observer.x.size - 3 - 1
    base = observer.clone()
    base.predict(power)
    F = base.transition
    for j in range(3):
        moved = []
        for sign in (1.0, -1.0):
            twin = observer.clone()
            twin.x[ns + j] += sign * 1e-6
            twin.predict(power)
            moved.append(twin.x[:ns])
        column = (moved[0] - moved[1]) / 2e-6
        assert np.allclose(F[:ns, ns + j], column, rtol=1e-4, atol=1e-6), j
    assert np.abs(F[:ns, ns + 2]).max() > 1e-3  # convection does move the temperature over one step


def test_thinned_powers_are_the_power_at_each_kept_sample():
    # a ramp held sample by sample (the value over the interval ending at k): the power at a kept sample is the
    # mean of its two neighbouring intervals, i.e. the ramp itself there; assigning the held value to the
    # interval's end lags the inputs by half an interval (which biased h and the tempcos by 11 %)
    rate = 400.0
    t = np.arange(4001) / rate
    held = np.concatenate([[0.0], 0.1 * (t[1:] - 0.5 / rate)])  # the mean of the ramp 0.1 t over each interval
    kept_t, kept_p, _ = _thinned(t, held[:, None], np.ones((t.size, 1)), 20.0)
    assert np.allclose(kept_p[1:, 0], 0.1 * kept_t[1:], atol=1e-12)


def test_observer_stays_finite_through_dropouts_and_says_so(nominal):
    plant = build_plant(SYSTEM, nominal, SensorOptions(noise_ohm=0.01, seed=2))
    observer = ResistanceObserver(nominal, SYSTEM, nominal_lock(SYSTEM), plant.rate_hz)
    observer.zero(plant.measure())
    power = np.array([0.3])
    stuck = None
    for k in range(400):
        reading = plant.measure()
        if 100 <= k < 120:
            reading = np.array([np.nan])  # 50 ms of NaN
        elif 200 <= k < 220:
            stuck = reading if stuck is None else stuck
            reading = stuck  # 50 ms stuck
        observer.update(reading, power)
        assert np.all(np.isfinite(observer.x)) and np.all(np.isfinite(observer.P))
        if k == 110:
            assert observer.status.startswith("dropout") and "finite" in observer.status
        plant.step(power)
    # every NaN sample; of the 20 stuck ones, those after the first reading and STUCK_SAMPLES exact repeats
    assert observer.dropouts == 20 + (20 - 1 - STUCK_SAMPLES)
    assert observer.status == "ok"
    truth = plant.truth()["displacement_m"] - plant.origin_m
    assert abs(observer.displacement() - truth) < 2e-5


def test_bad_requests_are_named_errors(nominal):
    with pytest.raises(ValueError, match="estimated: 'resistivity' is not a constant"):
        ResistanceObserver(nominal, SYSTEM, nominal_lock(SYSTEM), 400.0, estimated=("resistivity",))
    with pytest.raises(ValueError, match="names a constant twice"):
        ResistanceObserver(nominal, SYSTEM, nominal_lock(SYSTEM), 400.0, estimated=RESISTIVITIES * 2)
    with pytest.raises(ValueError, match="ObserverNoise.parameter_relative"):
        ObserverNoise(parameter_relative=-1.0)
    t = np.arange(100) / 20.0
    with pytest.raises(CalibrationError, match="prior for 'resistivity_austenite'"):
        calibrate_observer(nominal, SYSTEM, nominal_lock(SYSTEM), t, np.zeros(100), np.ones(100),
                           prior={"resistivity_austenite": 2.0})
    with pytest.raises(CalibrationError, match="resistances_ohm must be finite"):
        calibrate_observer(nominal, SYSTEM, nominal_lock(SYSTEM), t, np.zeros(100), np.full(100, np.nan))
    with pytest.raises(ValueError, match="temperatures_K must lie in"):
        hot_hold(build_plant(SYSTEM), CalibrationRecorder(400.0), nominal, temperatures_K=(1000.0,))


def test_cauchy_residuals_square_to_the_cauchy_loss_and_their_slope_is_exact():
    scale = 3.0
    r = np.concatenate([-np.logspace(-8, 3, 40), [0.0], np.logspace(-8, 3, 40)])
    robust, slope = cauchy_residuals(r, scale)
    assert np.allclose(0.5 * robust ** 2, 0.5 * scale ** 2 * np.log1p((r / scale) ** 2), rtol=1e-12, atol=1e-300)
    assert np.all(np.sign(robust) == np.sign(r))
    h = 1e-6 * np.maximum(1.0, np.abs(r))
    numeric = (cauchy_residuals(r + h, scale)[0] - cauchy_residuals(r - h, scale)[0]) / (2 * h)
    assert np.allclose(slope, numeric, rtol=1e-6, atol=1e-9)
    assert slope[40] == 1.0 and np.all(slope > 0.0) and np.all(slope <= 1.0)


@pytest.fixture(scope="module")
def opposing_wire_recording():
    """Training wire 7 of seed 1 (polycrystalline opposing pair): the drawn wire and its calibration recording."""
    from mpc.bench_mpc import TRAIN_SEED
    from mpc.population import NOMINAL_SETS, draw

    wire = draw("opposing", 8, TRAIN_SEED, WireSpread())[7]
    plant = wire_plant(wire, compiled=True)
    params = load_parameters(NOMINAL_SETS["opposing"])
    recorder = CalibrationRecorder(plant.rate_hz)
    mc.calibrate_wire("opposing", plant, recorder, 2)
    hot_hold(plant, recorder, params)
    return wire, params, recorder.arrays()


def test_polycrystal_opposing_wire_calibrates_to_its_drawn_offsets_and_resistivities(opposing_wire_recording):
    # measured: offsets 0.012 and 0.010 ohm above the drawn ones, resistivities -0.1 and -0.2 %; with 0.3 s margins
    # around the transformations instead of PURE_MARGIN_S: 0.27 ohm high and -1.2 % (early-transforming grains)
    wire, params, arrays = opposing_wire_recording
    calibration = calibrate_observer(params, "opposing", nominal_lock("opposing"), *arrays)
    assert np.all(np.abs(calibration.offsets_ohm - np.array(wire.sensor.offset_ohm)) < 0.05), calibration.offsets_ohm
    for name in RESISTIVITIES:
        assert calibration.factors[name] == pytest.approx(wire.factors[name], rel=0.005), name


def test_calibration_prior_holds_against_a_biased_misfit(opposing_wire_recording):
    # with 0.3 s margins the misfit near the transformations pulls the offsets up and the resistivities down; a
    # Gaussian prior (0.1 ohm, 2 %) holds them (measured: offsets 0.35 and 0.21 ohm, resistivities -1.4 and -1.2 %);
    # under scipy's loss="cauchy", which discounts the prior's terms too: 1.58 and 1.44 ohm, -7.6 and -5.9 %
    wire, params, arrays = opposing_wire_recording
    calibration = calibrate_observer(params, "opposing", nominal_lock("opposing"), *arrays, pure_margin_s=0.3)
    assert np.all(np.abs(calibration.offsets_ohm - np.array(wire.sensor.offset_ohm)) < 0.5), calibration.offsets_ohm
    for name in RESISTIVITIES:
        assert calibration.factors[name] == pytest.approx(wire.factors[name], rel=0.025), name


@pytest.mark.slow
def test_a_polycrystalline_observer_follows_the_wire_whose_rest_state_the_single_crystal_loses():
    # opposing test wire 8 of the benchmark (seed 2): after the hot hold its second wire rests at room temperature
    # with some sub-populations austenite, the others M+. The single crystal on the calibrated constants ends the
    # replay 0.10 mm off and keeps the error in operation (1 Hz under the tuned PID, measured: 0.17 mm), and its
    # innovations say so once the wire moves (running NIS 7.7; at rest it is consistent with the readings). The
    # same calibration's observer on 3 sub-populations (mpc.self_calibration.OBSERVER_GRAINS) ends within 0.01 mm
    # and reads the run within 0.02 mm (measured 0.0073 and 0.015), consistently.
    from mpc.bench_mpc import TEST_SEED
    from mpc.harness import run_closed_loop
    from mpc.population import NOMINAL_SETS, draw
    from mpc.self_calibration import OBSERVER_GRAINS, self_calibrate
    from sma_opt.sensing.adaptive import calibrated_observer

    wire = draw("opposing", 9, TEST_SEED, WireSpread())[8]
    task = mc.nominal_task("opposing", 2)
    plant = wire_plant(wire, compiled=True)
    meta = nominal_lock("opposing")
    recorder = CalibrationRecorder(plant.rate_hz)
    mc.calibrate_wire("opposing", plant, recorder, 2)
    calibration, crystal = self_calibrate("opposing", plant, recorder, load_parameters(NOMINAL_SETS["opposing"]), meta,
                                          grain_count=None)
    poly = calibrated_observer(calibration, "opposing", meta, recorder, grain_count=OBSERVER_GRAINS["opposing"])
    start, at = plant.state.copy(), plant.time_s
    truth = plant.truth()["displacement_m"] - plant.origin_m
    assert abs(crystal.displacement() - truth) > 0.08e-3 and abs(poly.displacement() - truth) < 0.015e-3
    for observer, lost in ((crystal, True), (poly, False)):
        plant.state, plant.time_s = start.copy(), at
        result = run_closed_loop(plant, observer, mc.make_pid(task, (20000.0, 222.2, 90.0), plant.rate_hz),
                                 mc.reference(task, "1.0 Hz", at), 2.0, (0.0, max(hi for _, hi in task.limits)),
                                 compute_delay=False)
        assert (result.measurement_rms_m > 0.1e-3) is lost and (result.measurement_rms_m < 0.03e-3) is not lost
        assert observer.consistent is not lost, observer.consistency
        assert observer.status.startswith("inconsistent") is lost, observer.status


def test_an_uncalibrated_constant_is_estimated_online_from_its_prior_on_the_models_own_law(nominal):
    """``estimated_from_prior``: the transformation stress, which the pure-phase fit does not see, estimated by the
    observer replaying the calibration recording. Even on a single-crystal plant (the observer's own law), noise-free,
    it only goes part of the way, with a standard deviation that does not cover the rest (measured 0.981 +- 0.003
    for a drawn 0.96): the filter's linearisation through the transformation fronts and the fit's constants, which
    the shifted transformation biased, trade against it. On polycrystalline wires it goes the wrong way
    (problems/backoff_cause_study.py). So the benchmark does not use it; this pins what it does."""
    from mpc.calibration import calibrate_wire
    from mpc.self_calibration import self_calibrate
    from sma_opt.sensing.adaptive import calibrated_observer

    drawn = 0.96
    plant = build_plant(SYSTEM, _perturbed(nominal, {**TRUE_FACTORS, "transformation_stress_low": drawn}))
    recorder = CalibrationRecorder(plant.rate_hz)
    calibrate_wire(SYSTEM, plant, recorder, 2)
    calibration, _ = self_calibrate(SYSTEM, plant, recorder, nominal, nominal_lock(SYSTEM))
    observer = calibrated_observer(calibration, SYSTEM, nominal_lock(SYSTEM), recorder,
                                   estimated_from_prior={"transformation_stress_low": 0.03})
    assert observer.estimated == ("transformation_stress_low",)
    factor, std = observer.factors["transformation_stress_low"], observer.factor_std["transformation_stress_low"]
    print(f"transformation stress factor {factor:.4f} +- {std:.4f} (drawn {drawn})")
    assert drawn < factor < 1.0 - 0.25 * (1.0 - drawn), (factor, std)  # moved towards the plant's, not all the way
    assert abs(factor - drawn) > 3.0 * std, (factor, std)  # and its covariance does not say how far it is off
    assert std < 0.01  # the recording narrowed the prior
    for bad, why in (({"resistivity_austenite": 0.02}, "was calibrated"), ({"transformation_stress_low": 1.5}, "(0, 1)")):
        with pytest.raises(CalibrationError, match=why):
            calibrated_observer(calibration, SYSTEM, nominal_lock(SYSTEM), recorder, estimated_from_prior=bad)



def test_considered_constants_keep_their_values_and_widen_the_states_uncertainty(nominal):
    """``considered`` (Schmidt-Kalman): the constant's factor never moves and its variance stays its prior (no gain, no
    random walk), while its covariance with the state widens the temperature's standard deviation in the
    transformation, where the transformation stress moves the state; the same readings through the plain filter."""
    plant = build_plant(SYSTEM, _perturbed(nominal, {"transformation_stress_low": 0.96}),
                        SensorOptions(noise_ohm=0.01, seed=4))
    names = ("transformation_stress_low",)
    plain = ResistanceObserver(nominal, SYSTEM, nominal_lock(SYSTEM), plant.rate_hz)
    considering = ResistanceObserver(nominal, SYSTEM, nominal_lock(SYSTEM), plant.rate_hz, estimated=names,
                                     considered=names)
    considering.start_factors({names[0]: 0.03})
    hot = [i for i, n in enumerate(plain._state_names) if n.startswith("temperature")]
    ratios = []
    for k in range(1200):  # heat into the transformation
        readings, power = plant.measure(), np.array([0.35])
        for observer in (plain, considering):
            observer.update(readings, power)
        plant.step(power)
        ratios.append(np.sqrt(considering.P[hot[0], hot[0]] / plain.P[hot[0], hot[0]]))
    ns = len(plain._state_names)
    assert considering.factors[names[0]] == 1.0
    assert considering.P[ns, ns] == pytest.approx(0.03 ** 2, rel=1e-12)
    assert max(ratios) > 2.0, max(ratios)  # measured: see the print
    print(f"considered / plain temperature std: max {max(ratios):.2f}, end {ratios[-1]:.2f}")
    with pytest.raises(ValueError, match="not among the estimated"):
        ResistanceObserver(nominal, SYSTEM, nominal_lock(SYSTEM), 400.0, considered=names)
