"""The observer's self-calibration on a rig: the mapping's power cycling, a hot hold, then a fit (no laser).

The dissertation's calibration cycling (2.2.1.1, 2.2.2.2) does not take the single SMA-spring to full
austenite (the nominal model's austenite fraction peaks at 0.80 at its 0.43 W: the spring's load rises
as the wire contracts), and without a pure austenite level the austenite resistivity cannot be told
from the transformation's progress by resistance alone. So after the cycling each wire is held for
:data:`HOLD_S` at the power that keeps the nominal wire at :data:`HOLD_TEMPERATURE_K` (fully
austenite with a margin for the spread of a real wire's transformation, and below the NMPC's
423 K ceiling for a wire with 20 % less convection than nominal), the others off, then rested;
:func:`sma_opt.sensing.adaptive.calibrate_observer` fits the recording of both, and
:func:`~sma_opt.sensing.adaptive.calibrated_observer` replays it through the observer on the
calibrated constants, which ends at the rig's state.
"""

from __future__ import annotations

import numpy as np

from mpc.plant import Plant
from sma_opt.model.wire import WireModel
from sma_opt.parameters import ParameterSet
from sma_opt.sensing.adaptive import CalibrationRecorder, ObserverCalibration, calibrate_observer, calibrated_observer

#: Steady temperatures (K) of the nominal wire during the hot hold: the first fully transforms it, the second (on
#: the cooling branch, above the reverse transformation) gives the austenite resistance a second level, so its
#: slope in power is known too.
HOLD_TEMPERATURES_K = (420.0, 380.0)
#: Duration (s) of each wire's hot hold (about 20 thermal time constants of the 50 um wires) and the rest after it.
HOLD_S = 2.0
REST_S = 4.0


def hot_hold(plant: Plant, recorder, params: ParameterSet, temperatures_K: tuple[float, ...] = HOLD_TEMPERATURES_K,
             hold_s: float = HOLD_S, rest_s: float = REST_S) -> None:
    """Hold each wire in turn at the powers that keep a wire of ``params`` at each of ``temperatures_K`` for
    ``hold_s``, the others off; rest ``rest_s`` after each wire. ``recorder.update(readings, powers)`` sees every
    sample, as in the calibrations of :mod:`mpc.scenarios`."""
    if not temperatures_K or not all(300.0 <= t <= 600.0 for t in temperatures_K):
        raise ValueError(f"hot_hold temperatures_K must lie in [300, 600] K, got {temperatures_K}")
    if not (0.1 <= hold_s <= 60.0 and 0.0 <= rest_s <= 60.0):
        raise ValueError(f"hot_hold needs hold_s in [0.1, 60] s and rest_s in [0, 60] s, got {hold_s}, {rest_s}")
    powers = [WireModel(params).steady_power(t) for t in temperatures_K]
    n = plant.system.n_wires
    hold, total = int(round(hold_s * plant.rate_hz)), int(round((len(powers) * hold_s + rest_s) * plant.rate_hz))
    applied = np.zeros(n)
    for wire in range(n):
        for k in range(total):
            recorder.update(plant.measure(), applied)
            applied = np.zeros(n)
            if k < hold * len(powers):
                applied[wire] = powers[k // hold]
            plant.step(applied)


def calibrate_rig(system: str, plant: Plant, params: ParameterSet, metadata: dict, cycles: int = 2, forward=None,
                  estimated: tuple[str, ...] = (), **options):
    """The mapping's calibration cycling (:func:`mpc.calibration.calibrate_wire`, ``cycles`` of them) recorded from the lock, with
    ``forward`` (an observer, optional) running along, then :func:`self_calibrate`.

    Returns ``(mapping, calibration, observer)``: the wire's linear mapping, the :class:`ObserverCalibration` and the
    calibrated observer at the rig's state.
    """
    from mpc.calibration import calibrate_wire

    recorder = CalibrationRecorder(plant.rate_hz, forward=forward)
    mapping = calibrate_wire(system, plant, recorder, cycles)
    calibration, observer = self_calibrate(system, plant, recorder, params, metadata, estimated, **options)
    return mapping, calibration, observer


def self_calibrate(system: str, plant: Plant, recorder: CalibrationRecorder, params: ParameterSet, metadata: dict,
                   estimated: tuple[str, ...] = (), **options) -> tuple[ObserverCalibration, object]:
    """After a calibration cycling recorded by ``recorder`` (from the lock on): the hot hold, the fit, and the
    calibrated observer at the rig's state. ``options`` go to :func:`calibrate_observer`."""
    hot_hold(plant, recorder, params)
    calibration = calibrate_observer(params, system, metadata, *recorder.arrays(), **options)
    return calibration, calibrated_observer(calibration, system, metadata, recorder, estimated)
