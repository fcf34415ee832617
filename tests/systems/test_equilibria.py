"""Closed-form equilibria: they satisfy the force balance they were derived from, exactly."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from sma_opt.parameters import load_parameters
from sma_opt.systems import OpposingPair, SingleSpring, SingleWire


def _random_states(system, rng, n=50):
    for _ in range(n):
        state = []
        for _ in range(system.n_wires):
            x_plus, x_minus, _ = rng.dirichlet([1, 1, 1])
            state += [x_plus, x_minus, rng.uniform(280, 420)]
        yield np.array(state)


def test_single_spring_force_balance_and_lock(rng):
    system = SingleSpring(load_parameters("furst2012_single_spring"))
    k, length, area = system.params["spring_stiffness"], system.params["wire_length"], system.cross_section
    eps_p, sigma_p = 0.031, 150e6
    for state in _random_states(system, rng):
        (sigma,) = system.stresses(ca.DM(state), "coupled", 0.0, [eps_p, sigma_p])
        (eps,) = system.strains(ca.DM(state), [sigma])
        spring_force = sigma_p * area + k * length * (eps_p - float(eps))  # spring stretched by the wire's contraction
        assert float(sigma) * area == pytest.approx(spring_force, rel=1e-12)
    # At the locked state the wire sits at (eps_p, sigma_p): the stated pre-stress at the pre-strain.
    # Fully M+ wire pre-stressed to sigma_p: eps_p = sigma_p / E_M + eps_T (eq. 2.17).
    eps_lock = sigma_p / system.params["modulus_martensite"] + system.params["transformation_strain"]
    state = ca.DM([1.0, 0.0, 295.0])
    (sigma,) = system.stresses(state, "coupled", 0.0, [eps_lock, sigma_p])
    assert float(sigma) == pytest.approx(sigma_p, rel=1e-12)


def test_opposing_pair_force_balance_and_kinematics(rng):
    system = OpposingPair(load_parameters("furst2012_opposing"))
    k, length, area = system.params["spring_stiffness"], system.params["wire_length"], system.cross_section
    eps_p = 0.0333
    for state in _random_states(system, rng):
        stresses = system.stresses(ca.DM(state), "coupled", 0.0, [eps_p, eps_p, 0.0])
        eps1, eps2 = (float(e) for e in system.strains(ca.DM(state), stresses))
        f1, f2 = (float(s) * area for s in stresses)
        assert eps1 + eps2 == pytest.approx(2 * eps_p, abs=1e-15)  # eq. 2.25
        assert f1 == pytest.approx(f2 - k * length * (eps1 - eps_p), rel=1e-9, abs=1e-12)  # eq. 2.23


def test_series_strain_mode_equal_stress_and_mean_strain(rng):
    """Held wires in tension meet the prescribed mean strain; wires longer than the gap go slack instead of pushing."""
    system = OpposingPair(load_parameters("furst2012_opposing"))
    taut = 0
    for state in _random_states(system, rng):
        stresses = system.stresses(ca.DM(state), "strain", 0.02, [])
        strains = system.strains(ca.DM(state), stresses)
        assert float(stresses[0]) == float(stresses[1])
        mean = 0.5 * (float(strains[0]) + float(strains[1]))
        if float(stresses[0]) > 1e6:
            taut += 1
            assert mean == pytest.approx(0.02, rel=1e-12)
        else:
            assert 0.0 <= float(stresses[0]) < 1e6 and mean >= 0.02 - 1e-6
    assert taut > 0


def test_a_held_wire_goes_slack_instead_of_carrying_compression():
    system = SingleWire(load_parameters("furst2012_tensile_100um"))
    state = ca.DM([1.0, 0.0, 295.0])  # fully M+: free strain about eps_T
    (sigma,) = system.stresses(state, "strain", 0.0, [])
    assert 0.0 <= float(sigma) < 1e-9
    assert float(system.strains(state, [sigma])[0]) == pytest.approx(0.042, rel=1e-6)  # its own length
    (held,) = system.stresses(state, "coupled", 0.0, [0.0])
    assert 0.0 <= float(held) < 1e-9


def test_single_wire_modes():
    system = SingleWire(load_parameters("furst2012_tensile_100um"))
    state = ca.DM([0.4, 0.1, 330.0])
    (sigma,) = system.stresses(state, "strain", 0.03, [])
    assert float(system.strains(state, [sigma])[0]) == pytest.approx(0.03, rel=1e-12)
    (held,) = system.stresses(state, "coupled", 0.0, [0.03])
    assert float(held) == pytest.approx(float(sigma), rel=1e-12)
    with pytest.raises(ValueError, match="mode"):
        system.stresses(state, "bogus", 0.0, [])


def test_initial_state_validation():
    system = OpposingPair(load_parameters("furst2012_opposing"))
    assert system.initial_state(0.5, 0.5) == [0.5, 0.5, 295.0, 0.5, 0.5, 295.0]
    with pytest.raises(ValueError, match="x_plus"):
        system.initial_state(1.5)
    with pytest.raises(ValueError, match="at most 1"):
        system.initial_state(0.7, 0.6)
