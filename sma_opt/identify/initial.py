"""Start values from the data themselves, for fits whose cost is rough far from the optimum.

Constant-stress thermal cycles: on each log, the temperatures where the strain crosses the middle
of its range on heating (``T_h``) and on cooling (``T_c``) are the model's transformation
temperatures at that stress: ``sigma = sigma_M(T_h) = sigma_AL - Delta_sigma + s (T_h - T_L)`` and
``sigma = sigma_A(T_c) = sigma_AL + s (T_c - T_L)`` (eqs. 2.5-2.6). With two or more stress levels
this is a linear least-squares problem for ``(sigma_AL, s, Delta_sigma)``; the strain range, less
the elastic difference, gives ``eps_T``. Thermal activation shifts the fronts by a few MPa, so
these are start values, not results.
"""

from __future__ import annotations

import numpy as np

from sma_opt.errors import SmaOptError
from sma_opt.identify.logs import LoggedTest
from sma_opt.parameters import ParameterSet


class EstimateError(SmaOptError, ValueError):
    pass


def _crossing(temperature: np.ndarray, strain: np.ndarray, level: float) -> float:
    """Temperature where ``strain`` first crosses ``level`` (linear interpolation)."""
    above = strain - level
    index = np.nonzero(np.sign(above[:-1]) != np.sign(above[1:]))[0]
    if index.size == 0:
        raise EstimateError("the strain never crosses the middle of its range on this branch")
    i = index[0]
    w = above[i] / (above[i] - above[i + 1])
    return float(temperature[i] + w * (temperature[i + 1] - temperature[i]))


def transformation_temperatures(log: LoggedTest) -> tuple[float, float]:
    """``(T_h, T_c)``: mid-stroke temperatures on heating and on cooling, K."""
    temperature, strain = log["temperature_K"], log["strain"]
    turn = int(np.argmax(temperature))
    middle = 0.5 * (strain.max() + strain.min())
    return _crossing(temperature[: turn + 1], strain[: turn + 1], middle), _crossing(temperature[turn:], strain[turn:], middle)


def estimate_constant_stress(logs: list[LoggedTest], start: ParameterSet) -> ParameterSet:
    """Start values of ``transformation_stress_low``, ``stress_temperature_slope``, ``hysteresis_width`` and
    ``transformation_strain`` from constant-stress logs at two or more stresses (T_L stays as in ``start``)."""
    stresses = [float(log.metadata["stress_Pa"]) for log in logs]
    if len(set(stresses)) < 2:
        raise EstimateError("estimating the transformation-stress line needs logs at two or more stresses")
    t_low = start["low_temperature"]
    rows, rhs = [], []
    for log, sigma in zip(logs, stresses):
        t_h, t_c = transformation_temperatures(log)
        rows.append([1.0, t_c - t_low, 0.0])  # sigma = sigma_AL + s (T_c - T_L)
        rhs.append(sigma)
        rows.append([1.0, t_h - t_low, -1.0])  # sigma = sigma_AL - Delta_sigma + s (T_h - T_L)
        rhs.append(sigma)
    (sigma_low, slope, width), *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    if not (slope > 0 and width > 0):
        raise EstimateError(f"the data give a non-physical line (slope {slope:g} Pa/K, width {width:g} Pa)")
    amplitudes = [np.ptp(log["strain"]) for log in logs]
    e_a, e_m = start["modulus_austenite"], start["modulus_martensite"]
    strains = [a - s * (1 / e_m - 1 / e_a) for a, s in zip(amplitudes, stresses)]
    return start.with_values(source="estimated from the logs' transformation temperatures",
                             transformation_stress_low=float(sigma_low), stress_temperature_slope=float(slope),
                             hysteresis_width=float(width), transformation_strain=float(np.median(strains)))
