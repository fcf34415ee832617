"""Composable experiment steps (2.1.2.5, 2.1.3.4, 2.2.2.2, B.3.3).

A step is a small frozen dataclass that knows its duration and prints as a
readable line. ``step.segments(n_wires)`` lowers it to :class:`Segment` s: a
boundary-condition mode (see :mod:`sma_opt.systems.base`), a level profile for
that mode, a power profile per wire, and optionally a state change at the end.
Powers are in W per wire (use :func:`per_length` for the W/mm the field uses).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from sma_opt.errors import SmaOptError

#: Marks "the value the previous segment ended with".
CURRENT = None


class ProtocolValueError(SmaOptError, ValueError):
    """A protocol step's field with a wrong type or outside its allowed range (the message names the field)."""


#: Most cycles (or rounds) one step may have.
MAX_CYCLES = 100_000
#: Longest duration one step's field may give, s (30 days; a whole run is limited alike, see
#: :data:`sma_opt.simulate.MAX_DURATION_S`).
MAX_STEP_DURATION_S = 30 * 86400.0
#: Highest power per wire a step may give, W: a catch for unit slips (mW, W/mm) and nonsense.
#: Whether a wire survives a power is the simulation's check (its steady temperature).
MAX_POWER_W = 1000.0


def _number(name: str, value: object) -> float:
    """``value`` as a finite float; a string, a bool or a non-number is an error naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ProtocolValueError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    number = float(value)
    if not math.isfinite(number):
        raise ProtocolValueError(f"{name} must be finite, got {value!r}")
    return number


def _check_count(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 1 <= value <= MAX_CYCLES:
        raise ProtocolValueError(f"{name} must be a whole number in [1, {MAX_CYCLES}], got {value!r}")
    return int(value)


def per_length(watts_per_mm: float, wire_length_m: float) -> float:
    """Power in W for a power density in W/mm of wire."""
    return watts_per_mm * wire_length_m * 1e3


def _check_positive(name: str, value: float, allow_zero: bool = False, maximum: float = math.inf, unit: str = "") -> float:
    value = _number(name, value)
    ok = value >= 0 if allow_zero else value > 0
    if not (ok and value <= maximum):
        bound = ">= 0" if allow_zero else "> 0"
        limit = f" and <= {maximum:g}" if math.isfinite(maximum) else ""
        unit = f" {unit}" if unit else ""
        raise ProtocolValueError(f"{name} must be finite, {bound}{limit}{unit}, got {value:g}{unit}")
    return value


def _check_duration(name: str, value: float, allow_zero: bool = False) -> float:
    """A duration in s: finite, > 0 (or >= 0), at most :data:`MAX_STEP_DURATION_S`."""
    return _check_positive(name, value, allow_zero, MAX_STEP_DURATION_S, "s")


def _check_power(name: str, value: float) -> float:
    """A power per wire in W: finite, >= 0, at most :data:`MAX_POWER_W`."""
    return _check_positive(name, value, True, MAX_POWER_W, "W")


def _check_powers(name: str, value: float | Sequence[float]) -> float | tuple[float, ...]:
    """One power (W) for every wire, or one per wire; each checked by :func:`_check_power`."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (numbers.Real, Sequence, np.ndarray)):
        raise ProtocolValueError(f"{name} must be a power in W or a list of them (one per wire), got {value!r}")
    if isinstance(value, numbers.Real):
        return _check_power(name, value)
    if len(value) == 0:
        raise ProtocolValueError(f"{name} must give at least one power (W)")
    return tuple(_check_power(f"{name}[{i}]", v) for i, v in enumerate(value))


