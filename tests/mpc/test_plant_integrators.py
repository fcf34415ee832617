"""Plants of one population share their integrators (the drawn constants as inputs), compiled or not."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.population import WireSpread, build_plant, draw, wire_plant

#: State scales of the single SMA-spring (x+, x-: fractions; T: K) for the comparison.
SCALE = np.array([1.0, 1.0, 100.0])


def _run(plant, steps: int = 120) -> np.ndarray:
    """Heat at 0.15 W then cool, every other period with a 0.5 ms computation delay (the hold integrator too)."""
    states = []
    for k in range(steps):
        plant.step(np.array([0.15 if k < steps // 2 else 0.0]), delay_s=0.5e-3 if k % 2 else 0.0)
        states.append(plant.state.copy())
    return np.array(states)


@pytest.mark.parametrize("compiled", [False, True])
def test_a_shared_integrator_gives_each_wire_its_own_trajectory(compiled):
    wires = draw("single_spring", 2, 11, WireSpread(polycrystal_stress_spread=None))
    plain = [_run(build_plant(w.system, w.params, w.sensor)) for w in wires]
    plants = [wire_plant(w, compiled=compiled) for w in wires]
    assert plants[0]._step is plants[1]._step  # one integrator for the population
    shared = [_run(p) for p in plants]
    assert plants[0]._hold_integrator() is plants[1]._hold_integrator()
    for own, reference in zip(shared, plain):
        assert np.ptp(reference[:, 2]) > 10.0  # the wire heats: the comparison covers a transient (K)
        np.testing.assert_array_less(np.max(np.abs(own - reference) / SCALE, axis=0), 1e-8)
    # the wires differ (the constants reach the shared integrator)
    assert np.max(np.abs(shared[0][:, 2] - shared[1][:, 2])) > 0.1


def test_unknown_shared_keys_are_refused():
    wire = draw("single_spring", 1, 11, WireSpread(polycrystal_stress_spread=None))[0]
    with pytest.raises(ValueError, match="shared_keys.*not keys"):
        build_plant("single_spring", wire.params, shared_keys=("no_such_constant",))
