"""The seeded wire population: reproducible, and spread as docs/mpc.md states."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.population import SPREAD_PARAMETERS, WireSpread, draw, nominal_lock, wire_plant
from sma_opt.parameters import load_parameters


def test_draws_are_seeded_and_a_wire_depends_on_seed_and_index_only():
    a, b = draw("opposing", 5, seed=3), draw("opposing", 8, seed=3)
    for x, y in zip(a, b):
        assert x.factors == y.factors and x.sensor == y.sensor
    other = draw("opposing", 5, seed=4)
    assert all(x.factors != y.factors for x, y in zip(a, other))
    assert a[0].params.name == "furst2012_opposing" and a[0].params["latent_heat"] != 24000.0


@pytest.mark.parametrize("system", ["single_spring", "nozzle"])
def test_spread_matches_the_stated_uniform_distributions(system):
    """400 wires: every factor within 1 +- w, mean 1 and standard deviation w / sqrt(3) (uniform) to sampling
    accuracy (mean within 4 standard errors, standard deviation within 12 %); contact offsets and drifts per
    wire likewise; the sensor as stated."""
    spread = WireSpread()
    wires = draw(system, 400, seed=11)
    nominal = load_parameters(wires[0].params.name)
    for spread_name, parameters in SPREAD_PARAMETERS.items():
        width = getattr(spread, spread_name)
        for parameter in parameters:
            if parameter not in nominal.entries:
                continue
            f = np.array([w.factors[parameter] for w in wires])
            np.testing.assert_allclose([w.params[parameter] for w in wires], f * nominal[parameter], rtol=1e-12)
            assert np.all(np.abs(f - 1) <= width), parameter
            sd = width / np.sqrt(3)
            assert abs(f.mean() - 1) < 4 * sd / np.sqrt(f.size), parameter
            assert f.std() == pytest.approx(sd, rel=0.12), parameter
    offsets = np.array([w.sensor.offset_ohm for w in wires])
    drifts = np.array([w.sensor.drift_ohm_per_s for w in wires])
    n_wires = {"single_spring": 1, "nozzle": 3}[system]
    assert offsets.shape == drifts.shape == (400, n_wires)
    assert np.all(np.abs(offsets) <= 0.1) and offsets.std() == pytest.approx(0.1 / np.sqrt(3), rel=0.12)
    assert np.all(np.abs(drifts) <= 5e-4) and drifts.std() == pytest.approx(5e-4 / np.sqrt(3), rel=0.12)
    sensor = wires[0].sensor
    assert (sensor.noise_ohm, sensor.quantisation_ohm, sensor.delay_steps) == (0.01, 5e-3, 1)
    assert len({w.sensor.seed for w in wires}) == 400 and all(w.compute_delay for w in wires)


def test_spread_settings_are_checked():
    with pytest.raises(ValueError, match=r"WireSpread.convection must lie in \[0, 1\)"):
        WireSpread(convection=1.5)
    with pytest.raises(ValueError, match=r"WireSpread.delay_steps must be an integer in \[0, 100\]"):
        WireSpread(delay_steps=-1)
    with pytest.raises(ValueError, match=r"WireSpread.polycrystal_stress_spread must be None \(single crystal\)"):
        WireSpread(polycrystal_stress_spread=-0.05)
    with pytest.raises(ValueError, match=r"WireSpread.polycrystal_grain_count must be an integer"):
        WireSpread(polycrystal_grain_count=0)
    with pytest.raises(ValueError, match="system must be one of single_spring, opposing, nozzle"):
        draw("bat", 3, 0)
    with pytest.raises(ValueError, match=r"n must be an integer in \[1, 10000\]"):
        draw("opposing", 0, 0)


def test_a_wire_plant_is_not_the_controllers_twin():
    """The drawn plant's lock and resistance differ from the nominal rig's; the observers' start is the nominal
    lock (at room temperature the single wire is all M+ either way: the same fractions and temperature)."""
    from mpc.population import build_plant

    (wire,) = draw("single_spring", 1, seed=7, spread=WireSpread(noise_ohm=0.0, quantisation_ohm=0.0, delay_steps=0))
    plant, reference = wire_plant(wire), build_plant("single_spring")
    meta = nominal_lock("single_spring")
    np.testing.assert_allclose(meta["initial_state"], reference.state)
    assert meta["stress_Pa"] == pytest.approx(reference.truth()["stress_Pa"])
    assert plant.system.params["spring_stiffness"] == pytest.approx(340.0 * wire.factors["spring_stiffness"])
    offset = wire.sensor.offset_ohm[0]
    difference = plant.measure()[0] - reference.measure()[0]
    assert abs(difference - offset) > 1e-3  # the resistivities differ too, not only the contact resistance
    for rig in (plant, reference):  # and it moves otherwise: 1 s at 0.3 W
        for _ in range(400):
            rig.step([0.3])
    moved = [rig.truth()["displacement_m"] - rig.origin_m for rig in (plant, reference)]
    assert abs(moved[0] - moved[1]) > 0.02 * abs(moved[1])


def test_the_default_plant_is_a_polycrystal_and_the_controllers_model_a_single_crystal():
    """Default wires carry the polycrystal's keys (spread 0.135 hysteresis widths, 8 grains, symmetric, normal
    tails); the plant's state has 2 x 8 + 1 values per wire against the nominal single crystal's 3; heated alike,
    it moves otherwise than the same wire as a single crystal (the grains transform at spread stresses)."""
    from mpc.population import POLYCRYSTAL_GRAIN_COUNT, POLYCRYSTAL_STRESS_SPREAD, build_plant
    from sma_opt.model.polycrystal import is_polycrystal

    quiet = {"noise_ohm": 0.0, "quantisation_ohm": 0.0, "delay_steps": 0}
    (poly,) = draw("single_spring", 1, seed=7, spread=WireSpread(**quiet))
    (single,) = draw("single_spring", 1, seed=7, spread=WireSpread(polycrystal_stress_spread=None, **quiet))
    assert (POLYCRYSTAL_STRESS_SPREAD, POLYCRYSTAL_GRAIN_COUNT) == (0.135, 8)
    assert poly.factors == single.factors  # the same draw: only the law differs
    assert is_polycrystal(poly.params) and not is_polycrystal(single.params)
    assert poly.params["transformation_stress_spread"] == pytest.approx(0.135 * poly.params["hysteresis_width"])
    assert poly.params["grain_count"] == 8 and poly.params["transformation_stress_tail"] == 1.0
    plants = [wire_plant(w) for w in (poly, single)]
    assert [p.state.size for p in plants] == [17, 3]
    assert build_plant("single_spring").state.size == 3  # the controller's and observer's nominal law
    (opposing,) = draw("opposing", 1, seed=7)
    assert opposing.params["grain_count"] == 8 and wire_plant(opposing).state.size == 34
    for rig in plants:  # 1 s at 0.3 W from the lock: well into the transformation
        for _ in range(400):
            rig.step([0.3])
    moved = [rig.truth()["displacement_m"] - rig.origin_m for rig in plants]
    assert abs(moved[0] - moved[1]) > 0.02 * abs(moved[1])


def test_the_default_spread_matches_the_flexinol_fits_interquartile_range():
    """docs/mpc.md: the default 0.135 hysteresis widths (a normal scale) gives the interquartile range of the
    committed Flexinol fit's offsets to within 15 %."""
    from mpc.population import POLYCRYSTAL_STRESS_SPREAD, flexinol_interquartile_width

    fitted = flexinol_interquartile_width()
    assert 0.1 < fitted < 0.4
    assert 1.349 * POLYCRYSTAL_STRESS_SPREAD == pytest.approx(fitted, rel=0.15)


