"""Two opposing wires joined at a junction that drives a linear spring (2.1.3, Fig. 84-85)."""

from __future__ import annotations

from sma_opt.systems.base import WireSystem


class OpposingPair(WireSystem):
    """Wire 1 - junction - wire 2, with a spring of stiffness ``k`` at the junction (eqs. 2.23-2.30).

    Both wires have the reference length ``L0``. Before locking the junction
    slides freely (the spring is disengaged), so both wires carry the same
    stress. Locking at strains ``(eps1_L, eps2_L)`` fixes the total length; a
    junction motion ``delta = L0 (eps1 - eps1_L)`` lengthens wire 1, shortens
    wire 2 by the same amount (``eps2 = eps1_L + eps2_L - eps1``, eq. 2.25) and
    deflects the spring, whose force opposes it (``F1 = F2 - k delta``, eq. 2.23).
    With ``s_L = sigma2 - sigma1`` at locking (zero after a free-junction step)
    and ``K = k L0 / A_c``, the equilibrium is linear in eps1::

        eps1 = (A1/B1 + (eps1_L + eps2_L - A2)/B2 - s_L + K eps1_L) / (1/B1 + 1/B2 + K)

    which for ``eps1_L = eps2_L = eps_p`` is eq. 2.28 with the signs of the K
    terms corrected (the spring adds stiffness; the printed ``- k L0/A_c`` in the
    denominator could even make it vanish) and ``K eps_p`` for ``k eps_p``.

    Outputs: the load cell measures the force in wire 2 (``force_N_2``); the
    displacement is the junction position ``x2 = L0 eps1`` (eq. 2.40).
    """

    name = "opposing"
    n_wires = 2
    n_lock = 3
    structure_keys = ("spring_stiffness",)

    def coupled_strains(self, offsets, compliances, lock) -> list:
        eps1_l, eps2_l, s_l = lock[0], lock[1], lock[2]
        k = self.spring_modulus
        (a1, a2), (b1, b2) = offsets, compliances
        eps1 = (a1 / b1 + (eps1_l + eps2_l - a2) / b2 - s_l + k * eps1_l) / (1.0 / b1 + 1.0 / b2 + k)
        return [eps1, eps1_l + eps2_l - eps1]

    def lock_values(self, strains, stresses) -> list[float]:
        return [strains[0], strains[1], stresses[1] - stresses[0]]

    def displacement(self, strains, stresses):
        return self.params["wire_length"] * strains[0]
