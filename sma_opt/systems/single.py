"""A single wire: alone (tensile tests) or in series with a pre-stretched linear spring (2.1.2)."""

from __future__ import annotations

from sma_opt.systems.base import WireSystem


class SingleWire(WireSystem):
    """One wire between a fixed clamp and a load or displacement actuator (Appendix B tensile tests).

    Coupled mode: both ends held, the wire at the strain it had when locked. Held by a
    displacement, the wire goes slack rather than carry compression (see ``slack``).
    Displacement: wire elongation from the austenitic reference length, ``L0 eps`` (m).
    """

    name = "single_wire"
    n_wires = 1
    n_lock = 1
    slack_in_coupled = True

    def coupled_strains(self, offsets, compliances, lock) -> list:
        return [lock[0]]

    def lock_values(self, strains, stresses) -> list[float]:
        return [strains[0]]

    def displacement(self, strains, stresses):
        return self.params["wire_length"] * strains[0]


class SingleSpring(WireSystem):
    """One wire in series with a linear bias spring of stiffness ``k`` (2.1.2, Fig. 63-65).

    The wire is pre-stressed (or pre-strained) by the protocol with the other end
    of the spring held by the actuator; locking fixes the total length. With
    ``(eps_p, sigma_p)`` the wire strain and stress at locking, a contraction of
    the wire by ``L0 (eps_p - eps)`` stretches the spring by the same amount, so
    the wire force is ``F = sigma_p A + k L0 (eps_p - eps)``. With the
    constitutive law ``sigma = (eps - A_x) / B`` (eq. 2.9) this is linear in eps::

        eps = (A_x / B + sigma_p + K eps_p) / (1 / B + K),   K = k L0 / A_c

    The printed eqs. 2.16-2.20 take the spring force as ``k delta`` from the
    locked position (dropping the pre-stress), write ``k eps_p`` where
    ``K eps_p`` is meant (N/m against Pa) and have the wrong sign on K; see
    docs/corrections.md.

    Displacement: wire elongation from the austenitic reference length, ``L0 eps``
    (m); the flexure deflection of eq. 2.16 is ``L0 (eps - eps_p)``.
    """

    name = "single_spring"
    n_wires = 1
    n_lock = 2
    structure_keys = ("spring_stiffness",)

    def coupled_strains(self, offsets, compliances, lock) -> list:
        eps_p, sigma_p = lock[0], lock[1]
        k = self.spring_modulus
        a, b = offsets[0], compliances[0]
        return [(a / b + sigma_p + k * eps_p) / (1.0 / b + k)]

    def lock_values(self, strains, stresses) -> list[float]:
        return [strains[0], stresses[0]]

    def displacement(self, strains, stresses):
        return self.params["wire_length"] * strains[0]
