"""The nozzle's power-coupled mapping (eqs. 2.57-2.58) and the observer on the nozzle model."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.plant import SensorOptions, nozzle_plant
from sma_opt.sensing import LinearMapping, MappingError, NozzleMapping
from sma_opt.sensing.nozzle_frame import deltas_to_xy
from sma_opt.sensing.observer import ResistanceObserver

CHANNELS = tuple(LinearMapping(-2e-3 - 1e-4 * i, 0.06 + 1e-3 * i, 0.05, 0.25, 0.0, 6e-3) for i in range(3))
S_K = np.array([[0.0, 0.69, 0.48], [1.04, 0.0, 0.76], [0.96, 0.28, 0.0]]) * 1e-3  # eq. 2.59, m/(ohm W)
S_D = np.array([[0.0, 9.46, 11.24], [10.94, 0.0, 6.55], [11.11, 9.32, 0.0]]) * 1e-3  # eq. 2.60, m/W


def test_coupled_deflections_follow_eqs_2_57_and_2_58():
    mapping = NozzleMapping(CHANNELS, S_K, S_D)
    r, p = np.array([27.0, 27.5, 28.0]), np.array([0.10, 0.05, 0.20])
    by_hand = []
    for i in range(3):
        k = CHANNELS[i].slope_m_per_ohm + sum(S_K[i, j] * p[j] for j in range(3))
        d0 = CHANNELS[i].offset_m + sum(S_D[i, j] * p[j] for j in range(3))
        by_hand.append(k * r[i] + d0)
    np.testing.assert_allclose(mapping.deltas(r, p), by_hand, rtol=0, atol=1e-15)
    # zero powers or zero matrices: the uncoupled eq. 2.56
    uncoupled = NozzleMapping(CHANNELS)
    assert not uncoupled.coupled and mapping.coupled
    np.testing.assert_allclose(mapping.deltas(r, np.zeros(3)), uncoupled.deltas(r, p), atol=1e-15)
    # the tip: the smallest deflection dropped, the other two superposed (eqs. 2.49-2.51)
    deltas = mapping.deltas(r, p)
    kept = deltas.copy()
    kept[np.argmin(deltas)] = 0.0
    np.testing.assert_allclose(mapping(r, p), deltas_to_xy(kept), atol=1e-15)


def test_nozzle_mapping_saves_loads_and_rejects_bad_matrices(tmp_path):
    mapping = NozzleMapping(CHANNELS, S_K, S_D)
    loaded = NozzleMapping.load(mapping.save(tmp_path / "nozzle.json"))
    np.testing.assert_array_equal(loaded.slope_sensitivity, S_K)
    np.testing.assert_array_equal(loaded.offset_sensitivity, S_D)
    assert loaded.channels == mapping.channels
    with pytest.raises(MappingError, match="zero diagonal"):
        NozzleMapping(CHANNELS, np.eye(3), None)
    with pytest.raises(MappingError, match="offset_sensitivity must be a finite 3x3"):
        NozzleMapping(CHANNELS, None, np.zeros((2, 3)))
    with pytest.raises(MappingError, match="three resistances and three powers"):
        mapping.deltas([27.0, 27.0], np.zeros(3))
    (tmp_path / "opposing.json").write_text('{"type": "opposing", "wires": []}')
    with pytest.raises(MappingError, match="not a nozzle mapping"):
        NozzleMapping.load(tmp_path / "opposing.json")


def test_nozzle_observer_tracks_the_tip_from_a_wrong_start():
    plant = nozzle_plant(sensor=SensorOptions(noise_ohm=0.01, seed=2))
    lock_state = plant.state.copy()
    wrong = lock_state.copy()
    wrong[2::3] += 30.0  # every wire 30 K too hot
    wrong[3] = 0.7  # wire 2 believed 30 % austenite
    observer = ResistanceObserver(plant.system.params, "nozzle", {"lock": list(plant.lock),
                                                                  "initial_state": list(lock_state)},
                                  plant.rate_hz, initial_state=wrong)
    t = np.arange(0.0, 8.0, 1.0 / plant.rate_hz)
    powers = np.column_stack([0.12 + 0.1 * np.sin(2 * np.pi * 0.25 * t), 0.08 + 0.06 * np.sin(2 * np.pi * 0.4 * t),
                              np.full(t.size, 0.03)])
    errors, stds, tips = [], [], []
    last = np.zeros(3)
    for p in powers:
        estimate = observer(plant.measure(), last)
        truth = np.array([plant.truth()["tip_x_m"], plant.truth()["tip_y_m"]])
        errors.append(np.linalg.norm(estimate - truth))
        stds.append(np.linalg.norm(observer.displacement_std()))
        tips.append(truth)
        plant.step(p)
        last = p
    errors, stds, tips = map(np.array, (errors, stds, tips))
    assert np.ptp(tips, axis=0).max() > 3e-3  # the tip moved by millimetres
    late = t > 4.0
    assert np.sqrt(np.mean(errors[late] ** 2)) < 5e-5  # within 50 um once converged (mappings: ~1 mm)
    assert stds[late].mean() < 0.2 * stds[0]  # its own uncertainty shrank
    assert observer.displacement().shape == (2,)


@pytest.mark.slow
def test_coupled_calibration_reproduces_its_held_power_lines():
    """The power-coupled procedure (0.25 and 0.5 P_upper held): the sensitivities reproduce each held line's
    coefficients to within the straight line's fit through its three points (about 70 s)."""
    from mpc.nozzle_scenarios import COUPLING_LEVELS, _channel_line, calibrate_nozzle

    plant = nozzle_plant(sensor=SensorOptions(noise_ohm=0.01, seed=1))
    mapping = calibrate_nozzle(plant, cycles=2, coupled=True)
    assert np.all(np.diag(mapping.slope_sensitivity) == 0) and np.any(mapping.slope_sensitivity != 0)
    lower, upper = mapping.channels[0].power_min_W, mapping.channels[0].power_max_W
    held = COUPLING_LEVELS[1] * mapping.channels[1].power_max_W
    line = _channel_line(plant, 0, lower, upper, 0.1, 2, {1: held})
    predicted_slope = mapping.channels[0].slope_m_per_ohm + mapping.slope_sensitivity[0, 1] * held
    predicted_offset = mapping.channels[0].offset_m + mapping.offset_sensitivity[0, 1] * held
    r = 27.0  # about the wires' resistance: compare the deflections the two lines give there
    assert abs(predicted_slope * r + predicted_offset - (line.slope_m_per_ohm * r + line.offset_m)) < 2e-4
