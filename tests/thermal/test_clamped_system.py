"""The clamped wire as a system: simulate(), protocols and the lumped wire's result format."""

from __future__ import annotations

import numpy as np
import pytest

from sma_opt.parameters import load_parameters
from sma_opt.protocols.presets import tensile_test
from sma_opt.simulate import SimulationSettings, simulate
from sma_opt.systems import SingleWire, system_class
from sma_opt.thermal import HalfWireGrid
from sma_opt.thermal.system import ClampedSingleWire

PARAMS = load_parameters("furst2012_tensile_100um").with_values(wire_length=0.03)
SETTINGS = SimulationSettings(sample_rate_hz=10.0)


def test_adiabatic_clamped_wire_is_the_lumped_wire_in_a_tensile_test():
    protocol = tensile_test(PARAMS, 0.004, cycles=1, twin=True)
    lumped = simulate(SingleWire(PARAMS), None, protocol, initial_state=[1.0, 0.0, 295.0], settings=SETTINGS)
    system = ClampedSingleWire(PARAMS, end="adiabatic", grid=HalfWireGrid.stretched(0.03, 1e-3, 1.5, 5e-3))
    clamped = simulate(system, None, protocol, initial_state=system.initial_state(1.0, 0.0), settings=SETTINGS)
    for column in ("strain", "stress_Pa", "resistance_ohm", "x_plus", "temperature_K"):
        scale = np.ptp(lumped[column]) or 1.0
        assert np.max(np.abs(clamped[column] - lumped[column])) < 1e-5 * scale, column
    assert np.ptp(lumped["stress_Pa"]) > 300e6  # the test did load the wire


def test_clamped_result_has_the_lumped_columns_and_the_cells():
    system = system_class("clamped_wire")(PARAMS, grid=HalfWireGrid.uniform(0.03, 4))
    result = simulate(system, None, tensile_test(PARAMS, 0.004, cycles=1, twin=True),
                      initial_state=system.initial_state(1.0, 0.0), settings=SETTINGS)
    lumped_columns = simulate(SingleWire(PARAMS), None, tensile_test(PARAMS, 0.004, cycles=1, twin=True),
                              initial_state=[1.0, 0.0, 295.0], settings=SETTINGS).columns
    assert list(result.columns)[: len(lumped_columns) - 1] == [c for c in lumped_columns if c != "segment"]
    assert "temperature_K_cell04" in result.columns and "x_plus_cell01" in result.columns
    # isothermal clamps: the clamp cell stays colder than the centre while heated
    hot = result["power_W"] > 0
    assert np.all(result["temperature_clamp_K"][hot] <= result["temperature_centre_K"][hot] + 1e-9)
    # the whole wire's strain is the cells' length-weighted mean
    assert result["displacement_m"] == pytest.approx(0.03 * result["strain"], rel=1e-12, abs=1e-15)


def test_initial_state_is_checked():
    system = ClampedSingleWire(PARAMS, grid=HalfWireGrid.uniform(0.03, 4))
    with pytest.raises(ValueError, match="x_plus \\+ x_minus must be at most 1"):
        system.initial_state(0.7, 0.7)
    assert len(system.initial_state(1.0, 0.0)) == 12
