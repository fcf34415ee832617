"""Radau IIA collocation of a locked model: the equations of one interval, and the outputs.

One interval of length ``h`` (s) from the state ``x_start`` is described by the ``degree`` Radau
IIA stages (the last one is the interval's end state), with the inputs linear between the
interval's ends:

    sum_j c[j, r] x_j - h f(x_r, u(tau_r)) = 0,     r = 1..degree,     x_0 = x_start

(``tau``: the collocation points on [0, 1], ``c``: the derivatives of the Lagrange basis there).
Degree ``d`` is of order ``2 d - 1``, stiffly accurate and L-stable. The collocation fit imposes
these equations as constraints, the step kernel (:mod:`sma_opt.statespace.step`) solves them
interval by interval, and the MPCs linearise them: one definition for all.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from sma_opt.statespace.locked import LockedModel

#: Collocation points per interval that :class:`RadauProblem` accepts.
MAX_DEGREE = 9


def radau_coefficients(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Collocation points and derivative matrix of Radau IIA of ``degree`` stages.

    Returns
    -------
    tau : ndarray, (degree + 1,)
        0 and the Radau points on (0, 1] (dimensionless fractions of the interval).
    c : ndarray, (degree + 1, degree + 1)
        ``c[j, r]``: derivative of the j-th Lagrange basis polynomial at ``tau[r]``.
    """
    if not 1 <= degree <= MAX_DEGREE:
        raise ValueError(f"degree must lie in [1, {MAX_DEGREE}], got {degree}")
    tau = [0.0] + list(ca.collocation_points(degree, "radau"))
    c = np.zeros((degree + 1, degree + 1))
    for j in range(degree + 1):
        poly = np.poly1d([1.0])
        for r in range(degree + 1):
            if r != j:
                poly *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        derivative = np.polyder(poly)
        for r in range(degree + 1):
            c[j, r] = derivative(tau[r])
    return np.array(tau), c


class RadauProblem:
    """The interval equations and the outputs of a locked model, as CasADi Functions.

    Parameters
    ----------
    model : LockedModel
        The model (its constants may contain the symbols ``theta``).
    theta : casadi.SX
        Column of the symbolic constants (``SX.sym("theta", 0)`` for none).
    degree : int
        Radau IIA stages per interval.

    Attributes
    ----------
    interval : casadi.Function
        ``(x_start, x_inner, x_end, u0, u1, h, theta) -> residual`` (``ns * degree``): the
        collocation equations above, ``x_inner`` the ``degree - 1`` interior stages as columns.
    output : casadi.Function
        ``(x, u, theta) -> y``, the model's outputs in the order of :attr:`channels` (SI).
    ns, nu : int
        Numbers of states and inputs.
    """

    def __init__(self, model: LockedModel, theta: ca.SX, degree: int) -> None:
        if not isinstance(theta, ca.SX):
            raise TypeError(f"theta must be a casadi.SX column, got {type(theta).__name__}")
        self.model, self.theta, self.degree = model, theta, degree
        ns, nu = len(model.state_names), len(model.input_columns)
        self.ns, self.nu = ns, nu
        tau, c = radau_coefficients(degree)
        self.tau = tau
        x_start, x_end = ca.SX.sym("x_start", ns), ca.SX.sym("x_end", ns)
        x_inner = ca.SX.sym("x_inner", ns, degree - 1)
        u0, u1, h = ca.SX.sym("u0", nu), ca.SX.sym("u1", nu), ca.SX.sym("h")
        columns = [x_start] + [x_inner[:, i] for i in range(degree - 1)] + [x_end]
        residuals = []
        for r in range(1, degree + 1):
            slope = sum(c[j, r] * columns[j] for j in range(degree + 1))
            u = u0 + tau[r] * (u1 - u0)
            residuals.append(slope - h * model.rhs(columns[r], u))
        self.interval = ca.Function("interval", [x_start, x_inner, x_end, u0, u1, h, theta], [ca.vertcat(*residuals)])
        x, u = ca.SX.sym("x", ns), ca.SX.sym("u", nu)
        outputs = model.outputs(x, u)
        self.channels = list(model.output_columns)
        self.output = ca.Function("outputs", [x, u, theta], [ca.vertcat(*[outputs[n] for n in self.channels])])

    def step_equations(self) -> ca.Function:
        """The collocation equations of one interval as ``g(z, p) = 0`` for a Newton solve.

        ``z`` stacks the interior stages and the end state (``ns * degree``); ``p`` stacks the start
        state, the inputs at both ends, the step (s) and the constants (:meth:`step_parameters`).
        """
        ns, d = self.ns, self.degree
        z = ca.SX.sym("z", ns * d)
        x_start, u0, u1, h = ca.SX.sym("xs", ns), ca.SX.sym("u0", self.nu), ca.SX.sym("u1", self.nu), ca.SX.sym("h")
        inner = ca.reshape(z[: ns * (d - 1)], ns, d - 1)
        end = z[ns * (d - 1):]
        residual = self.interval(x_start, inner, end, u0, u1, h, self.theta)
        return ca.Function("radau_equations", [z, ca.vertcat(x_start, u0, u1, h, self.theta)], [residual])


def step_parameters(x_start: np.ndarray, u0: np.ndarray, u1: np.ndarray, h: float, theta: np.ndarray) -> np.ndarray:
    """``p`` of :meth:`RadauProblem.step_equations`: start state, inputs at both ends (SI), step (s), constants."""
    return np.concatenate([x_start, u0, u1, [h], theta])
