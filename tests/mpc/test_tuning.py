"""The PI/PID gain search finds the known optimum of a toy plant."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.controllers import PIController
from mpc.harness import run_closed_loop
from mpc.scenarios import steps
from mpc.tuning import GainGrid, search_gains
from tests.mpc.toy import IntegratorPlant


def _cost(gains) -> float:
    plant = IntegratorPlant()
    pi = PIController(gains[0], gains[1], 0.0, 10.0, plant.rate_hz, feedforward_W=plant.u0)
    result = run_closed_loop(plant, lambda r, u: (r[0] - plant.r0) * plant.slope, pi,
                             steps([-0.1e-3, 0.1e-3], 0.1, 0.0), 1.0, (0.0, 10.0))
    return result.metrics()["true_tracking_rms_mm"]


def test_search_finds_the_deadbeat_gain_of_an_integrator():
    """Optimum kp = 1/b = 1e4 W/m, ki = 0: not on the grid, found by the refinement to 2 %."""
    grid = GainGrid(kp=(2e3, 5e3, 3e4, 8e4), ki=(0.0, 1e4))
    result = search_gains(_cost, grid, refine_evaluations=40)
    assert len(result.evaluations) > len(grid.points())
    assert result.gains[1] == 0.0 and result.gains[2] == 0.0
    assert result.gains[0] == pytest.approx(1e4, rel=0.02)
    assert result.cost == pytest.approx(_cost((1e4, 0.0, 0.0)), rel=0.01)
    grid_best = min(result.evaluations[: len(grid.points())], key=lambda e: e[1])
    assert result.cost < 0.9 * grid_best[1]  # the refinement did the work
    no_refine = search_gains(_cost, grid)
    assert no_refine.gains == grid_best[0] and len(no_refine.evaluations) == 8


def test_grid_settings_are_checked():
    with pytest.raises(ValueError, match=r"GainGrid.ki must be a non-empty tuple of gains in \[0, 1e12\]"):
        GainGrid(kp=(1.0,), ki=(-1.0,))
    with pytest.raises(ValueError, match=r"refine_evaluations must be an integer in \[0, 10000\]"):
        search_gains(lambda g: 0.0, GainGrid(kp=(1.0,)), refine_evaluations=-1)
    result = search_gains(lambda g: np.nan if g[0] > 1 else g[0], GainGrid(kp=(0.5, 2.0)))
    assert result.gains[0] == 0.5 and result.evaluations[1][1] == np.inf


def _bowl(optimum):
    """A smooth cost of the gains' logarithms with its minimum at ``optimum`` (kp, ki, kd), zeros held at zero."""
    def cost(gains):
        return float(sum((np.log(g) - np.log(o)) ** 2 for g, o in zip(gains, optimum) if o > 0 and g > 0)
                     + sum(1.0 for g, o in zip(gains, optimum) if (g > 0) != (o > 0)))
    return cost


def test_edge_steps_follow_an_optimum_beyond_the_grid():
    """kp's optimum 9x above the grid's top (two steps of its ratio 3), ki's 9x below its bottom: found exactly."""
    grid = GainGrid(kp=(1e3, 3e3, 9e3), ki=(1e4, 3e4, 1e5), kd=(0.0, 10.0))
    cost = _bowl((8.1e4, 1e4 / 9, 0.0))
    plain = search_gains(cost, grid)
    assert plain.gains == (9e3, 1e4, 0.0) and set(plain.at_edge()) == {"kp", "ki"}
    result = search_gains(cost, grid, edge_steps=3)
    assert result.gains[0] == pytest.approx(8.1e4, rel=1e-9)
    assert result.gains[1] == pytest.approx(1e4 / 9, rel=1e-9)
    assert result.gains[2] == 0.0
    assert result.at_edge() == [] and result.to_dict()["at_edge"] == []
    # two improving steps and one failed per edge it left: 6 beyond the 18 of the grid, none repeated
    assert len(result.evaluations) == 18 + 6
    assert len({g for g, _ in result.evaluations}) == len(result.evaluations)


def test_edge_steps_stop_at_their_budget_and_say_so():
    grid = GainGrid(kp=(1e3, 3e3))
    result = search_gains(_bowl((1e6, 0.0, 0.0)), grid, edge_steps=2)
    assert result.gains[0] == pytest.approx(3e3 * 9, rel=1e-9)
    assert result.at_edge() == ["kp"]
    with pytest.raises(ValueError, match=r"edge_steps must be an integer in \[0, 100\]"):
        search_gains(lambda g: 0.0, grid, edge_steps=101)


def test_kd_steps_up_from_a_zero_neighbour_by_the_edge_ratio():
    grid = GainGrid(kp=(1.0,), kd=(0.0, 10.0))
    result = search_gains(_bowl((1.0, 0.0, 25.0)), grid, edge_steps=2)
    assert result.gains == (1.0, 0.0, pytest.approx(30.0))


def test_interacting_terms_end_with_every_outward_neighbour_worse_or_flagged():
    """kp's optimum moves as ki steps down (the terms interact): a kp step that failed before ki moved is tried
    again, and a term the budget stops is named by at_edge."""
    from mpc.tuning import _outward_neighbour

    def cost(g):
        return (np.log10(g[0]) - (7 - np.log10(g[1]))) ** 2 + 0.5 * (np.log10(g[1]) - 2) ** 2

    grid = GainGrid(kp=(1e3, 3e3, 1e4), ki=(1e3, 3e3, 1e4))
    for budget in (1, 2, 6):
        result = search_gains(cost, grid, edge_steps=budget)
        seen = dict(result.evaluations)
        for i, name in enumerate(("kp", "ki")):
            step = _outward_neighbour(grid, result.gains, i)
            if step is None:
                continue
            if name in result.at_edge():
                assert not any(np.allclose(step[1], g) for g in seen), (budget, name)
            else:
                assert min(v for g, v in seen.items() if np.allclose(step[1], g)) >= result.cost, (budget, name)
        if budget == 1:  # kp's step after ki moved would improve: not tried within the budget, so flagged
            assert result.at_edge() == ["kp", "ki"]
    # with a larger budget: a point whose outward neighbours are all worse (a coordinate search stops there, off the
    # diagonal valley's optimum (1e5, 100); the Nelder-Mead refinement is what moves along it)
    assert result.at_edge() == [] and result.gains[:2] == pytest.approx((1e5 / 3, 1e3 / 3))
