"""The observer's self-calibration on the nozzle (three-wire joint), as on the single SMA-spring and the opposing pair.

Marked slow (about 95 s of CPU, most of it the fit). The tolerances are set from this test's own wire, measured
(session 12, deterministic: sensor seed 11): the resistance levels within 0.9 mohm (martensite) and 6.1 mohm
(austenite, every wire the same sign), convection 0.8008 against 0.8, the temperature coefficients within 0.008, the
drifts within 1.1e-5 ohm/s, residual 0.01038 ohm (the noise and quantisation alone: 0.0101), the observer's tip
within 0.098 mm after the rest; the capped hold's hottest wire 418.8 K and 336 MPa, uncapped 450.1 K. Each tolerance
leaves a margin over the measured value, stated at each assert (the errors: 2x to 3x; the convection: 0.01, about 5
posterior standard deviations; the residual: 11 %); the ceilings of the hold are the NMPC's. Checked to fail:
the fit's result with its contact offsets zeroed fails the levels' test, the hold uncapped (450.1 K) the hold's. Not
caught: the calibrated observer started without the fitted offsets (its filter re-estimates them over the replay of
the cycling; the tip's error stays 0.098 mm).

The plant is :mod:`mpc.plant`'s (CVODES), not the fit's Radau IIA steps: a single crystal with known factor errors,
0.8 of the nominal convection (the population's hottest) and a joint 10 % stiffer (it loads the other wires when one
contracts), through the nozzle's mapping calibration (2 x 3 channels of erase and triangles, 2 cycles), the hot
hold and the fit (:func:`mpc.self_calibration.calibrate_rig`).
"""

from __future__ import annotations

import numpy as np
import pytest

from mpc import self_calibration
from mpc.nmpc import MpcSettings
from mpc.plant import SensorOptions
from mpc.population import NOMINAL_SETS, SPREAD_PARAMETERS, Wire, nominal_lock, wire_plant
from sma_opt.parameters import load_parameters
from sma_opt.sensing.adaptive import CalibrationRecorder

pytestmark = pytest.mark.slow

SYSTEM = "nozzle"
#: The perturbed wire's factors on the nominal constants (the others 1): every calibrated constant off.
TRUE_FACTORS = {"resistivity_austenite": 1.015, "resistivity_martensite": 0.99, "resistivity_tempco_austenite": 1.08,
                "resistivity_tempco_martensite": 0.93, "convection_coefficient": 0.8,
                "joint_bending_stiffness": 1.1, "joint_axial_stiffness": 1.1}
#: Contact offsets (ohm) and drifts (ohm/s) of the three wires.
OFFSETS_OHM = (0.05, -0.03, 0.02)
DRIFTS_OHM_PER_S = (3e-4, -2e-4, 0.0)


def _wire() -> Wire:
    nominal = load_parameters(NOMINAL_SETS[SYSTEM])
    # every factor of the population's draws, so that the plant shares the population's compiled integrator
    factors = {p: TRUE_FACTORS.get(p, 1.0) for names in SPREAD_PARAMETERS.values() for p in names
               if p in nominal.entries}
    sensor = SensorOptions(noise_ohm=0.01, quantisation_ohm=5e-3, delay_steps=1, seed=11, offset_ohm=OFFSETS_OHM,
                           drift_ohm_per_s=DRIFTS_OHM_PER_S)
    params = nominal.with_values(source="perturbed nozzle test wire", **{k: nominal[k] * f for k, f in factors.items()})
    return Wire(SYSTEM, 0, 0, params, sensor, factors)


