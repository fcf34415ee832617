"""Start values from the data themselves, for fits whose cost is rough far from the optimum.

Constant-stress thermal cycles: on each log, the temperatures where the strain crosses the middle
of its range on heating (``T_h``) and on cooling (``T_c``) are the model's transformation
temperatures at that stress: ``sigma = sigma_M(T_h) = sigma_AL - Delta_sigma + s (T_h - T_L)`` and
``sigma = sigma_A(T_c) = sigma_AL + s (T_c - T_L)`` (eqs. 2.5-2.6). With two or more stress levels
this is a linear least-squares problem for ``(sigma_AL, s, Delta_sigma)``; the strain range, less
the elastic difference, gives ``eps_T``. Thermal activation shifts the fronts by a few MPa, so
these are start values, not results.

Start values are physical: :func:`estimate_constant_stress` never returns a constant outside its
allowed range (the schema's range, and ``sigma_AL > 0``, slope > 0, width > 0, see there), and
:func:`estimated_start` puts the estimate inside the fit's bounds, clipping with a warning that
names the constant where a user's bound excludes it.
"""

from __future__ import annotations

import warnings

import numpy as np

from sma_opt.errors import SmaOptError
from sma_opt.identify.logs import LoggedTest
from sma_opt.parameters import SPECS, ParameterSet

#: The constants :func:`estimate_constant_stress` estimates (and ``low_temperature``, which it may move).
ESTIMATED = ("transformation_stress_low", "stress_temperature_slope", "hysteresis_width", "transformation_strain")
#: Where the estimate puts a start value that a user's bound excludes: this fraction of the bound
#: interval inside the bound (a start exactly on a bound leaves an interior-point solver no room).
CLIP_MARGIN = 1e-3


class EstimateError(SmaOptError, ValueError):
    """The logs do not give a physical estimate (the message names the constant and its range)."""


class EstimateWarning(UserWarning):
    """An estimated start value was moved into the fit's bounds."""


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


def estimate_constant_stress(logs: list[LoggedTest], start: ParameterSet,
                             low_temperature: str | float = "data") -> ParameterSet:
    """Start values of the transformation-stress line, its slope, the hysteresis width and eps_T.

    Parameters
    ----------
    logs : list of LoggedTest
        Constant-stress thermal cycles (``temperature_K``, ``strain``; ``stress_Pa`` in the
        metadata) at two or more stresses.
    start : ParameterSet
        The other constants (moduli for eps_T; ``low_temperature`` when it is kept).
    low_temperature : "data", "keep" or float
        The reference temperature ``T_L`` (K) of ``sigma_AL = sigma_A(T_L)``. The model depends on
        ``sigma_AL`` and ``T_L`` only through the line ``sigma_A(T) = sigma_AL + s (T - T_L)``, so
        ``T_L`` is a choice of parametrisation, not physics. ``"data"`` (default) puts it at the
        lowest cooling mid-stroke temperature of the logs, rounded to 0.1 K, where by construction
        ``sigma_A(T_L)`` is about the lowest test stress: positive, inside the data, and the
        intercept is the least correlated with the slope (a centred line). ``"keep"`` keeps
        ``start``'s ``T_L``; a float sets it.

    Returns
    -------
    ParameterSet
        ``start`` with the four constants and ``low_temperature`` set.

    Raises
    ------
    EstimateError
        Fewer than two stress levels; a slope or width that is not positive; or an estimate
        outside its allowed range. The allowed range is the schema's (``SPECS``) and, for
        ``sigma_AL``, above zero: ``sigma_A(T_L) <= 0`` means ``T_L`` lies below the temperature
        where the austenite well vanishes, where the model runs on its continuation
        (docs/model.md), and a non-positive start leaves the fit no relative scale for its default
        bounds (start/4 to 4 start). With Flexinol HT and the shipped T_L = 311 K the line
        gives sigma_AL = -145 MPa; ``"keep"`` then raises, ``"data"`` moves T_L to 335.8 K
        (sigma_AL = 44 MPa, the same line).
    """
    stresses = [float(log.metadata["stress_Pa"]) for log in logs]
    if len(set(stresses)) < 2:
        raise EstimateError("estimating the transformation-stress line needs logs at two or more stresses")
    rows, rhs, cooling = [], [], []
    for log, sigma in zip(logs, stresses):
        t_h, t_c = transformation_temperatures(log)
        cooling.append(t_c)
        rows.append([1.0, t_c, 0.0])  # sigma = sigma_A(0 K) + s T_c
        rhs.append(sigma)
        rows.append([1.0, t_h, -1.0])  # sigma = sigma_A(0 K) - Delta_sigma + s T_h
        rhs.append(sigma)
    (intercept, slope, width), *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    if not (slope > 0 and width > 0):
        raise EstimateError(f"the data give a non-physical line (slope {slope:g} Pa/K, width {width:g} Pa; both must be "
                            "positive)")
    if low_temperature == "data":
        t_low = round(min(cooling), 1)
    elif low_temperature == "keep":
        t_low = start["low_temperature"]
    elif isinstance(low_temperature, (int, float)):
        t_low = float(low_temperature)
    else:
        raise EstimateError(f"low_temperature must be 'data', 'keep' or a temperature in K, got {low_temperature!r}")
    sigma_low = intercept + slope * t_low
    if not sigma_low > 0:
        zero = -intercept / slope
        raise EstimateError(f"the estimated transformation_stress_low (sigma_A at T_L = {t_low:g} K) is {sigma_low:.4g} Pa, "
                            f"outside its allowed range (0, {SPECS['transformation_stress_low'].maximum:g}] Pa: the line "
                            f"crosses zero at {zero:.1f} K; choose low_temperature above that, or 'data'")
    amplitudes = [np.ptp(log["strain"]) for log in logs]
    e_a, e_m = start["modulus_austenite"], start["modulus_martensite"]
    strains = [a - s * (1 / e_m - 1 / e_a) for a, s in zip(amplitudes, stresses)]
    values = {"low_temperature": float(t_low), "transformation_stress_low": float(sigma_low),
              "stress_temperature_slope": float(slope), "hysteresis_width": float(width),
              "transformation_strain": float(np.median(strains))}
    for name, value in values.items():
        spec = SPECS[name]
        if not spec.minimum <= value <= spec.maximum:
            raise EstimateError(f"the estimated {name} = {value:.4g} {spec.unit} is outside its allowed range "
                                f"[{spec.minimum:g}, {spec.maximum:g}] {spec.unit}")
    return start.with_values(source="estimated from the logs' transformation temperatures", **values)


