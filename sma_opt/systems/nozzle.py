"""Three-wire nozzle joint (2.1.4, 2.2.3): three actuators 120 degrees apart around a compliant joint.

Assumptions (state them, since the dissertation gives only the geometry):

* Actuators at azimuths 90, -30 and -150 degrees in the top view (actuator 1 on +y, actuator 2
  clockwise into +x/-y, Fig. 111), each ``wire_strands`` parallel strands of length
  ``L_s = wire_length / wire_strands`` between attachments ``(a, r_B)`` and ``(b, r_H)``
  (Table 1), guided so that a span change is a strand length change.
* The joint bends as a uniform arc (1.2.3) with bending vector ``q = (q_x, q_y)``: angle
  ``|q|``, toward the direction of ``q``. Its moment is ``k_J q`` (eq. 1.15, ``k_J = EI/c``);
  the wire forces also compress it axially by ``w``, with ``k_a w`` the change of the wire
  forces' sum since locking.
* Kinematics linearised about the straight joint: wire i's span changes by
  ``-(rho q . u_i + w)``, ``u_i`` the unit vector toward actuator i and
  ``rho = -d span / d theta`` at ``theta = 0`` from :mod:`sma_opt.kinematics.joint`
  (``= r`` for ``r_B = r_H = r``). The neglected second-order term, the chord shortening
  common to all wires, is ``c theta^2 / 24``: 12 % of ``rho theta`` at 0.3 rad (17 degrees)
  for the Table 1 joint. Tip: ``q (c (1 - cos t)/t^2 + L_tip sin(t)/t)``, ``t = |q|``
  (exact for the uniform arc).
* Virtual work gives the equilibrium, linear in ``(q, w)``: a 3 x 3 symmetric system solved
  in closed form (no iteration)::

      [k_J I + sum g_i rho^2/L_s u_i u_i^T] q + sum g_i rho/L_s u_i w = sum g_i rho e_i u_i
      sum g_i rho/L_s u_i . q + [k_a + sum g_i/L_s] w = sum g_i e_i - F_L

  with ``g_i = n_s A_c / B_i``, ``e_i = eps_L,i - A_i`` (A_i, B_i of eqs. 2.21-2.22) and
  ``F_L`` the sum of the wire forces at locking, when ``q = w = 0``.

Outputs: per-actuator strain, stress, force (all strands), resistance (both strands in
series); ``tip_x_m``, ``tip_y_m`` and ``displacement_m`` = tip distance from the centre.
"""

from __future__ import annotations

import math
from functools import cached_property

import casadi as ca

from sma_opt.kinematics.joint import wire_span
from sma_opt.systems.base import WireSystem

#: Azimuths (rad) of actuators 1, 2, 3 in the top view.
AZIMUTHS = (math.pi / 2, math.pi / 2 - 2 * math.pi / 3, math.pi / 2 - 4 * math.pi / 3)


def _lateral_factor(theta_sq, joint_length: float, tip_length: float):
    """``c (1 - cos t)/t^2 + L_tip sin(t)/t`` as a smooth function of ``t^2``."""
    small = theta_sq < 1e-6
    safe = ca.if_else(small, 1.0, theta_sq)
    t = ca.sqrt(safe)
    exact = joint_length * (1 - ca.cos(t)) / safe + tip_length * ca.sin(t) / t
    series = joint_length * (0.5 - theta_sq / 24.0) + tip_length * (1 - theta_sq / 6.0)
    return ca.if_else(small, series, exact)


def _solve_3x3(m, rhs):
    """Cramer's rule for a 3 x 3 system given as nested lists (any CasADi or float entries)."""

    def det(a):
        return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
                + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))

    full = det(m)
    out = []
    for k in range(3):
        replaced = [[rhs[r] if c == k else m[r][c] for c in range(3)] for r in range(3)]
        out.append(det(replaced) / full)
    return out


class NozzleJoint(WireSystem):
    """Three actuators around a compliant joint; see the module docstring for the model."""

    name = "nozzle"
    n_wires = 3
    n_lock = 4
    series_wires = False
    structure_keys = ("attach_axial_body", "attach_radius_body", "attach_axial_moving", "attach_radius_moving",
                      "joint_length", "joint_bending_stiffness", "joint_axial_stiffness", "tip_length")
    optional_keys = ("wire_strands",)

    @cached_property
    def lever_arm(self) -> float:
        """``rho = -d span / d theta`` at the straight joint, m."""
        p = self.params
        theta = ca.SX.sym("theta")
        span = wire_span(theta, p["attach_axial_body"], p["attach_radius_body"], p["attach_axial_moving"],
                         p["attach_radius_moving"], p["joint_length"])
        return -float(ca.Function("span_rate", [theta], [ca.gradient(span, theta)])(0.0))

    @property
    def strand_length(self) -> float:
        return self.params["wire_length"] / self.strands

    def bending(self, offsets, compliances, lock):
        """``(q_x, q_y, w)``: bending vector (rad) and axial compression (m) in the coupled mode."""
        p = self.params
        rho, length = self.lever_arm, self.strand_length
        k_bend, k_axial = p["joint_bending_stiffness"], p["joint_axial_stiffness"]
        directions = [(math.cos(phi), math.sin(phi)) for phi in AZIMUTHS]
        m = [[k_bend, 0.0, 0.0], [0.0, k_bend, 0.0], [0.0, 0.0, k_axial]]
        rhs = [0.0, 0.0, -lock[3]]
        for i, u in enumerate(directions):
            g = self.strands * self.cross_section / compliances[i]
            e = lock[i] - offsets[i]
            for r in range(2):
                for c in range(2):
                    m[r][c] = m[r][c] + g * rho**2 / length * u[r] * u[c]
                m[r][2] = m[r][2] + g * rho / length * u[r]
                m[2][r] = m[2][r] + g * rho / length * u[r]
                rhs[r] = rhs[r] + g * rho * e * u[r]
            m[2][2] = m[2][2] + g / length
            rhs[2] = rhs[2] + g * e
        solution = _solve_3x3(m, rhs)
        return solution[0], solution[1], solution[2]

    def coupled_strains(self, offsets, compliances, lock) -> list:
        q_x, q_y, w = self.bending(offsets, compliances, lock)
        rho, length = self.lever_arm, self.strand_length
        return [lock[i] - (rho * (q_x * math.cos(phi) + q_y * math.sin(phi)) + w) / length for i, phi in enumerate(AZIMUTHS)]

    def lock_values(self, strains, stresses) -> list[float]:
        total_force = sum(self.strands * s * self.cross_section for s in stresses)
        return [*strains, total_force]

    def displacement(self, strains, stresses):
        return 0.0  # replaced by the tip distance in extra_outputs

    def extra_outputs(self, state, mode: str, lock) -> dict[str, object]:
        if mode != "coupled":
            return {"tip_x_m": 0.0, "tip_y_m": 0.0, "displacement_m": 0.0, "bending_rad": 0.0}
        offsets, compliances = self._offsets_and_compliances(state)
        q_x, q_y, _ = self.bending(offsets, compliances, lock)
        theta_sq = q_x**2 + q_y**2
        factor = _lateral_factor(theta_sq, self.params["joint_length"], self.params["tip_length"])
        tip_x, tip_y = factor * q_x, factor * q_y
        return {"tip_x_m": tip_x, "tip_y_m": tip_y, "displacement_m": ca.sqrt(tip_x**2 + tip_y**2 + 1e-300),
                "bending_rad": ca.sqrt(theta_sq + 1e-300)}