def _hold_peaks(temperature_max_K):
    """The hot hold on the test wire from its lock: the hottest temperature (K) and the highest stress (Pa) of any
    wire."""
    plant = wire_plant(_wire(), compiled=True)
    hot = [i for i, name in enumerate(plant.system.state_names()) if name.startswith("temperature")]
    peaks = [0.0, 0.0]
    step = plant.step

    def recording_step(powers, *args):
        step(powers, *args)
        peaks[0] = max(peaks[0], float(np.max(plant.state[hot])))
        peaks[1] = max(peaks[1], max(v for k, v in plant.truth().items() if k.startswith("stress_Pa")))

    plant.step = recording_step
    self_calibration.hot_hold(plant, CalibrationRecorder(plant.rate_hz), load_parameters(NOMINAL_SETS[SYSTEM]),
                              temperature_max_K=temperature_max_K)
    return tuple(peaks)


def test_the_nozzles_hot_hold_keeps_its_hottest_wire_within_the_nmpc_ceiling_and_stress_limit():
    limits = MpcSettings()
    cap = self_calibration.HOLD_TEMPERATURE_MAX_K[SYSTEM]
    temperature, stress = _hold_peaks(cap)
    # measured 418.8 K (the cap's steady state: 420 K) and 336 MPa, capped or not, against 600 MPa
    assert cap - 5.0 < temperature < limits.temperature_max_K
    assert stress < limits.stress_max_Pa
    # uncapped, the nominal wire's 420 K hold takes this wire (0.8 of the convection) to 450.1 K (measured)
    assert _hold_peaks(None)[0] > limits.temperature_max_K + 20.0


@pytest.fixture(scope="module")
def calibrated():
    nominal = load_parameters(NOMINAL_SETS[SYSTEM])
    plant = wire_plant(_wire(), compiled=True)
    mapping, calibration, observer = self_calibration.calibrate_rig(SYSTEM, plant, nominal, nominal_lock(SYSTEM),
                                                                    cycles=2)
    return plant, calibration, observer


def test_self_calibration_recovers_the_perturbed_nozzle_wires_resistance_levels(calibrated):
    _, calibration, _ = calibrated
    nominal = load_parameters(NOMINAL_SETS[SYSTEM])
    # the observer reads the deflections from each wire's two resistance levels; a resistivity and the common part of
    # the offsets trade (only the prior splits them), their sums are what the data fix
    geometry = nominal["wire_length"] / (np.pi * nominal["wire_radius"] ** 2)
    # measured: martensite within 0.9 mohm, austenite within 6.1 mohm (5 to 6 mohm high on every wire)
    for name, atol in (("resistivity_martensite", 0.003), ("resistivity_austenite", 0.012)):
        level = calibration.factors[name] * nominal[name] * geometry + calibration.offsets_ohm
        true_level = TRUE_FACTORS[name] * nominal[name] * geometry + np.array(OFFSETS_OHM)
        np.testing.assert_allclose(level, true_level, atol=atol, err_msg=name)
    # measured 0.8008 (posterior std 0.0018)
    assert calibration.factors["convection_coefficient"] == pytest.approx(0.8, abs=0.01)
    # measured 1.0794 and 0.9224 (posterior std 0.004)
    for name in ("resistivity_tempco_austenite", "resistivity_tempco_martensite"):
        assert calibration.factors[name] == pytest.approx(TRUE_FACTORS[name], abs=0.025), name
    np.testing.assert_allclose(calibration.drifts_ohm_per_s, DRIFTS_OHM_PER_S, atol=3e-5)  # measured within 1.1e-5
    # the sensor's noise and quantisation alone: 0.0101 ohm; measured 0.01038
    assert calibration.residual_rms_ohm < 0.0115
    assert not calibration.warnings


def test_the_calibrated_nozzle_observer_starts_at_the_rigs_tip(calibrated):
    plant, _, observer = calibrated
    tip = np.asarray(observer(plant.measure(), np.zeros(3)), dtype=float)
    assert tip.shape == (2,) and np.all(np.isfinite(tip))
    truth = plant.truth()
    # the rig rests after the hold, every wire martensite: the estimate within 0.2 mm of the tip (measured 0.098 mm)
    assert np.hypot(tip[0] - truth["tip_x_m"], tip[1] - truth["tip_y_m"]) < 2e-4
