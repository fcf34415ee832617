"""Automated calibration of a resistance-to-displacement mapping (2.2.1.1, 2.2.2.2).

From a calibration run (power cycled as a triangle wave, resistance and displacement logged):

1. drop the first cycle (it starts from the pretreatment state, not from the cycle's own);
2. power limits from the resistance extremes: the lower limit is the power at the highest
   resistance (below it the wire only cools or heats as martensite, the "hook"), the upper limit
   the power at the lowest resistance (beyond it only the austenite heats), or a fixed ceiling
   (2.2.2.1's 0.32 W). Our reading of "the range that induces transformation" (Fig. 113) takes
   the highest resistance on the cooling branches (power falling: where the reverse
   transformation ends) and the lowest on the heating branches (where the forward one ends), so
   the window holds both transformations despite the hysteresis; ``lower_from="all"`` takes the
   highest resistance anywhere, as 2.2.2.2's step 3 words it;
3. fit ``delta = k R + delta_0`` by least squares, on the samples within the power limits
   (2.2.1.1, which excludes the hooks) or on all kept samples (2.2.2.2's step 4).
"""

from __future__ import annotations

import numpy as np

from sma_opt.sensing.mapping import LinearMapping, MappingError


def calibrate_linear(time_s, power_W, resistance_ohm, displacement_m, period_s: float, *,
                     drop_cycles: int = 1, power_ceiling_W: float | None = None,
                     fit_within_limits: bool = True, lower_from: str = "cooling",
                     source: str = "calibration") -> LinearMapping:
    """A :class:`LinearMapping` from a calibration run (SI arrays of equal length).

    Parameters
    ----------
    period_s : float
        Period of the power cycles (s); the first ``drop_cycles`` periods are dropped.
    power_ceiling_W : float, optional
        Fixed upper power limit (W); default: the power at the lowest resistance.
    fit_within_limits : bool
        Fit only the samples whose power lies within the limits (2.2.1.1) or every kept sample
        (2.2.2.2).
    lower_from : str
        ``"cooling"`` (default) or ``"all"``: where to look for the highest resistance.
    """
    if lower_from not in ("cooling", "all"):
        raise MappingError(f"calibration: lower_from must be 'cooling' or 'all', got '{lower_from}'")
    arrays = [np.asarray(a, dtype=float) for a in (time_s, power_W, resistance_ohm, displacement_m)]
    names = ("time_s", "power_W", "resistance_ohm", "displacement_m")
    n = arrays[0].size
    for name, a in zip(names, arrays):
        if a.shape != (n,):
            raise MappingError(f"calibration: {name} must be a 1-D array of {n} samples, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise MappingError(f"calibration: {name} has non-finite values (first at sample {int(np.argmin(np.isfinite(a)))})")
    time, power, resistance, displacement = arrays
    if not period_s > 0:
        raise MappingError(f"calibration: period_s must be positive, got {period_s}")
    keep = time >= time[0] + drop_cycles * period_s
    if np.count_nonzero(keep) < 10:
        raise MappingError(f"calibration: fewer than 10 samples after dropping {drop_cycles} cycle(s) of {period_s} s")
    rising = np.gradient(power, time) > 0
    power, resistance, displacement, rising = power[keep], resistance[keep], displacement[keep], rising[keep]
    falling = ~rising
    if np.count_nonzero(rising) < 2 or np.count_nonzero(falling) < 2:
        raise MappingError("calibration: the kept samples need heating and cooling branches (power rising and falling)")
    lower_pool = falling if lower_from == "cooling" else np.ones(power.size, bool)
    power_min = float(power[lower_pool][np.argmax(resistance[lower_pool])])
    if power_ceiling_W is not None:
        power_max = float(power_ceiling_W)
    else:
        power_max = float(power[rising][np.argmin(resistance[rising])])
    if not power_max > power_min:
        raise MappingError(f"calibration: the upper power limit ({power_max:g} W) is not above the lower one "
                           f"({power_min:g} W); the run did not transform the wire")
    used = (power >= power_min) & (power <= power_max) if fit_within_limits else np.ones(power.size, bool)
    if np.count_nonzero(used) < 10 or np.ptp(resistance[used]) == 0:
        raise MappingError("calibration: too few samples with distinct resistances inside the power limits")
    slope, offset = np.polyfit(resistance[used], displacement[used], 1)
    return LinearMapping(float(slope), float(offset), power_min, power_max, float(displacement[used].min()),
                         float(displacement[used].max()), source)
