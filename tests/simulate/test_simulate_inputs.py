"""simulate() checks its inputs before anything runs or is allocated (issue 19)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import sma_opt.simulate as simulate_module
from sma_opt.errors import UnknownParameterError
from sma_opt.parameters import ParameterSet, load_parameters
from sma_opt.protocols import ProtocolError, Protocol, Rest
from sma_opt.protocols.presets import UnknownPresetError
from sma_opt.simulate import MAX_DURATION_S, MAX_SAMPLES, SimulationError, SimulationSettings, check_run, simulate


@pytest.fixture(scope="module")
def spring_params():
    return load_parameters("furst2012_single_spring")


def test_a_preset_name_is_accepted_as_the_protocol(spring_params):
    system, protocol = check_run("single_spring", spring_params, "single_spring_triangle")
    assert protocol.name.startswith("single SMA-spring") and system.name == "single_spring"


def test_an_unknown_preset_or_another_systems_preset_or_a_wrong_type_is_a_named_error(spring_params):
    with pytest.raises(UnknownPresetError, match="unknown protocol preset 'nope'; available: single_spring_triangle"):
        simulate("single_spring", spring_params, "nope")
    with pytest.raises(UnknownPresetError, match="'opposing_alternating' is made for opposing, not 'single_spring'"):
        simulate("single_spring", spring_params, "opposing_alternating")
    with pytest.raises(ProtocolError, match="protocol must be a Protocol, a preset name or a protocol file"):
        simulate("single_spring", spring_params, [Rest(1.0)])


def test_a_missing_key_is_reported_before_any_segment_runs(spring_params, monkeypatch):
    entries = {k: v for k, v in spring_params.entries.items() if k != "spring_stiffness"}
    lacking = ParameterSet("lacking", "test", entries)
    ran = []
    monkeypatch.setattr(simulate_module, "_cached_build", lambda *args: ran.append(args))
    with pytest.raises(UnknownParameterError, match="lacks 1 key\\(s\\) the single_spring system needs: 'spring_stiffness'"):
        simulate("single_spring", lacking, "single_spring_triangle")
    assert ran == []  # not one segment was built


def test_runs_beyond_the_stated_duration_or_sample_count_are_refused_before_allocating(spring_params, monkeypatch):
    assert MAX_DURATION_S == 30 * 86400.0 and MAX_SAMPLES == 10_000_000
    long = Protocol(tuple(Rest(2e6) for _ in range(2)), "long")
    grids = []
    monkeypatch.setattr(simulate_module, "_grid", lambda *args: grids.append(args) or np.zeros(2))
    with pytest.raises(SimulationError, match=r"lasts 4e\+06 s; a run may last at most 2.592e\+06 s"):
        simulate("single_spring", spring_params, long)
    dense = Protocol((Rest(200.0),), "dense")
    with pytest.raises(SimulationError, match=r"gives 20000000 samples; a run may have at most 10000000"):
        simulate("single_spring", spring_params, dense, settings=SimulationSettings(sample_rate_hz=1e5))
    assert grids == []


def test_a_step_that_does_not_fit_the_system_is_refused_before_running(spring_params):
    from sma_opt.protocols import ConstantOpposingPower

    with pytest.raises(ValueError, match="ConstantOpposingPower needs an opposing pair"):
        check_run("single_spring", spring_params, Protocol((ConstantOpposingPower(0.1),)))


def test_a_power_that_would_melt_the_wire_is_refused_and_one_above_773_K_warned(monkeypatch):
    from sma_opt.simulate import WireTemperatureWarning, heating_estimate

    params = load_parameters("furst2012_opposing")
    assert heating_estimate(params, 0.25, 1e3) == pytest.approx(493.94, abs=0.01)  # the steady T0 + P / (h 2 pi R L)
    grids = []
    monkeypatch.setattr(simulate_module, "_grid", lambda *args: grids.append(args) or np.zeros(2))
    with pytest.raises(SimulationError, match=r"segment 1 \('rest'\): 5 W per wire .* about 4274 K .* melting point \(1583 K\)"):
        simulate("single_wire", params, Protocol((Rest(100.0, 5.0),)))
    assert grids == []
    with pytest.warns(WireTemperatureWarning, match=r"1 W per wire for 2 s heats the wire to about 1090 K .* above 773 K"):
        check_run("single_wire", params, Protocol((Rest(2.0, 1.0),)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_run("opposing", params, "opposing_alternating")  # the dissertation's protocol: no warning
