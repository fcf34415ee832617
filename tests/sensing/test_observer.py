"""The resistance-based EKF observer on the single SMA-spring plant."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.plant import SensorOptions, single_spring_plant
from sma_opt.sensing.observer import ResistanceObserver


@pytest.fixture(scope="module")
def plant_and_lock():
    plant = single_spring_plant(sensor=SensorOptions(noise_ohm=0.01, seed=3))
    return plant, plant.state.copy()


def _run_open_loop(plant, observer, powers):
    errors, stds = [], []
    last = np.zeros(1)
    for p in powers:
        estimate = observer(plant.measure(), last)
        errors.append(estimate - (plant.truth()["displacement_m"] - plant.origin_m))
        stds.append(observer.displacement_std())
        plant.step([p])
        last = np.array([p])
    return np.array(errors), np.array(stds)


def test_observer_converges_from_a_wrong_initial_state(plant_and_lock):
    plant, lock = plant_and_lock
    plant.state, plant.time_s = lock.copy(), 0.0
    metadata = {"stress_Pa": 150e6, "initial_state": list(lock)}
    wrong = np.array([0.5, 0.0, 340.0])  # half austenite and 45 K too hot
    observer = ResistanceObserver(plant.system.params, "single_spring", metadata, plant.rate_hz, initial_state=wrong)
    t = np.arange(0, 6.0, 1.0 / plant.rate_hz)
    powers = 0.25 + 0.15 * np.sin(2 * np.pi * 0.5 * t)  # keep the wire transforming
    initial_error = observer.displacement() - (plant.truth()["displacement_m"] - plant.origin_m)
    initial_std = observer.displacement_std()
    errors, stds = _run_open_loop(plant, observer, powers)
    assert abs(initial_error) > 2e-4  # it did start wrong (0.2 mm or more)
    late = slice(int(3.0 * plant.rate_hz), None)
    assert np.sqrt(np.mean(errors[late] ** 2)) < 1e-5  # 10 um after three seconds
    assert stds[late].mean() < 0.2 * initial_std  # and it knows it: its own uncertainty shrank
    assert np.mean(np.abs(errors[late]) < 3 * stds[late] + 2e-6) > 0.9  # reported uncertainty covers the error


def test_mapped_position_observer_runs_on_the_model_then_corrects_with_the_mapped_position(plant_and_lock):
    """Model alone while it has no sensor, then the position measurement pulls a wrong estimate back: here the
    sensor is the true displacement plus 20 um of noise."""
    from sma_opt.sensing.observer import MappedPositionObserver

    plant, lock = plant_and_lock
    plant.state, plant.time_s = lock.copy(), 0.0
    metadata = {"stress_Pa": 150e6, "initial_state": list(lock)}
    observer = MappedPositionObserver(plant.system.params, "single_spring", metadata, plant.rate_hz)
    rng = np.random.default_rng(5)
    t = np.arange(0, 6.0, 1.0 / plant.rate_hz)
    powers = 0.25 + 0.15 * np.sin(2 * np.pi * 0.5 * t)
    last = np.zeros(1)
    errors = []
    for k, p in enumerate(powers):
        if k == 400:  # after 1 s on the model alone: spoil the estimate, then give it the sensor
            observer.x[2] += 25.0
            observer.position_sensor = lambda r, u: plant.truth()["displacement_m"] - plant.origin_m + rng.normal(0, 2e-5)
        estimate = observer(plant.measure(), last)
        errors.append(estimate - (plant.truth()["displacement_m"] - plant.origin_m))
        plant.step([p])
        last = np.array([p])
    errors = np.array(errors)
    assert np.sqrt(np.mean(errors[:400] ** 2)) < 5e-6  # the model alone, on the plant's constants, is right
    assert abs(errors[400]) > 4e-5  # the spoiled estimate was wrong (seen 62 um after its first correction)
    assert np.sqrt(np.mean(errors[int(3 * plant.rate_hz):] ** 2)) < 1.5e-5  # and is pulled back below the noise


def test_observer_takes_up_a_constant_contact_resistance():
    """0.5 ohm of contact and lead resistance on the reading (25 times the observer's initial offset spread):
    zeroed at the lock, the offset state holds it and the estimate stays within 10 um while the wire moves."""
    plant = single_spring_plant(sensor=SensorOptions(noise_ohm=0.01, offset_ohm=0.5, seed=3))
    metadata = {"stress_Pa": 150e6, "initial_state": list(plant.state)}
    observer = ResistanceObserver(plant.system.params, "single_spring", metadata, plant.rate_hz)
    observer.zero(plant.measure())
    assert observer.x[3] == pytest.approx(0.5, abs=0.05)
    t = np.arange(0, 4.0, 1.0 / plant.rate_hz)
    errors, _ = _run_open_loop(plant, observer, 0.25 + 0.15 * np.sin(2 * np.pi * 0.5 * t))
    assert np.sqrt(np.mean(errors[400:] ** 2)) < 1e-5
    assert observer.x[3] == pytest.approx(0.5, abs=0.05)


def test_normalised_innovation_is_the_innovations_quadratic_form_in_its_covariance(plant_and_lock):
    plant, lock = plant_and_lock
    observer = ResistanceObserver(plant.system.params, "single_spring", {"stress_Pa": 150e6, "initial_state": list(lock)},
                                  plant.rate_hz)
    rng = np.random.default_rng(4)
    A = rng.normal(size=(observer.x.size, observer.x.size))
    observer.P = A @ A.T + np.eye(observer.x.size)
    H, R, innovation = rng.normal(size=(1, observer.x.size)), np.eye(1) * 0.02 ** 2, np.array([0.05])
    S = H @ observer.P @ H.T + R
    expected = float(innovation @ np.linalg.solve(S, innovation))
    assert observer._correct(innovation, H, R) == pytest.approx(expected, rel=1e-12)


def test_a_filter_that_knows_its_plant_is_consistent_and_a_contact_jump_is_not(plant_and_lock):
    # the running mean of the normalised innovation squared: below 1 on the plant the filter models (its process
    # noise is conservative; measured 0.5), far above INCONSISTENT_NIS after a 0.3 ohm jump of the contact
    # resistance, which its tight offset random walk does not follow (measured 65 one second later)
    from sma_opt.sensing.observer import INCONSISTENT_NIS

    plant, lock = plant_and_lock
    plant.state, plant.time_s = lock.copy(), 0.0
    observer = ResistanceObserver(plant.system.params, "single_spring", {"stress_Pa": 150e6, "initial_state": list(lock)},
                                  plant.rate_hz)
    observer.zero(plant.measure())
    last = np.zeros(1)
    for k in range(int(2 * plant.rate_hz)):
        if k == int(plant.rate_hz):
            assert observer.consistent and observer.status == "ok" and observer.consistency < 1.0
        observer(plant.measure() + (0.3 if k >= plant.rate_hz else 0.0), last)
        plant.step([0.05])
        last = np.array([0.05])
    assert observer.consistency > 10 * INCONSISTENT_NIS and not observer.consistent
    assert observer.status.startswith("inconsistent: the readings' normalised innovation averages")


def test_a_polycrystalline_observer_s_state_collapses_to_the_single_crystal_s_with_its_position():
    # a rest state like the opposing pair's after the hot hold (sub-populations of the second wire part M+, part
    # austenite): the crystal at the collapsed state (each wire's mean fractions) has the polycrystal's position
    # (the transformation strain is linear in the fractions; measured equal to 1e-15) and its resistances within
    # 1 mohm (the compliance's mean differs slightly; measured 0.3 mohm)
    from mpc.population import nominal_lock
    from sma_opt.model.polycrystal import as_polycrystal
    from sma_opt.parameters import load_parameters

    params, meta = load_parameters("furst2012_opposing"), nominal_lock("opposing")
    crystal = ResistanceObserver(params, "opposing", dict(meta), 400.0)
    poly = ResistanceObserver(as_polycrystal(params, 3), "opposing", dict(meta), 400.0)
    np.testing.assert_array_equal(crystal.state_for(crystal._state_names), crystal.x[:6])
    poly.x[:14] = [1, 0, 1, 0, 1, 0, 295.0, 1, 0, 0.5, 0.1, 0, 0, 296.0]
    collapsed = poly.state_for(crystal._state_names)
    np.testing.assert_allclose(collapsed, [1, 0, 295.0, 0.5, 0.1 / 3, 296.0], rtol=0, atol=1e-14)
    crystal.x[:6] = collapsed
    assert crystal.displacement() == pytest.approx(poly.displacement(), rel=1e-9)
    resistance = [o._outputs(o.x[:o._ns], np.zeros(2))[0][o._resistance_rows] for o in (crystal, poly)]
    np.testing.assert_allclose(resistance[0], resistance[1], rtol=0, atol=1e-3)
    with pytest.raises(ValueError, match="state_for: state 'strain_1'"):
        poly.state_for(("strain_1",))


def test_the_first_order_guess_saves_newton_iterations_and_changes_nothing_else(plant_and_lock):
    """Each step's Newton starts from the last step's stages moved to first order by its sensitivities
    (``dz/dp`` times the change of start state, powers and constants): against an observer made to forget its
    last step every sample (the shifted and held guesses only), the same estimate to 1e-9 m and covariance,
    through heating, transformation and cooling, in fewer Newton evaluations."""
    plant, lock = plant_and_lock
    plant.state, plant.time_s = lock.copy(), 0.0
    metadata = {"stress_Pa": 150e6, "initial_state": list(lock)}
    first_order = ResistanceObserver(plant.system.params, "single_spring", metadata, plant.rate_hz)
    shifted = ResistanceObserver(plant.system.params, "single_spring", metadata, plant.rate_hz)
    evaluations = {}
    for name, observer in (("first_order", first_order), ("shifted", shifted)):
        kernel, evaluate = observer._kernel, observer._kernel._evaluate  # each observer builds its own kernel

        def counted(z, p, evaluate=evaluate, name=name):
            evaluations[name] = evaluations.get(name, 0) + 1
            return evaluate(z, p)
        kernel._evaluate = counted
    t = np.arange(0, 3.0, 1.0 / plant.rate_hz)
    powers = np.clip(0.3 * np.sin(2 * np.pi * 0.5 * t), 0.0, None)  # heat through the transformation, then cool
    last, worst, moved = np.zeros(1), 0.0, []
    for p in powers:
        reading = plant.measure()
        shifted._last_step = None
        worst = max(worst, abs(first_order(reading, last) - shifted(reading, last)))
        moved.append(plant.truth()["displacement_m"])
        plant.step([p])
        last = np.array([p])
    assert worst < 1e-9
    np.testing.assert_allclose(first_order.P, shifted.P, rtol=1e-6, atol=1e-12)
    assert np.ptp(moved) > 2e-4  # it did transform (seen 0.27 mm)
    assert evaluations["first_order"] < 0.75 * evaluations["shifted"]  # seen 2.2 against 3.3 per step


def test_drift_states_move_each_offset_by_its_rate_and_learn_a_drifting_contact(plant_and_lock):
    """With ``drift_states`` every prediction moves the offset by drift / rate (its Jacobian block 1/rate), and on a
    cold wire whose contact drifts 1 mohm/s the drift state, started at zero, learns the rate within 10 s; without
    drift states the layout is the old one (no drift entries)."""
    plant, lock = plant_and_lock
    metadata = {"stress_Pa": 150e6, "initial_state": list(lock)}
    plain = ResistanceObserver(plant.system.params, "single_spring", metadata, plant.rate_hz)
    drifting = ResistanceObserver(plant.system.params, "single_spring", metadata, plant.rate_hz, drift_states=True)
    assert drifting.x.size == plain.x.size + 1 and plain.drifts_ohm_per_s.size == 0
    drifting.start_contacts([0.01], [1e-3], [2e-3], [1e-4])
    drifting.predict(np.zeros(1))
    assert drifting.offsets_ohm[0] == pytest.approx(0.01 + 2e-3 / plant.rate_hz, rel=1e-12)
    assert drifting.transition[-2, -1] == pytest.approx(1.0 / plant.rate_hz)
    with pytest.raises(ValueError, match="drift_states needs drifts_ohm_per_s"):
        drifting.start_contacts([0.0], [1e-3])
    with pytest.raises(ValueError, match="1 finite value"):
        plain.start_contacts([0.0, 0.0], [1e-3, 1e-3])

    cold = single_spring_plant(sensor=SensorOptions(noise_ohm=0.01, seed=4, drift_ohm_per_s=1e-3))
    learner = ResistanceObserver(cold.system.params, "single_spring", metadata, cold.rate_hz, drift_states=True)
    learner.zero(cold.measure())
    for _ in range(int(10 * cold.rate_hz)):
        learner.update(cold.measure(), np.zeros(1))
        cold.step([0.0])
    assert learner.drifts_ohm_per_s[0] == pytest.approx(1e-3, rel=0.2)
    truth = cold.truth()["displacement_m"] - cold.origin_m
    assert abs(learner.displacement() - truth) < 5e-6


def test_start_factors_sets_each_estimated_constants_deviation_and_refuses_others(plant_and_lock):
    plant, lock = plant_and_lock
    metadata = {"stress_Pa": 150e6, "initial_state": list(lock)}
    observer = ResistanceObserver(plant.system.params, "single_spring", metadata, plant.rate_hz, drift_states=True,
                                  estimated=("resistivity_austenite", "resistivity_martensite"))
    observer.start_factors({"resistivity_martensite": 0.004})
    assert observer.factor_std["resistivity_martensite"] == pytest.approx(0.004)
    assert observer.factor_std["resistivity_austenite"] == pytest.approx(observer.noise.parameter_relative)
    with pytest.raises(ValueError, match=r"\['convection_coefficient'\] are not estimated"):
        observer.start_factors({"convection_coefficient": 0.01})