def _series(name: str, value: object) -> np.ndarray:
    """``value`` (a list of numbers) as a 1-D float array; anything else is an error naming ``name``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) \
            or any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in value):
        raise ProtocolValueError(f"{name} must be a list of numbers, got {value!r:.60}")
    return np.asarray(value, dtype=float)


def _store(step: object, **values: object) -> None:
    """Replace fields of a frozen step by their checked values (floats, not the strings or ints given)."""
    for name, value in values.items():
        object.__setattr__(step, name, value)


@dataclass(frozen=True)
class LevelProfile:
    """The prescribed stress (Pa) or mean strain over a segment.

    ``level(t) = start + (end - start) min(t / ramp_s, 1) + amplitude tri(frequency t)``,
    or linear interpolation of ``series = (times_s, values)``. ``start = None``
    means the value the previous segment ended with; ``end = None`` holds it.
    """

    start: float | None = CURRENT
    end: float | None = None
    ramp_s: float = 1.0
    amplitude: float = 0.0
    frequency_hz: float = 0.0
    series: tuple[tuple[float, ...], tuple[float, ...]] | None = None


@dataclass(frozen=True)
class PowerProfile:
    """Powers (W) of every wire over a segment.

    ``kind = "triangle"``: ``P_i(t) = constant_i + amplitude_i tri(f (t - delay))`` for
    ``t >= delay`` (``constant_i`` before). ``kind = "alternating"``: wire ``i`` gets the
    triangle during periods ``k`` with ``k mod n = i`` (one wire at a time, Fig. 90 right).
    ``kind = "series"``: linear interpolation of ``series = (times_s, powers[wire][sample])``.
    ``tri(x)`` rises from 0 at x = 0 to 1 at x = 1/2 and back to 0 at x = 1.
    """

    kind: str = "triangle"
    constant_W: tuple[float, ...] = ()
    amplitude_W: tuple[float, ...] = ()
    frequency_hz: float = 0.0
    delay_s: float = 0.0
    series: tuple[tuple[float, ...], tuple[tuple[float, ...], ...]] | None = None

    @classmethod
    def constant(cls, powers: Sequence[float]) -> PowerProfile:
        return cls("triangle", tuple(powers), tuple(0.0 for _ in powers))


@dataclass(frozen=True)
class Segment:
    """One stretch of a protocol with a single boundary-condition mode.

    ``mode = None`` continues the previous segment's mode.
    """

    duration_s: float
    mode: str | None
    level: LevelProfile
    power: PowerProfile
    label: str
    #: Applied to the state at the segment's end: ``end_transform(state, state_names) -> state``.
    end_transform: Callable[[np.ndarray, Sequence[str]], np.ndarray] | None = field(default=None, compare=False)


def twin_austenite(state: np.ndarray, state_names: Sequence[str]) -> np.ndarray:
    """Turn each wire's austenite into equal parts M+ and M- (twinned martensite).

    ``state_names`` are the system's (:meth:`~sma_opt.systems.WireSystem.state_names`): each
    ``x_plus*`` is followed by its ``x_minus*``.

    The state the dissertation reports after stress-free cooling (2.1.2.5 step 4,
    2.1.3.4, B.4.1). The single-crystal model with the shipped parameters leaves
    stress-free austenite metastable at 295 K (sigma_A(295 K) > 0; see
    docs/corrections.md, open doubts), so pre-treatment applies this by default.
    """
    out = np.array(state, dtype=float)
    for i, name in enumerate(state_names):  # every (x+, x-) pair: each wire's, or each sub-population's
        if not name.startswith("x_plus"):
            continue
        x_a = 1.0 - out[i] - out[i + 1]
        out[i] += 0.5 * x_a
        out[i + 1] += 0.5 * x_a
    return out


class Step:
    """Base class of protocol steps."""

    def segments(self, n_wires: int) -> list[Segment]:  # pragma: no cover - abstract
        raise NotImplementedError

    def duration(self, n_wires: int) -> float:
        return sum(s.duration_s for s in self.segments(n_wires))

    def describe(self) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_dict(self) -> dict:
        data = {"step": type(self).__name__}
        data.update({k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(self).items()})
        return data

    def __str__(self) -> str:
        return self.describe()


def _powers(n_wires: int, value: float | Sequence[float], name: str) -> tuple[float, ...]:
    values = [value] * n_wires if np.isscalar(value) else list(value)
    if len(values) != n_wires:
        raise ValueError(f"{name} needs one power per wire ({n_wires}), got {len(values)}")
    return tuple(_check_positive(name, v, allow_zero=True) for v in values)


@dataclass(frozen=True)
class PreTreatment(Step):
    """Heat stress-free at ``heat_power_W`` per wire for ``heat_s``, cool stress-free for ``cool_s``.

    With ``twin=True`` (default) the remaining austenite is then taken as twinned
    martensite, as the text reports (see :func:`twin_austenite`).
    """

    heat_power_W: float
    heat_s: float = 10.0
    cool_s: float = 10.0
    twin: bool = True

    def __post_init__(self) -> None:
        _store(self, heat_power_W=_check_power("PreTreatment.heat_power_W", self.heat_power_W),
               heat_s=_check_duration("PreTreatment.heat_s", self.heat_s),
               cool_s=_check_duration("PreTreatment.cool_s", self.cool_s))

    def segments(self, n_wires: int) -> list[Segment]:
        zero = LevelProfile(start=0.0)
        return [
            Segment(self.heat_s, "stress", zero, PowerProfile.constant([self.heat_power_W] * n_wires), "pre-treatment: heat"),
            Segment(self.cool_s, "stress", zero, PowerProfile.constant([0.0] * n_wires), "pre-treatment: cool",
                    twin_austenite if self.twin else None),
        ]

    def describe(self) -> str:
        twin = ", then twinned martensite" if self.twin else ""
        return (f"pre-treatment: heat stress-free at {self.heat_power_W:g} W per wire for {self.heat_s:g} s, "
                f"cool stress-free for {self.cool_s:g} s{twin}")


@dataclass(frozen=True)
class PreStrain(Step):
    """Pull the wires (junction free) to mean strain ``strain`` in ``ramp_s``; optionally release to zero force."""

    strain: float
    ramp_s: float = 10.0
    release: bool = True
    release_s: float = 5.0

    def __post_init__(self) -> None:
        strain = _number("PreStrain.strain", self.strain)
        if not (0.0 <= strain <= 0.1):
            raise ProtocolValueError(f"PreStrain.strain must lie in [0, 0.1] (a fraction, not %), got {strain:g}")
        _store(self, strain=strain, ramp_s=_check_duration("PreStrain.ramp_s", self.ramp_s),
               release_s=_check_duration("PreStrain.release_s", self.release_s))

    def segments(self, n_wires: int) -> list[Segment]:
        off = PowerProfile.constant([0.0] * n_wires)
        out = [Segment(self.ramp_s, "strain", LevelProfile(CURRENT, self.strain, self.ramp_s), off, "pre-strain: pull")]
        if self.release:
            out.append(Segment(self.release_s, "stress", LevelProfile(CURRENT, 0.0, self.release_s), off, "pre-strain: release"))
        return out

    def describe(self) -> str:
        release = ", then release to zero force" if self.release else ""
        return f"pre-strain: pull to {self.strain * 100:g} % strain in {self.ramp_s:g} s{release}"


@dataclass(frozen=True)
class PreStress(Step):
    """Load the wires (junction free) to ``stress_Pa`` in ``ramp_s`` (load control)."""

    stress_Pa: float
    ramp_s: float = 10.0

    def __post_init__(self) -> None:
        stress = _number("PreStress.stress_Pa", self.stress_Pa)
        if not (0.0 <= stress <= 2e9):
            raise ProtocolValueError(f"PreStress.stress_Pa must lie in [0, 2e9] Pa, got {stress:g}")
        _store(self, stress_Pa=stress, ramp_s=_check_duration("PreStress.ramp_s", self.ramp_s))

    def segments(self, n_wires: int) -> list[Segment]:
        off = PowerProfile.constant([0.0] * n_wires)
        return [Segment(self.ramp_s, "stress", LevelProfile(CURRENT, self.stress_Pa, self.ramp_s), off, "pre-stress")]

    def describe(self) -> str:
        return f"pre-stress: load to {self.stress_Pa / 1e6:g} MPa in {self.ramp_s:g} s"


@dataclass(frozen=True)
class Rest(Step):
    """Hold the current boundary condition with the given constant power (default off)."""

    duration_s: float
    power_W: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        _store(self, duration_s=_check_duration("Rest.duration_s", self.duration_s),
               power_W=_check_powers("Rest.power_W", self.power_W))

    def segments(self, n_wires: int) -> list[Segment]:
        return [Segment(self.duration_s, None, LevelProfile(), PowerProfile.constant(_powers(n_wires, self.power_W, "Rest.power_W")), "rest")]

    def describe(self) -> str:
        return f"rest for {self.duration_s:g} s at {self.power_W} W"


@dataclass(frozen=True)
class ConstantPower(Step):
    """Coupled system, constant power per wire (W) for ``duration_s``."""

    duration_s: float
    power_W: float | tuple[float, ...]

    def __post_init__(self) -> None:
        _store(self, duration_s=_check_duration("ConstantPower.duration_s", self.duration_s),
               power_W=_check_powers("ConstantPower.power_W", self.power_W))

    def segments(self, n_wires: int) -> list[Segment]:
        powers = _powers(n_wires, self.power_W, "ConstantPower.power_W")
        return [Segment(self.duration_s, "coupled", LevelProfile(), PowerProfile.constant(powers), "constant power")]

    def describe(self) -> str:
        return f"constant power {self.power_W} W for {self.duration_s:g} s"


@dataclass(frozen=True)
class TrianglePower(Step):
    """Coupled system; wire ``wire`` (1-based) gets ``cycles`` triangle waves 0 -> amplitude -> 0."""

    amplitude_W: float
    frequency_hz: float
    cycles: int = 10
    wire: int = 1

    def __post_init__(self) -> None:
        _store(self, amplitude_W=_check_power("TrianglePower.amplitude_W", self.amplitude_W),
               frequency_hz=_check_positive("TrianglePower.frequency_hz", self.frequency_hz),
               cycles=_check_count("TrianglePower.cycles", self.cycles),
               wire=_check_count("TrianglePower.wire", self.wire))

    def segments(self, n_wires: int) -> list[Segment]:
        if not 1 <= self.wire <= n_wires:
            raise ValueError(f"TrianglePower.wire must lie in [1, {n_wires}], got {self.wire}")
        amplitude = tuple(self.amplitude_W if i == self.wire - 1 else 0.0 for i in range(n_wires))
        power = PowerProfile("triangle", (0.0,) * n_wires, amplitude, self.frequency_hz)
        return [Segment(self.cycles / self.frequency_hz, "coupled", LevelProfile(), power, "triangle power")]

    def describe(self) -> str:
        return (f"triangle power on wire {self.wire}: {self.cycles} cycles of 0-{self.amplitude_W:g} W "
                f"at {self.frequency_hz:g} Hz")


@dataclass(frozen=True)
class ConstantOpposingPower(Step):
    """Wire 2 held at ``opposing_W``; after ``settle_s``, wire 1 gets ``cycles`` triangle waves (2.1.3.4)."""

    opposing_W: float
    amplitude_W: float = 0.25
    frequency_hz: float = 0.1
    cycles: int = 5
    settle_s: float = 5.0

    def __post_init__(self) -> None:
        _store(self, opposing_W=_check_power("ConstantOpposingPower.opposing_W", self.opposing_W),
               amplitude_W=_check_power("ConstantOpposingPower.amplitude_W", self.amplitude_W),
               frequency_hz=_check_positive("ConstantOpposingPower.frequency_hz", self.frequency_hz),
               cycles=_check_count("ConstantOpposingPower.cycles", self.cycles),
               settle_s=_check_duration("ConstantOpposingPower.settle_s", self.settle_s, allow_zero=True))

    def segments(self, n_wires: int) -> list[Segment]:
        if n_wires != 2:
            raise ValueError(f"ConstantOpposingPower needs an opposing pair (2 wires), got {n_wires}")
        power = PowerProfile("triangle", (0.0, self.opposing_W), (self.amplitude_W, 0.0), self.frequency_hz, self.settle_s)
        duration = self.settle_s + self.cycles / self.frequency_hz
        return [Segment(duration, "coupled", LevelProfile(), power, "constant opposing power")]

    def describe(self) -> str:
        return (f"constant opposing power: wire 2 at {self.opposing_W:g} W; after {self.settle_s:g} s wire 1 gets "
                f"{self.cycles} triangle cycles of 0-{self.amplitude_W:g} W at {self.frequency_hz:g} Hz")


@dataclass(frozen=True)
class AlternatingActuation(Step):
    """Each wire in turn gets one triangle wave (0 -> amplitude -> 0 at ``frequency_hz``); ``cycles`` rounds."""

    amplitude_W: float
    frequency_hz: float
    cycles: int = 5

    def __post_init__(self) -> None:
        _store(self, amplitude_W=_check_power("AlternatingActuation.amplitude_W", self.amplitude_W),
               frequency_hz=_check_positive("AlternatingActuation.frequency_hz", self.frequency_hz),
               cycles=_check_count("AlternatingActuation.cycles", self.cycles))

    def segments(self, n_wires: int) -> list[Segment]:
        power = PowerProfile("alternating", (0.0,) * n_wires, (self.amplitude_W,) * n_wires, self.frequency_hz)
        return [Segment(self.cycles * n_wires / self.frequency_hz, "coupled", LevelProfile(), power, "alternating actuation")]

    def describe(self) -> str:
        return (f"alternating actuation: {self.cycles} rounds, each wire in turn one triangle of 0-{self.amplitude_W:g} W "
                f"at {self.frequency_hz:g} Hz")


@dataclass(frozen=True)
class TensileCycles(Step):
    """Displacement-controlled cycles between 0 and ``max_strain`` at ``strain_rate`` (1/s), at constant power (B.3.3)."""

    max_strain: float = 0.06
    strain_rate: float = 0.006
    cycles: int = 10
    power_W: float = 0.0

    def __post_init__(self) -> None:
        max_strain = _number("TensileCycles.max_strain", self.max_strain)
        if not (0.0 < max_strain <= 0.1):
            raise ProtocolValueError(f"TensileCycles.max_strain must lie in (0, 0.1], got {max_strain:g}")
        _store(self, max_strain=max_strain, strain_rate=_check_positive("TensileCycles.strain_rate", self.strain_rate),
               power_W=_check_power("TensileCycles.power_W", self.power_W),
               cycles=_check_count("TensileCycles.cycles", self.cycles))

    def segments(self, n_wires: int) -> list[Segment]:
        frequency = self.strain_rate / (2.0 * self.max_strain)
        level = LevelProfile(0.0, 0.0, 1.0, self.max_strain, frequency)
        power = PowerProfile.constant([self.power_W] * n_wires)
        return [Segment(self.cycles / frequency, "strain", level, power, "tensile cycles")]

    def describe(self) -> str:
        return (f"tensile cycles: {self.cycles} x 0-{self.max_strain * 100:g} % strain at {self.strain_rate * 100:g} %/s, "
                f"{self.power_W:g} W")


@dataclass(frozen=True)
class PowerSeries(Step):
    """Coupled system driven by arbitrary powers: ``powers_W[wire][k]`` at ``times_s[k]`` (linear in between)."""

    times_s: tuple[float, ...]
    powers_W: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        times = _series("PowerSeries.times_s", self.times_s)
        if times.ndim != 1 or times.size < 2 or times[0] != 0.0 or np.any(np.diff(times) <= 0) or not np.all(np.isfinite(times)):
            raise ValueError("PowerSeries.times_s must start at 0 and increase strictly (at least 2 samples)")
        if isinstance(self.powers_W, (str, bytes)) or not isinstance(self.powers_W, (Sequence, np.ndarray)) \
                or len(self.powers_W) == 0:
            raise ProtocolValueError(f"PowerSeries.powers_W must be a list of power rows (W), one per wire, "
                                     f"got {self.powers_W!r:.60}")
        for i, row in enumerate(self.powers_W):
            values = _series(f"PowerSeries.powers_W[{i}]", row)
            if values.shape != times.shape:
                raise ValueError(f"PowerSeries.powers_W[{i}] has {values.size} samples, times_s has {times.size}")
            if np.any(values < 0) or np.any(values > MAX_POWER_W) or not np.all(np.isfinite(values)):
                raise ProtocolValueError(f"PowerSeries.powers_W[{i}] must be finite, >= 0 and <= {MAX_POWER_W:g} W")
        if times[-1] > MAX_STEP_DURATION_S:
            raise ProtocolValueError(f"PowerSeries.times_s ends at {times[-1]:g} s; a step may last at most "
                                     f"{MAX_STEP_DURATION_S:g} s")
        object.__setattr__(self, "times_s", tuple(float(t) for t in times))
        object.__setattr__(self, "powers_W", tuple(tuple(float(p) for p in row) for row in self.powers_W))

    def segments(self, n_wires: int) -> list[Segment]:
        if len(self.powers_W) != n_wires:
            raise ValueError(f"PowerSeries needs one power row per wire ({n_wires}), got {len(self.powers_W)}")
        power = PowerProfile("series", series=(self.times_s, self.powers_W))
        return [Segment(self.times_s[-1], "coupled", LevelProfile(), power, "power series")]

    def describe(self) -> str:
        return f"power time series: {len(self.times_s)} samples over {self.times_s[-1]:g} s"


@dataclass(frozen=True)
class DisplacementSeries(Step):
    """Prescribed mean wire strain ``strains[k]`` at ``times_s[k]`` (junction free), constant power per wire."""

    times_s: tuple[float, ...]
    strains: tuple[float, ...]
    power_W: float = 0.0

    def __post_init__(self) -> None:
        times = _series("DisplacementSeries.times_s", self.times_s)
        strains = _series("DisplacementSeries.strains", self.strains)
        if times.ndim != 1 or times.size < 2 or times[0] != 0.0 or np.any(np.diff(times) <= 0) or not np.all(np.isfinite(times)):
            raise ValueError("DisplacementSeries.times_s must start at 0 and increase strictly (at least 2 samples)")
        if strains.shape != times.shape or not np.all(np.isfinite(strains)) or np.any(np.abs(strains) > 0.1):
            raise ValueError("DisplacementSeries.strains must match times_s and lie in [-0.1, 0.1]")
        if times[-1] > MAX_STEP_DURATION_S:
            raise ProtocolValueError(f"DisplacementSeries.times_s ends at {times[-1]:g} s; a step may last at most "
                                     f"{MAX_STEP_DURATION_S:g} s")
        _store(self, power_W=_check_power("DisplacementSeries.power_W", self.power_W))
        object.__setattr__(self, "times_s", tuple(float(t) for t in times))
        object.__setattr__(self, "strains", tuple(float(s) for s in strains))

    def segments(self, n_wires: int) -> list[Segment]:
        level = LevelProfile(series=(self.times_s, self.strains))
        return [Segment(self.times_s[-1], "strain", level, PowerProfile.constant([self.power_W] * n_wires), "displacement series")]

    def describe(self) -> str:
        return f"displacement time series: {len(self.times_s)} samples over {self.times_s[-1]:g} s at {self.power_W:g} W"


STEP_TYPES: dict[str, type[Step]] = {
    cls.__name__: cls
    for cls in (PreTreatment, PreStrain, PreStress, Rest, ConstantPower, TrianglePower, ConstantOpposingPower,
                AlternatingActuation, TensileCycles, PowerSeries, DisplacementSeries)
}
