"""log_from_simulation: a SimulationResult as a logged test with the sidecar the fit models need."""

from __future__ import annotations

import numpy as np
import pytest

from sma_opt.identify.logs import LogError, log_from_simulation, read_log, write_log
from sma_opt.parameters import load_parameters
from sma_opt.protocols import PreStress, PreTreatment, Protocol, TrianglePower
from sma_opt.simulate import SimulationSettings, simulate

SPRING = load_parameters("furst2012_single_spring")


@pytest.fixture(scope="module")
def spring_run():
    protocol = Protocol((PreStress(150e6, 0.5), TrianglePower(0.43, 0.5, 1)))
    return simulate("single_spring", SPRING, protocol, initial_state=[1.0, 0.0, 295.0],
                    settings=SimulationSettings(sample_rate_hz=20.0))


def test_the_log_starts_at_the_lock_with_its_sidecar(spring_run, tmp_path):
    log = log_from_simulation(spring_run, "single_spring", 1)
    lock = int(np.argmax(spring_run["segment"] == 1)) - 1  # the pre-stress segment's last sample
    assert log.time[0] == 0.0 and log.time.size == spring_run.time.size - lock
    assert log.metadata["stress_Pa"] == pytest.approx(150e6, rel=1e-9)
    assert log.metadata["initial_state"] == [spring_run[c][lock] for c in ("x_plus", "x_minus", "temperature_K")]
    assert np.array_equal(log["displacement_m"], spring_run["displacement_m"][lock:])
    again = read_log(write_log(log, tmp_path / "spring.csv"))  # the sidecar is a valid one
    assert again.metadata == log.metadata
    half = log_from_simulation(spring_run, "single_spring", 1, times=log.time[::2])
    assert np.array_equal(half["force_N"], log["force_N"][::2])  # on the grid: the samples themselves


def test_bad_requests_name_the_problem(spring_run):
    with pytest.raises(LogError, match="model must be one of constant_stress, single_spring, opposing"):
        log_from_simulation(spring_run, "nozzle")
    with pytest.raises(LogError, match="the opposing model needs a 'opposing' simulation, got 'single_spring'"):
        log_from_simulation(spring_run, "opposing")
    with pytest.raises(LogError, match=r"start_segment must lie in \[0, 1\], got 5"):
        log_from_simulation(spring_run, "single_spring", 5)
    with pytest.raises(LogError, match=r"times must lie within the simulated \[0, 2\] s"):
        log_from_simulation(spring_run, "single_spring", 1, times=np.array([0.0, 3.0]))


def test_constant_stress_needs_a_held_stress_and_the_modulus():
    params = load_parameters("furst2012_tensile_100um")
    run = simulate("single_wire", params, Protocol((PreStress(150e6, 1.0),)), initial_state=[1.0, 0.0, 295.0],
                   settings=SimulationSettings(sample_rate_hz=10.0))
    with pytest.raises(LogError, match="the stress is not held constant"):
        log_from_simulation(run, "constant_stress", 0, modulus_austenite=params["modulus_austenite"])
    with pytest.raises(LogError, match="needs modulus_austenite"):
        log_from_simulation(run, "constant_stress", 0)
    twinned = simulate("single_wire", params, Protocol((PreTreatment(0.1, 1.0, 1.0), PreStress(150e6, 1.0))),
                       settings=SimulationSettings(sample_rate_hz=10.0))
    with pytest.raises(LogError, match="ends with a state change"):
        log_from_simulation(twinned, "constant_stress", 2, modulus_austenite=params["modulus_austenite"])
