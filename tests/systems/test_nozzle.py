"""The three-wire nozzle joint: virtual-work equilibrium, symmetry, and its linearised kinematics."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from sma_opt.kinematics import wire_span
from sma_opt.parameters import load_parameters
from sma_opt.protocols import PreStress, PreTreatment, Protocol, Rest, TrianglePower, per_length
from sma_opt.simulate import simulate
from sma_opt.systems import NozzleJoint
from sma_opt.systems.nozzle import AZIMUTHS


@pytest.fixture(scope="module")
def nozzle():
    return NozzleJoint(load_parameters("furst2012_nozzle"))


def _state(fractions):
    state = []
    for x_plus, x_minus in fractions:
        state += [x_plus, x_minus, 330.0]
    return ca.DM(state)


def test_equilibrium_balances_moment_and_axial_force(nozzle, rng):
    p = nozzle.params
    for _ in range(20):
        fractions = [tuple(rng.dirichlet([1, 1, 1])[:2]) for _ in range(3)]
        lock = [0.04, 0.041, 0.039, 0.9]
        state = _state(fractions)
        offsets, compliances = nozzle._offsets_and_compliances(state)
        q_x, q_y, w = (float(v) for v in nozzle.bending(offsets, compliances, lock))
        stresses = [float(s) for s in nozzle.stresses(state, "coupled", 0.0, lock)]
        forces = [nozzle.strands * s * nozzle.cross_section for s in stresses]
        moment = sum(f * nozzle.lever_arm * np.array([math.cos(phi), math.sin(phi)]) for f, phi in zip(forces, AZIMUTHS))
        np.testing.assert_allclose(p["joint_bending_stiffness"] * np.array([q_x, q_y]), moment, rtol=1e-9, atol=1e-15)
        assert p["joint_axial_stiffness"] * w == pytest.approx(sum(forces) - lock[3], rel=1e-9, abs=1e-12)


def test_symmetric_state_leaves_joint_straight(nozzle):
    state = _state([(1.0, 0.0)] * 3)
    stresses = nozzle.stresses(state, "stress", 160e6, [])
    strains = [float(e) for e in nozzle.strains(state, stresses)]
    lock = nozzle.lock_values(strains, [160e6] * 3)
    offsets, compliances = nozzle._offsets_and_compliances(state)
    q_x, q_y, w = (float(v) for v in nozzle.bending(offsets, compliances, lock))
    assert abs(q_x) < 1e-15 and abs(q_y) < 1e-15 and abs(w) < 1e-18


def test_lever_arm_is_kinematic_span_rate(nozzle):
    p = nozzle.params
    theta = ca.SX.sym("theta")
    span = ca.Function("span", [theta], [wire_span(theta, p["attach_axial_body"], p["attach_radius_body"],
                                                   p["attach_axial_moving"], p["attach_radius_moving"], p["joint_length"])])
    slope = (float(span(1e-6)) - float(span(-1e-6))) / 2e-6
    assert nozzle.lever_arm == pytest.approx(-slope, rel=1e-6)
    assert nozzle.lever_arm == pytest.approx(p["attach_radius_body"], rel=1e-9)  # r_B = r_H = r in Table 1


@pytest.mark.parametrize("actuator", [1, 2, 3])
def test_heating_one_actuator_moves_tip_toward_it(nozzle, actuator):
    params = nozzle.params
    protocol = Protocol((PreTreatment(per_length(0.0015, params["wire_length"])), PreStress(160e6), Rest(1.0),
                         TrianglePower(per_length(0.005, params["wire_length"]), 0.2, 1, wire=actuator)))
    df = simulate(nozzle, None, protocol).to_dataframe()
    cycling = df[df.segment == df.segment.max()]
    peak = cycling.loc[cycling.displacement_m.idxmax()]
    direction = math.atan2(peak.tip_y_m, peak.tip_x_m)
    assert math.cos(direction - AZIMUTHS[actuator - 1]) > 0.999
    assert peak.displacement_m > 1e-3
    assert cycling[f"strain_{actuator}"].min() < cycling[f"strain_{actuator}"].iloc[0] - 0.01  # it contracted
