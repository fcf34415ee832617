"""Uniform-arc bending kinematics of an SMA-actuated compliant joint (dissertation 1.2.3).

Fixed frame (x, y): the joint's fixed end at the origin, the joint extending
along -x, the wire side at +y. The joint is a uniform arc of length ``c``
bending toward the wire by the angle ``theta`` (radius ``R = c / theta``). Points
(eqs. 1.5-1.9)::

    P1 = (a, r_B)                                  wire attachment on the fixed structure
    P2 = (-R sin(theta), R (1 - cos(theta)))       end of the arc = origin of the moving frame
    P3 = P2 + T(-theta) (-b, r_H)                  wire attachment on the moving structure

The moving frame rotates *clockwise* by theta: the arc's tangent at P2 is
``(-cos theta, sin theta)``, which is ``T(-theta)`` applied to the initial tangent
``(-1, 0)``. The printed eq. 1.8 uses ``T(+theta)``, which turns the moving
structure the other way and leaves a kink of ``2 theta`` at P2 (see
docs/corrections.md). The wire is guided through its attachment points, so the
span ``|P1 - P3|`` shortens by ``L0A (eps_pre - eps)`` when the wire strain
drops from ``eps_pre`` (no bending) to ``eps`` (eqs. 1.10-1.13).

Everything is a CasADi expression in theta (and the geometry), smooth through
``theta = 0``: ``sin(theta)/theta`` and ``(1 - cos(theta))/theta`` switch to their
Taylor series below ``|theta| = 1e-3`` (both forms agree to rounding there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import brentq

_SERIES_BELOW = 1e-3


def _sin_over(theta):
    """``sin(theta) / theta``, smooth at 0."""
    small = ca.fabs(theta) < _SERIES_BELOW
    safe = ca.if_else(small, 1.0, theta)
    t2 = theta * theta
    return ca.if_else(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, ca.sin(safe) / safe)


def _one_minus_cos_over(theta):
    """``(1 - cos(theta)) / theta``, smooth at 0."""
    small = ca.fabs(theta) < _SERIES_BELOW
    safe = ca.if_else(small, 1.0, theta)
    t2 = theta * theta
    return ca.if_else(small, theta / 2.0 - theta * t2 / 24.0 + theta * t2 * t2 / 720.0, (1.0 - ca.cos(safe)) / safe)


def rotation(angle):
    """2-D rotation matrix by ``angle`` (counter-clockwise positive)."""
    return ca.vertcat(ca.horzcat(ca.cos(angle), -ca.sin(angle)), ca.horzcat(ca.sin(angle), ca.cos(angle)))


@dataclass(frozen=True)
class JointGeometry:
    """Geometry of one wire across a compliant joint (Table 1, Table 2), SI units (m).

    Attributes
    ----------
    a, r_body : float
        Axial and radial coordinates of the wire attachment on the fixed structure (a, r_B).
    b, r_moving : float
        Axial and radial coordinates of the attachment on the moving structure (b, r_H).
    joint_length : float
        Arc length c of the compliant joint.
    wire_length : float
        Austenitic free length L0A of the wire.
    pre_strain : float
        Wire strain with the joint straight (eps_pre, eq. 1.13).
    """

    a: float
    r_body: float
    b: float
    r_moving: float
    joint_length: float
    wire_length: float
    pre_strain: float

    def __post_init__(self) -> None:
        for name in ("a", "r_body", "b", "r_moving"):
            value = getattr(self, name)
            if not (0.0 <= value < 1.0):
                raise ValueError(f"JointGeometry.{name} must lie in [0, 1) m, got {value}")
        for name in ("joint_length", "wire_length"):
            value = getattr(self, name)
            if not (0.0 < value < 10.0):
                raise ValueError(f"JointGeometry.{name} must lie in (0, 10) m, got {value}")
        if not (0.0 <= self.pre_strain <= 0.1):
            raise ValueError(f"JointGeometry.pre_strain must lie in [0, 0.1], got {self.pre_strain}")

    @classmethod
    def from_mm(cls, a, r_body, b, r_moving, joint_length, wire_length, pre_strain) -> JointGeometry:
        """Build from lengths in mm (as the dissertation's tables give them)."""
        return cls(a * 1e-3, r_body * 1e-3, b * 1e-3, r_moving * 1e-3, joint_length * 1e-3, wire_length * 1e-3, pre_strain)


#: The Smart Inhaler nozzle joint of Table 1.
NOZZLE_TABLE_1 = JointGeometry.from_mm(a=0.5, r_body=1.6, b=4.0, r_moving=1.6, joint_length=15.0, wire_length=26.0, pre_strain=0.04)


def joint_points(theta, a, r_body, b, r_moving, joint_length):
    """``(P1, P2, P3)`` as CasADi 2-vectors for bending angle ``theta`` (rad), eqs. 1.5-1.9 (corrected 1.8)."""
    p1 = ca.vertcat(a, r_body)
    p2 = joint_length * ca.vertcat(-_sin_over(theta), _one_minus_cos_over(theta))
    p3 = p2 + ca.mtimes(rotation(-theta), ca.vertcat(-b, r_moving))
    return p1, p2, p3


def wire_span(theta, a, r_body, b, r_moving, joint_length):
    """Distance ``|P1 - P3|`` (m) between the wire's attachment points (eq. 1.12)."""
    p1, _, p3 = joint_points(theta, a, r_body, b, r_moving, joint_length)
    return ca.norm_2(p1 - p3)


def wire_strain(theta, geometry: JointGeometry):
    """Wire strain at bending angle ``theta``: ``eps_pre - (span(0) - span(theta)) / L0A`` (eqs. 1.10-1.13)."""
    g = geometry
    args = (g.a, g.r_body, g.b, g.r_moving, g.joint_length)
    return g.pre_strain - (wire_span(0.0, *args) - wire_span(theta, *args)) / g.wire_length


def bending_angle(strain: float, geometry: JointGeometry, theta_max: float = math.pi) -> float:
    """Bending angle (rad) at which the wire strain is ``strain`` (inverse of :func:`wire_strain`).

    Solved by bracketing (Brent's method) on ``[0, theta_max]``, where the strain
    falls monotonically for the geometries of interest; raises ValueError when
    ``strain`` lies outside the reachable range, naming it.
    """
    theta = ca.SX.sym("theta")
    f = ca.Function("joint_strain", [theta], [wire_strain(theta, geometry)])
    g = lambda t: float(f(t)) - strain  # noqa: E731
    if not (geometry.pre_strain >= strain):
        raise ValueError(f"strain {strain} exceeds the pre-strain {geometry.pre_strain}: the joint would bend backwards")
    if g(theta_max) > 0:
        raise ValueError(f"strain {strain} is not reached within theta <= {theta_max:.3f} rad "
                         f"(strain there: {float(f(theta_max)):.4f})")
    if g(0.0) == 0:
        return 0.0
    return brentq(g, 0.0, theta_max, xtol=1e-14, rtol=1e-14)


def bending_curve(geometry: JointGeometry, strains: np.ndarray) -> np.ndarray:
    """Bending angles (rad) for an array of wire strains."""
    return np.array([bending_angle(float(s), geometry) for s in strains])
