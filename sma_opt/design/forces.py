"""Moment balance and stresses of an SMA-actuated compliant joint (dissertation 1.2.4), as CasADi expressions.

Uniform bending (the arc of :mod:`sma_opt.kinematics.joint`): the joint resists with
``M_J = E I_z theta / c`` (eqs. 1.14-1.15); gravity on the moved structure adds
``M_G = m g x_cg cos(theta)`` (eq. 1.16, optional). Summing moments about the
joint's fixed end P0 (eq. 1.17), the wire force ``F`` acting at P3 toward P1 must
supply ``M_J + M_G`` through its moment arm::

    arm = p3_y u_x - p3_x u_y,     u = (P1 - P3) / |P1 - P3|
    F arm = M_J + M_G                                             (1.17-1.20)

(positive for a wire that bends the joint the way the kinematics assume). The
printed eq. 1.20 writes ``F_G cos(theta)`` for the gravity moment, dropping the
lever arm ``x_cg`` of eq. 1.16 (see docs/corrections.md). Stresses: wire
``4 F / (pi d^2)`` (eq. 1.21), joint surface ``H_J E theta / (2 c)`` (eq. 1.22).

Design problems should constrain ``M_J + M_G <= sigma_max (pi d^2 / 4) arm``
rather than divide by the arm, which vanishes for a wire through P0.
"""

from __future__ import annotations

import math

import casadi as ca

from sma_opt.kinematics.joint import joint_points

GRAVITY = 9.80665  # m/s^2


def second_moment_of_area(width, height):
    """``I_z = B_J H_J^3 / 12`` of a rectangular joint cross-section, m^4 (eq. 1.14)."""
    return width * height**3 / 12.0


def joint_moment(theta, modulus, width, height, joint_length):
    """Bending moment of the uniformly bent joint, N m (eq. 1.15)."""
    return modulus * second_moment_of_area(width, height) * theta / joint_length


def gravity_moment(theta, mass, lever_arm):
    """Moment of gravity on the moved structure, N m: ``m g x_cg cos(theta)`` (eq. 1.16)."""
    return mass * GRAVITY * lever_arm * ca.cos(theta)


def wire_moment_arm(theta, a, r_body, b, r_moving, joint_length):
    """Moment arm (m) about P0 of a unit wire force at P3 pointing to P1 (the bracket of eq. 1.20)."""
    p1, _, p3 = joint_points(theta, a, r_body, b, r_moving, joint_length)
    direction = (p1 - p3) / ca.norm_2(p1 - p3)
    return p3[1] * direction[0] - p3[0] * direction[1]


def wire_force(theta, a, r_body, b, r_moving, joint_length, modulus, width, height, mass=0.0, lever_arm=0.0):
    """Wire tension (N) that holds the joint at ``theta`` (eqs. 1.17-1.20, with the gravity lever arm)."""
    moment = joint_moment(theta, modulus, width, height, joint_length) + gravity_moment(theta, mass, lever_arm)
    return moment / wire_moment_arm(theta, a, r_body, b, r_moving, joint_length)


def wire_stress(force, diameter):
    """Wire stress (Pa), eq. 1.21."""
    return 4.0 * force / (math.pi * diameter**2)


def joint_peak_stress(theta, modulus, height, joint_length):
    """Peak bending stress (Pa) at the joint surface, eq. 1.22."""
    return height * modulus * theta / (2.0 * joint_length)
