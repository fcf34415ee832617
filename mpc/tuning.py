"""Gain search for the PI/PID baselines: a logarithmic grid, steps beyond its edges, then Nelder-Mead.

The search minimises a cost of the gains (for the benchmarks: the mean true tracking error, mm RMS,
over the training wires and set points of :mod:`mpc.montecarlo`); it never sees the wires the
tables report on. Procedure (:func:`search_gains`):

1. evaluate every point of the grid (:class:`GainGrid`: the product of the listed ``kp``, ``ki``,
   ``kd`` values; zero is allowed and means that term off);
2. beyond the grid's edges (``edge_steps``): while the best gain of one term sits on its grid's largest
   value, or on its smallest when that is not zero, step it outward by the grid's ratio at that edge
   (:data:`EDGE_RATIO` next to a zero), the other gains held, as long as the cost falls: at most
   ``edge_steps`` improving steps per edge, and a step that failed is tried again once the other
   gains have moved; the terms in turn until none moves. The search thus ends at a point whose
   outward neighbour on every edge it sits on was evaluated and is worse, unless the budget ran out
   (``at_edge`` then names the terms whose outward neighbour at the final gains was not evaluated);
3. from the best point so far, Nelder-Mead on the logarithms of its non-zero gains (the zero gains
   stay off), ``refine_evaluations`` cost evaluations at most (0: none);
4. the best gains seen anywhere, with every evaluation, are returned.

A cost that is not finite (an unstable loop, a failed run) counts as +inf.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import product

import numpy as np

#: The outward step (a factor) at a grid edge whose neighbour is zero (e.g. ``kd=(0, 10)``): the grids' spacing.
EDGE_RATIO = 3.0
TERMS = ("kp", "ki", "kd")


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
    edge_steps: int = 0
    edge_terms: tuple[str, ...] = ()

    def at_edge(self) -> list[str]:
        """The terms whose best gain sits on or beyond an edge of the grid with its outward neighbour (one step
        of the grid's ratio, the other gains at their best) never evaluated: where a wider search could still
        find better gains."""
        return list(self.edge_terms)

    def to_dict(self) -> dict:
        return {"kp": self.gains[0], "ki": self.gains[1], "kd": self.gains[2], "cost": self.cost,
                "evaluations": len(self.evaluations), "grid": self.grid, "edge_steps": self.edge_steps,
                "at_edge": self.at_edge()}


def _outward_steps(values: tuple[float, ...]) -> tuple[float | None, float | None]:
    """The factors one step beyond ``values``' largest and smallest (None: no step there: one value, or zero)."""
    ordered = sorted(set(values))
    if len(ordered) < 2:
        return None, None
    up = ordered[-1] / ordered[-2] if ordered[-2] > 0 else EDGE_RATIO
    down = ordered[1] / ordered[0] if ordered[0] > 0 else None
    return up, down


def search_gains(cost: Callable[[tuple[float, float, float]], float], grid: GainGrid,
                 refine_evaluations: int = 0, progress: Callable[[str], None] | None = None,
                 edge_steps: int = 0) -> TuningResult:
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
    edge_steps : int
        At most this many steps beyond each edge of the grid (0 to 100; 0: none).
    """
    if not (isinstance(refine_evaluations, int) and 0 <= refine_evaluations <= 10000):
        raise ValueError(f"refine_evaluations must be an integer in [0, 10000], got {refine_evaluations!r}")
    if not (isinstance(edge_steps, int) and 0 <= edge_steps <= 100):
        raise ValueError(f"edge_steps must be an integer in [0, 100], got {edge_steps!r}")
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
    if edge_steps and np.isfinite(best[1]):
        best = _beyond_edges(judged, evaluations, grid, best, edge_steps)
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
    unexplored = tuple(TERMS[i] for i in range(3) if (step := _outward_neighbour(grid, gains, i)) is not None
                       and not _evaluated(step[1], evaluations))
    return TuningResult(gains, value, evaluations, grid.describe(), edge_steps, unexplored)


def _outward_neighbour(grid: GainGrid, gains: tuple[float, float, float], i: int):
    """``(side, gains one step outward in term i)`` when term ``i`` of ``gains`` sits on or beyond the grid's
    largest value ("up") or its smallest non-zero one ("down"); else None."""
    values = getattr(grid, TERMS[i])
    up, down = _outward_steps(values)
    if up is not None and gains[i] >= max(values):
        side, factor = "up", up
    elif down is not None and gains[i] <= min(values):
        side, factor = "down", 1.0 / down
    else:
        return None
    return side, tuple(float(g * factor) if j == i else g for j, g in enumerate(gains))


def _evaluated(gains: tuple[float, float, float], evaluations) -> bool:
    return any(np.allclose(gains, g, rtol=1e-9, atol=0.0) for g, _ in evaluations)


def _beyond_edges(judged: Callable[[tuple[float, float, float]], float],
                  evaluations: list[tuple[tuple[float, float, float], float]], grid: GainGrid,
                  best: tuple[tuple[float, float, float], float], edge_steps: int):
    """Step 2 of the module docstring: the best (gains, cost) after stepping past the grid's edges. Only improving
    steps count against ``edge_steps``; a point evaluated before is not evaluated again, so a failed step is
    retried only from a new point, and the loop ends (the points change only by improving steps)."""
    taken = {(i, side): 0 for i in range(3) for side in ("up", "down")}
    moved = True
    while moved:
        moved = False
        for i in range(3):
            step = _outward_neighbour(grid, best[0], i)
            if step is None or _evaluated(step[1], evaluations) or taken[(i, step[0])] >= edge_steps:
                continue
            value = judged(step[1])
            if value < best[1]:
                taken[(i, step[0])] += 1
                best, moved = (step[1], value), True
    return best
