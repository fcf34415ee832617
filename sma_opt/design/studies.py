"""The joint parameter studies (1.2.3.1, Fig. 15-18) and the bat Pareto front, serially or as a campaign.

One definition of each study point, used by ``problems/design_studies.py`` (serially, or with
``--workers`` / ``--scheduler`` as a campaign) and by the campaign task types ``joint_sweep`` and
``design`` (:mod:`sma_opt.campaign.tasks`): a sweep row is :func:`bend` of the base geometry with one
value changed; a point of the front is :func:`front_row` of one bat solve (or of its infeasibility)
at one SMA stress limit. :func:`study_campaign` is the campaign of the whole study and
:func:`study_from_results` turns its results back into the serial run's rows, exactly.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: The joint geometry of a sweep point: mm (a, r_B, b, r_H, c, L0A) and strain (eps_pre, eps).
GEOMETRY_FIELDS = ("a", "r_B", "b", "r_H", "c", "L0A", "eps_pre", "eps")
#: The study's base geometry (L0A = 50 mm, eps_pre = 4 % as in 1.2.3.1; the text gives no other base values).
BASE = {"a": 0.0, "r_B": 0.0, "b": 0.0, "r_H": 1.0, "c": 7.5, "L0A": 50.0, "eps_pre": 0.04, "eps": 0.02}
#: Swept parameter -> its values (Fig. 15-18).
SWEEPS = {"eps": np.linspace(0.02, 0.04, 21), "b": np.linspace(0.0, 5.0, 21), "c": np.linspace(0.5, 10.0, 20),
          "r_H": np.linspace(0.0, 1.0, 21)}
#: The Pareto front: SMA stress limits (Pa), Ipopt multi-starts and their seed.
FRONT_LIMITS_PA = np.linspace(50e6, 400e6, 15)
FRONT_STARTS, FRONT_SEED = 6, 11
#: Columns of a front row.
FRONT_COLUMNS = ("sma_stress_limit_MPa", "theta_deg", "R_mm", "a_mm", "c_mm")


def bend(values: dict[str, float]) -> tuple[float, float]:
    """Bending (deg) and radius (mm) of a geometry (:data:`GEOMETRY_FIELDS`); NaN where the strain cannot be
    reached within 180 degrees."""
    from sma_opt.kinematics.joint import JointGeometry, bending_angle

    geometry = JointGeometry.from_mm(values["a"], values["r_B"], values["b"], values["r_H"], values["c"], values["L0A"],
                                     values["eps_pre"])
    try:
        theta = bending_angle(values["eps"], geometry)
    except ValueError:
        return float("nan"), float("nan")
    return math.degrees(theta), (values["c"] / theta if theta > 0 else math.inf)


def sweep_rows(base: dict[str, float], parameter: str, values) -> list[tuple[float, float, float]]:
    """``(value, bending deg, radius mm)`` for each value of ``parameter`` in the ``base`` geometry."""
    return [(float(v), *bend({**base, parameter: float(v)})) for v in values]


def solve_front_point(limit_pa: float, starts: int = FRONT_STARTS, seed: int = FRONT_SEED) -> dict[str, Any]:
    """One bat solve at SMA stress limit ``limit_pa``: the result's dict, or ``{"feasible": False, "reason"}``."""
    from sma_opt.design.bat import BatDesignProblem, DesignError, solve_bat

    try:
        return {**solve_bat(BatDesignProblem(sma_stress_limit=float(limit_pa)), starts, seed).to_dict(), "feasible": True}
    except DesignError as exc:
        return {"feasible": False, "reason": str(exc)}


def front_row(limit_pa: float, result: dict[str, Any]) -> tuple[float, float, float, float, float]:
    """A front row (:data:`FRONT_COLUMNS`) from a bat result's dict; NaN but the limit when it is infeasible."""
    if not result.get("feasible", True):
        return (limit_pa / 1e6, math.nan, math.nan, math.nan, math.nan)
    return (limit_pa / 1e6, result["theta_deg"], result["R_mm"], result["variables"]["a"], result["variables"]["c"])


def study_campaign(sweeps: dict[str, Any] | None = None, limits=None, starts: int = FRONT_STARTS,
                   seed: int = FRONT_SEED, base: dict[str, float] | None = None) -> dict[str, Any]:
    """The study as a campaign file (a dict): one ``joint_sweep`` task per swept parameter, one ``design`` task
    (infeasible points recorded, not failed) per stress limit."""
    sweeps = SWEEPS if sweeps is None else sweeps
    limits = FRONT_LIMITS_PA if limits is None else limits
    base = dict(BASE if base is None else base)
    tasks = [{"type": "joint_sweep", "base": base, "parameter": name, "values": [float(v) for v in values]}
             for name, values in sweeps.items()]
    tasks += [{"type": "design", "problem": "bat", "settings": {"sma_stress_limit": float(limit)}, "starts": starts,
               "seed": seed, "infeasible": "record"} for limit in limits]
    return {"name": "design-studies", "description": "joint parameter studies (Fig. 15-18) and the bat Pareto front",
            "tasks": tasks}


def study_from_results(campaign: Any, results: dict[str, dict[str, Any]]) -> tuple[dict[str, list], list[tuple]]:
    """The serial run's rows from a finished study campaign: ``({parameter: sweep rows}, front rows)``.

    ``campaign``: the :class:`~sma_opt.campaign.spec.Campaign` of :func:`study_campaign`; ``results``: key ->
    record (:attr:`~sma_opt.campaign.run.CampaignReport.results`). Rows come back as the tuples the serial
    functions give (JSON keeps every float exactly).
    """
    sweeps, front = {}, []
    for task in campaign.tasks:
        if task.key not in results:
            raise KeyError(f"the study campaign has no result for {task.label} ({task.key})")
        result = results[task.key]["result"]
        if task.type == "joint_sweep":
            sweeps[task.parameter] = [tuple(row) for row in result["rows"]]
        else:
            front.append(front_row(task.settings["sma_stress_limit"], result))
    return sweeps, front
