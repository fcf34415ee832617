"""Gain search for the PI/PID baselines: a logarithmic grid, then Nelder-Mead from its best point.

The search minimises a cost of the gains (for the benchmarks: the mean true tracking error, mm RMS,
over the training wires and set points of :mod:`mpc.montecarlo`); it never sees the wires the
tables report on. Procedure (:func:`search_gains`):

1. evaluate every point of the grid (:class:`GainGrid`: the product of the listed ``kp``, ``ki``,
   ``kd`` values; zero is allowed and means that term off);
2. from the best grid point, Nelder-Mead on the logarithms of its non-zero gains (the zero gains
   stay off), ``refine_evaluations`` cost evaluations at most (0: the grid alone);
3. the best gains seen anywhere, with every evaluation, are returned.

A cost that is not finite (an unstable loop, a failed run) counts as +inf.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import product

import numpy as np


@dataclass(frozen=True)
class GainGrid:
    """Candidate gains: ``kp`` (W/m), ``ki`` (W/(m s)), ``kd`` (W s/m); each a tuple of values >= 0."""

    kp: tuple[float, ...]
    ki: tuple[float, ...] = (0.0,)
    kd: tuple[float, ...] = (0.0,)

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            values = getattr(self, name)
            if not isinstance(values, tuple) or not values or not all(
                    isinstance(v, (int, float)) and np.isfinite(v) and 0 <= v <= 1e12 for v in values):
                raise ValueError(f"GainGrid.{name} must be a non-empty tuple of gains in [0, 1e12], got {values!r}")

    def points(self) -> list[tuple[float, float, float]]:
        return [tuple(map(float, p)) for p in product(self.kp, self.ki, self.kd)]

    def describe(self) -> dict[str, list[float]]:
        return {"kp": list(self.kp), "ki": list(self.ki), "kd": list(self.kd)}


@dataclass(frozen=True)
class TuningResult:
    """The best gains ``(kp, ki, kd)``, their cost, and every evaluation ``[(gains, cost)]`` in order."""

    gains: tuple[float, float, float]
    cost: float
    evaluations: list[tuple[tuple[float, float, float], float]] = field(default_factory=list)
    grid: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kp": self.gains[0], "ki": self.gains[1], "kd": self.gains[2], "cost": self.cost,
                "evaluations": len(self.evaluations), "grid": self.grid}


def search_gains(cost: Callable[[tuple[float, float, float]], float], grid: GainGrid,
                 refine_evaluations: int = 0, progress: Callable[[str], None] | None = None) -> TuningResult:
    """Minimise ``cost((kp, ki, kd))`` over ``grid``, then refine (see the module docstring).

    Parameters
    ----------
    cost : callable
        Gains -> a number to minimise (e.g. mm RMS).
    grid : GainGrid
    refine_evaluations : int
        At most this many Nelder-Mead evaluations after the grid (0 to 10000).
    progress : callable, optional
        Called with a one-line note after each evaluation.
    """
    if not (isinstance(refine_evaluations, int) and 0 <= refine_evaluations <= 10000):
        raise ValueError(f"refine_evaluations must be an integer in [0, 10000], got {refine_evaluations!r}")
    evaluations: list[tuple[tuple[float, float, float], float]] = []

    def judged(gains: tuple[float, float, float]) -> float:
        value = float(cost(gains))
        value = value if np.isfinite(value) else np.inf
        evaluations.append((gains, value))
        if progress is not None:
            progress(f"gains {gains}: {value:.4g}")
        return value

    for point in grid.points():
        judged(point)
    best = min(evaluations, key=lambda e: e[1])
    free = [i for i, g in enumerate(best[0]) if g > 0]
    if refine_evaluations > 0 and free and np.isfinite(best[1]):
        from scipy.optimize import minimize

        start = np.log(np.array([best[0][i] for i in free]))

        def of_logs(logs: np.ndarray) -> float:
            gains = list(best[0])
            for i, value in zip(free, np.exp(logs)):
                gains[i] = float(value)
            return judged(tuple(gains))

        minimize(of_logs, start, method="Nelder-Mead",
                 options={"maxfev": refine_evaluations, "xatol": 1e-3, "fatol": 1e-6,
                          "initial_simplex": np.vstack([start] + [start + 0.3 * np.eye(len(free))[j]
                                                                  for j in range(len(free))])})
    gains, value = min(evaluations, key=lambda e: e[1])
    return TuningResult(gains, value, evaluations, grid.describe())