def estimated_start(logs: list[LoggedTest], start: ParameterSet, names: list[str],
                    bounds: dict[str, tuple[float, float]] | None = None) -> tuple[ParameterSet, list[str]]:
    """``start`` with the estimated values of the constants being fitted, inside the fit's bounds.

    Parameters
    ----------
    logs, start : as for :func:`estimate_constant_stress` (``T_L`` chosen from the data).
    names : list of str
        The constants to fit; only estimated ones among them change (``low_temperature`` moves
        with ``transformation_stress_low``, keeping the line).
    bounds : dict, optional
        The fit's bounds (SI) by name. An estimate outside its bound is clipped to
        :data:`CLIP_MARGIN` of the interval inside it, with an :class:`EstimateWarning` naming the
        constant.

    Returns
    -------
    (ParameterSet, list of str)
        The start and the notes to report (T_L moved, values clipped).
    """
    estimate = estimate_constant_stress(logs, start)
    chosen = {n: estimate[n] for n in names if n in ESTIMATED}
    notes = []
    if "transformation_stress_low" in chosen and "low_temperature" not in names:
        chosen["low_temperature"] = estimate["low_temperature"]
        if estimate["low_temperature"] != start["low_temperature"]:
            line = estimate["transformation_stress_low"] + estimate["stress_temperature_slope"] * (
                start["low_temperature"] - estimate["low_temperature"])
            notes.append(f"estimate: T_L (low_temperature) moved from {start['low_temperature']:g} K to "
                         f"{estimate['low_temperature']:g} K, where sigma_A = {estimate['transformation_stress_low'] / 1e6:.4g} MPa "
                         f"(the same line as sigma_AL = {line / 1e6:.4g} MPa at {start['low_temperature']:g} K)")
    for name, value in list(chosen.items()):
        if name not in (bounds or {}):
            continue
        lo, hi = bounds[name]
        if lo <= value <= hi:
            continue
        margin = CLIP_MARGIN * (hi - lo)
        clipped = min(max(value, lo + margin), hi - margin)
        message = (f"estimate: {name} = {value:.4g} {SPECS[name].unit} lies outside its bounds [{lo:g}, {hi:g}]; "
                   f"starting from {clipped:.4g} instead")
        warnings.warn(message, EstimateWarning, stacklevel=2)
        notes.append(message)
        chosen[name] = clipped
    if not chosen:
        return start, notes
    return start.with_values(source="estimated from the logs", **chosen), notes
