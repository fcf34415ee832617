"""Joint kinematics against closed forms for special geometries, and the moving frame's consistency."""

from __future__ import annotations

import math

import casadi as ca
import mpmath as mp
import numpy as np
import pytest

from sma_opt.kinematics import NOZZLE_TABLE_1, JointGeometry, bending_angle, joint_points, wire_span, wire_strain

THETA = ca.SX.sym("theta")


def _numeric(expression):
    return ca.Function("f", [THETA], [expression])


@pytest.mark.parametrize("theta", [1e-6, 1e-4, 0.01, 0.3, 1.0, 2.0])
@pytest.mark.parametrize("radius", [0.5e-3, 1.6e-3, 3e-3])
def test_span_is_chord_of_offset_arc(theta, radius):
    """a = b = 0, r_B = r_H = r: the wire spans the chord of an arc of radius R - r: 2 (c/theta - r) sin(theta/2)."""
    c = 15e-3
    span = _numeric(wire_span(THETA, 0.0, radius, 0.0, radius, c))
    exact = 2.0 * (c / theta - radius) * math.sin(theta / 2.0)
    assert float(span(theta)) == pytest.approx(exact, rel=1e-12)


def test_straight_joint_span_and_smoothness_at_zero():
    g = NOZZLE_TABLE_1
    args = (g.a, g.r_body, g.b, g.r_moving, g.joint_length)
    span = _numeric(wire_span(THETA, *args))
    slope = _numeric(ca.gradient(wire_span(THETA, *args), THETA))
    assert float(span(0.0)) == pytest.approx(math.hypot(g.a + g.joint_length + g.b, g.r_body - g.r_moving), rel=1e-15)
    # the series branch (|theta| < 1e-3) matches the exact functions where it is used
    from sma_opt.kinematics.joint import _one_minus_cos_over, _sin_over

    with mp.workdps(40):
        for theta in (1e-9, 1e-5, 0.999e-3):
            t = mp.mpf(theta)
            assert float(_numeric(_sin_over(THETA))(theta)) == pytest.approx(float(mp.sin(t) / t), rel=1e-15)
            assert float(_numeric(_one_minus_cos_over(THETA))(theta)) == pytest.approx(float((1 - mp.cos(t)) / t), rel=1e-14)
    assert float(slope(0.999e-3)) == pytest.approx(float(slope(1.001e-3)), rel=1e-3)


def test_small_angle_span_rate_is_minus_radius():
    """d span / d theta at theta = 0 is -r for a = b = 0: the classic lever arm."""
    slope = _numeric(ca.gradient(wire_span(THETA, 0.0, 1.6e-3, 0.0, 1.6e-3, 15e-3), THETA))
    assert float(slope(0.0)) == pytest.approx(-1.6e-3, rel=1e-9)


@pytest.mark.parametrize("theta", [0.1, 0.5, 1.2])
def test_moving_frame_is_tangent_to_the_arc(theta):
    """No kink at P2: the moving structure's axis continues the arc (corrected eq. 1.8)."""
    c, b = 15e-3, 4e-3
    radius = c / theta
    length = ca.SX.sym("length")
    _, p2, p3 = joint_points(THETA, 0.0, 0.0, b, 0.0, length)  # r_H = 0: P3 lies on the moving axis
    points = ca.Function("points", [THETA, length], [p2, p3])
    end, tip = (np.array(v).ravel() for v in points(theta, c))
    axis = (tip - end) / b
    # tangent of the arc at its end: move along the same circle (fixed R) by +-h of arc length
    h = 1e-9
    ahead = np.array(points((c + h) / radius, c + h)[0]).ravel()
    behind = np.array(points((c - h) / radius, c - h)[0]).ravel()
    tangent = (ahead - behind) / np.linalg.norm(ahead - behind)
    np.testing.assert_allclose(axis, tangent, atol=1e-6)


def test_strain_falls_with_bending_and_inverse_round_trips():
    g = NOZZLE_TABLE_1
    strain = _numeric(wire_strain(THETA, g))
    thetas = np.linspace(0.0, 1.0, 50)
    values = np.array([float(strain(t)) for t in thetas])
    assert values[0] == pytest.approx(g.pre_strain, abs=1e-15)
    assert np.all(np.diff(values) < 0)
    for t in (0.05, 0.3, 0.8):
        assert bending_angle(float(strain(t)), g) == pytest.approx(t, abs=1e-10)


def test_table_1_nozzle_bending_for_4_to_1_percent():
    """Table 1 joint, contraction from 4 % to 1 %: 22.2 degrees with the corrected frame.

    The text quotes about 25 degrees from its first-order model (1.4.1) and measures 16
    degrees; the small-angle estimate L0A * 3 % / r = 27.9 degrees bounds ours from above.
    """
    theta = math.degrees(bending_angle(0.01, NOZZLE_TABLE_1))
    assert theta == pytest.approx(22.16, abs=0.01)
    assert 16.0 < theta < 26 * 0.03 / 1.6 * 180 / math.pi


def test_geometry_validation():
    with pytest.raises(ValueError, match="joint_length"):
        JointGeometry.from_mm(0.5, 1.6, 4.0, 1.6, 0.0, 26.0, 0.04)
    with pytest.raises(ValueError, match="pre_strain"):
        JointGeometry.from_mm(0.5, 1.6, 4.0, 1.6, 15.0, 26.0, 4.0)
    with pytest.raises(ValueError, match="exceeds the pre-strain"):
        bending_angle(0.05, NOZZLE_TABLE_1)