def test_the_extreme_wire_sits_at_the_stated_corner_of_every_spread():
    from mpc.population import EXTREME_CORNER, extreme_wire

    spread = WireSpread()
    for system in ("single_spring", "opposing", "nozzle"):
        wire = extreme_wire(system, spread)
        nominal = load_parameters(wire.params.name)
        expected = {"convection_coefficient": 0.8, "latent_heat": 0.9, "transformation_stress_low": 0.95,
                    "hysteresis_width": 1.1, "resistivity_austenite": 1.02, "resistivity_martensite": 0.98,
                    "resistivity_tempco_austenite": 1.0, "resistivity_tempco_martensite": 1.0}
        expected.update({p: 1.1 for p in SPREAD_PARAMETERS["stiffness"] if p in nominal.entries})
        assert wire.factors == pytest.approx(expected), system
        for name, factor in wire.factors.items():
            assert wire.params[name] == pytest.approx(factor * nominal[name], rel=1e-12)
        assert wire.sensor.offset_ohm == (0.1,) * {"single_spring": 1, "opposing": 2, "nozzle": 3}[system]
        assert wire.params["transformation_stress_spread"] == pytest.approx(0.135 * wire.params["hysteresis_width"])
    assert set(EXTREME_CORNER) | {"resistivity"} == set(SPREAD_PARAMETERS)  # every spread has its corner
    with pytest.raises(ValueError, match="system must be one of"):
        extreme_wire("bat")
