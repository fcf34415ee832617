"""Special functions built from CasADi primitives, accurate and finite everywhere.

CasADi provides ``erf`` but neither ``erfc`` nor the scaled complementary error
function ``erfcx(x) = exp(x**2) * erfc(x)``. The transition probabilities of the
Mueller-Achenbach-Seelecke model are ratios of Gaussian tails, and the naive
``exp(-a**2) / erfc(a)`` is ``0/0`` for ``a`` above about 27, so everything here
works with ``erfcx`` and in the log domain.

All functions accept CasADi ``SX``/``MX`` expressions (and plain floats, which
CasADi promotes). Branches are chosen with ``if_else``; every branch is fed a
clamped argument so that the branch not taken is finite as well, which keeps
values *and* derivatives finite.

Accuracy (checked against mpmath in ``tests/model/test_special.py``):
``erfcx_nonneg`` has a relative error below 1e-14 on [0, 1e6].
"""

from __future__ import annotations

import math

import casadi as ca

SQRT_PI = math.sqrt(math.pi)
_INV_SQRT_PI = 1.0 / SQRT_PI

# W. J. Cody, "Rational Chebyshev approximations for the error function",
# Math. Comp. 23 (1969) 631-637; coefficients as in SPECFUN's CALERF.
_CODY_SWITCH_LOW = 0.46875
_CODY_SWITCH_HIGH = 4.0
_CODY_C = (5.64188496988670089e-1, 8.88314979438837594e0, 6.61191906371416295e1, 2.98635138197400131e2,
           8.81952221241769090e2, 1.71204761263407058e3, 2.05107837782607147e3, 1.23033935479799725e3,
           2.15311535474403846e-8)
_CODY_D = (1.57449261107098347e1, 1.17693950891312499e2, 5.37181101862009858e2, 1.62138957456669019e3,
           3.29079923573345963e3, 4.36261909014324716e3, 3.43936767414372164e3, 1.23033935480374942e3)
_CODY_P = (3.05326634961232344e-1, 3.60344899949804439e-1, 1.25781726111229246e-1, 1.60837851487422766e-2,
           6.58749161529837803e-4, 1.63153871373020978e-2)
_CODY_Q = (2.56852019228982242e0, 1.87295284992346047e0, 5.27905102951428412e-1, 6.05183413124413191e-2,
           2.33520497626869185e-3)


def erfcx_nonneg(x):
    """Scaled complementary error function ``exp(x^2) erfc(x)`` for ``x >= 0``.

    Three branches, after Cody (1969): ``exp(x^2) (1 - erf(x))`` below 0.46875
    (where erfc > 0.5, so nothing cancels), a degree-8 rational function on
    [0.46875, 4], and ``(1/sqrt(pi) - R(1/x^2)/x^2) / x`` above 4. Each branch
    gets its argument clamped to an interval a little wider than the one where
    it is selected: every branch stays finite, and no clamp is active (with its
    ambiguous derivative) where its branch is used.

    Parameters
    ----------
    x : casadi expression or float
        Argument, dimensionless, ``x >= 0`` (callers pass ``|x|``).

    Returns
    -------
    casadi expression
        ``erfcx(x)``, in (0, 1].
    """
    x_low = ca.fmax(ca.fmin(x, 1.0), -1.0)
    low = ca.exp(x_low**2) * (1.0 - ca.erf(x_low))
    return ca.if_else(x < _CODY_SWITCH_LOW, low, _erfcx_rational(ca.fmax(x, 0.25)))


def _erfcx_rational(x):
    """Cody's two rational branches of ``erfcx`` for ``x >= 0.46875`` (x is clamped below at 0.25)."""
    x_mid = ca.fmax(ca.fmin(x, 5.0), 0.25)
    numerator, denominator = _CODY_C[8] * x_mid, x_mid
    for c, d in zip(_CODY_C[:7], _CODY_D[:7]):
        numerator = (numerator + c) * x_mid
        denominator = (denominator + d) * x_mid
    mid = (numerator + _CODY_C[7]) / (denominator + _CODY_D[7])

    x_high = ca.fmax(x, 3.0)
    z = 1.0 / x_high**2
    numerator, denominator = _CODY_P[5] * z, z
    for p, q in zip(_CODY_P[:4], _CODY_Q[:4]):
        numerator = (numerator + p) * z
        denominator = (denominator + q) * z
    high = (_INV_SQRT_PI - z * (numerator + _CODY_P[4]) / (denominator + _CODY_Q[4])) / x_high

    return ca.if_else(x <= _CODY_SWITCH_HIGH, mid, high)


def log_erfc_ratio(a):
    """``log(exp(-a^2) / erfc(a))`` for any real ``a``, without under/overflow.

    This is the log of the (dimensionless) escape rate from a one-sided
    parabolic well whose barrier sits ``a`` thermal widths from the minimum
    (eq. 2.3). Three branches: below 0.46875 (every negative ``a`` included)
    ``erfc(a) = 1 - erf(a)`` is at least 0.5, so ``-a^2 - log1p(-erf(a))`` loses
    nothing; above, ``-log(erfcx(a))`` from Cody's rational forms (grows like
    ``log(a sqrt(pi))``).
    """
    a_low = ca.fmin(a, 1.0)  # margins: no clamp is active where its branch is chosen
    low = -(a_low**2) - ca.log1p(-ca.erf(a_low))
    high = -ca.log(_erfcx_rational(ca.fmax(a, 0.25)))
    return ca.if_else(a < _CODY_SWITCH_LOW, low, high)


def log_gaussian_interval_mass(u, s):
    """``log( exp(u^2) * (erfc(u) - erfc(u + s)) )`` for ``u >= 0``, ``s > 0``.

    The probability mass of a Gaussian between ``u`` and ``u + s``, scaled by
    its value at ``u``; used for the austenite well when the stress lies
    outside ``[-sigma_A, sigma_A]``, where ``erf(a) + erf(b)`` would cancel
    catastrophically. Computed as ``erfcx(u) - exp(-c) erfcx(u + s)`` with
    ``c = s (2u + s)``: the subtraction loses at most ``log10(1/c)`` digits
    (about ``1/(1 - exp(-c))``). The rates call it with the floored well width,
    for which ``c >= s^2 >= 0.006``, so at most 2.2 of 16 digits are lost.
    """
    u = ca.fmax(u, -0.25)  # margin: the clamp is never active where this branch is chosen
    c = s * (2.0 * u + s)
    mass = erfcx_nonneg(u) - ca.exp(-ca.fmin(c, 700.0)) * erfcx_nonneg(u + s)
    return ca.log(ca.fmax(mass, 1e-300))


def softplus(z):
    """``log(1 + exp(z))`` evaluated stably for any real ``z``."""
    return ca.fmax(z, 0.0) + ca.log1p(ca.exp(-ca.fabs(z)))


def soft_floor(z, floor: float, sharpness: float = 1.0):
    """Smooth ``max(z, floor)``: ``floor + softplus(k (z - floor)) / k``.

    Differs from ``z`` by ``log1p(exp(-k (z - floor))) / k`` above the floor.
    """
    return floor + softplus(sharpness * (z - floor)) / sharpness
