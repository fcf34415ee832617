"""The polycrystal is a parameter-set option: the plant, the locked fit model, the observer, the NMPC and the
clamped wire all take it from the set, with no code of their own."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from mpc.nmpc import MpcSettings, NonlinearMPC
from mpc.plant import single_spring_plant
from sma_opt.identify.fit import FitSettings, predict
from sma_opt.identify.logs import LoggedTest
from sma_opt.parameters import load_parameters
from sma_opt.sensing.observer import ResistanceObserver
from sma_opt.thermal import ClampedWire, HalfWireGrid

COUNT = 3


@pytest.fixture(scope="module")
def poly_spring():
    base = load_parameters("furst2012_single_spring")
    params = base.with_values(grain_count=COUNT, transformation_stress_spread=12e6, transformation_stress_skew=0.3,
                              transformation_stress_tail=0.8)
    plant = single_spring_plant(params)
    lock_state = plant.state.copy()
    meta = {"system": "single_spring", "stress_Pa": float(plant.truth()["stress_Pa"]), "initial_state": list(lock_state)}
    return params, plant, meta


def test_the_locked_model_predicts_the_cvodes_plant(poly_spring):
    """The fit model of the locked spring (Radau, 400 Hz samples) against the CVODES plant: same polycrystal."""
    params, plant, meta = poly_spring
    assert plant.state.size == 2 * COUNT + 1
    times, powers, displacement, resistance = [], [], [], []
    for k in range(1200):  # 3 s of a 0.5 Hz power sine
        t = k / plant.rate_hz
        p = 0.25 + 0.15 * np.sin(2 * np.pi * 0.5 * t)
        truth = plant.truth()
        times.append(t), powers.append(p), displacement.append(truth["displacement_m"])
        resistance.append(truth["resistance_ohm"])
        plant.step([p])
    log = LoggedTest("poly.csv", {"time_s": np.array(times), "power_W": np.array(powers),
                                  "displacement_m": np.array(displacement), "resistance_ohm": np.array(resistance)}, meta)
    result = predict(log, "single_spring", params, FitSettings(smoothing=None))["rms"][log.name]
    stroke = np.ptp(displacement)
    assert stroke > 2e-4  # the wire moved by more than 0.2 mm
    # the plant holds each power over its 2.5 ms step, the fit model ramps it linearly between samples: measured
    # 1.28e-3 of the stroke
    assert result["displacement_m"] < 1.9e-3 * stroke, result


def test_observer_and_nmpc_run_on_the_polycrystal(poly_spring):
    params, plant, meta = poly_spring
    observer = ResistanceObserver(params, "single_spring", meta, plant.rate_hz)
    assert observer.x.size == 2 * COUNT + 1 + 1  # the states and the contact-resistance offset
    controller = NonlinearMPC(params, "single_spring", meta, [(0.06, 0.43)], settings=MpcSettings(compile=False))
    powers = []
    for _ in range(40):
        estimate = observer(plant.measure(), np.array(powers[-1:] or [0.1]))
        assert np.isfinite(estimate)
        u = controller.control(observer.x[: 2 * COUNT + 1], -0.5e-3)
        assert 0.06 - 1e-9 <= u[0] <= 0.43 + 1e-9
        powers.append(float(u[0]))
        plant.step(u)


def test_clamped_wire_takes_the_polycrystal():
    base = load_parameters("furst2012_tensile_100um")
    params = base.with_values(grain_count=COUNT, transformation_stress_spread=10e6)
    wire = ClampedWire(params, HalfWireGrid.stretched(params["wire_length"], first_cell_m=2e-3, max_cell_m=8e-3))
    assert wire.n_states == wire.cells * (2 * COUNT + 1)
    x = wire.uniform_state(1.0, 0.0, 300.0)
    rate = np.array(wire.ode("stress")(x, 100e6, 5.0)).ravel()
    assert np.all(np.isfinite(rate))
    stress = float(wire.stress_at_strain(ca.DM(x), 0.045))
    assert float(wire.mean_strain(ca.DM(x), stress)) == pytest.approx(0.045, rel=1e-12)
