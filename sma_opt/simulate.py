"""``simulate(system, parameters, protocol)``: run a protocol on a wire system with CasADi's CVODES.

Each protocol segment is one CVODES integration (BDF, Newton with the exact
Jacobian CasADi derives) over the segment's output grid. Inputs are CasADi
expressions of time (ramps, triangle waves, alternating gates) or linear
interpolants of time series, so the integrator sees them exactly. Integrators
are built once per (system, mode, waveform kind, grid) and cached on the
system: repeating a run only pays for the integration (build once, step many).

Mechanical equilibrium is the closed form of each system; nothing iterates
outside CVODES, and CVODES failures raise :class:`SimulationError` naming the
segment.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from sma_opt.atomic import write_text_atomic
from sma_opt.codegen import BufferedFunction, compile_function
from sma_opt.errors import SmaOptError
from sma_opt.model.rates import RateSmoothing
from sma_opt.parameters import ParameterSet, load_parameters
from sma_opt.protocols.protocol import Protocol
from sma_opt.protocols.steps import LevelProfile, PowerProfile, Segment
from sma_opt.systems import WireSystem, system_class

#: Per-sample columns every result has, in CSV order, before the model-only columns.
LOG_COLUMNS = ("time_s", "power_W", "resistance_ohm", "force_N", "displacement_m")


#: CVODES statistic behind each key of :attr:`SimulationResult.solver_stats`.
_SOLVER_STAT_KEYS = {"steps": "nsteps", "rhs_evaluations": "nfevals", "jacobian_evaluations": "nlinsetups",
                     "error_test_failures": "netfails", "newton_failures": "nncfails"}


class SimulationError(SmaOptError, RuntimeError):
    """The integrator failed, or the inputs are unusable."""


@dataclass(frozen=True)
class SimulationSettings:
    """Integration settings.

    Attributes
    ----------
    sample_rate_hz : float
        Output samples per second (the integrator's own steps are adaptive).
    rtol, atol : float
        CVODES relative and absolute tolerances (states: phase fractions and K).
    jit : bool
        Compile the integrator's functions to C with the system compiler (about
        a second once per integrator; worth it for long or repeated runs).
    """

    sample_rate_hz: float = 100.0
    rtol: float = 1e-7
    atol: float = 1e-9
    jit: bool = False

    def __post_init__(self) -> None:
        if not (0 < self.sample_rate_hz <= 1e6):
            raise ValueError(f"sample_rate_hz must lie in (0, 1e6], got {self.sample_rate_hz}")
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if not (0 < value < 1):
                raise ValueError(f"{name} must lie in (0, 1), got {value}")


@dataclass(frozen=True)
class SimulationResult:
    """Time series of a simulated protocol.

    Attributes
    ----------
    system : str
        System name.
    parameters : str
        Parameter-set name.
    protocol : Protocol
        What was run.
    columns : dict of str -> ndarray
        ``time_s``, per-wire ``power_W``, ``resistance_ohm``, ``force_N``, ``strain``,
        ``stress_Pa``, ``x_plus``, ``x_minus``, ``temperature_K`` (suffixed ``_1``, ``_2``
        for several wires), ``displacement_m`` and ``segment`` (index of the protocol
        segment), all SI; see docs/log_format.md.
    segment_labels : tuple of str
        Label of each segment.
    solver_stats : tuple of dict
        Per segment, CVODES' work: ``steps``, ``rhs_evaluations``, ``jacobian_evaluations``
        (linear-solver setups, each one Jacobian), ``error_test_failures`` and
        ``newton_failures``; :attr:`solver_totals` sums them.
    """

    system: str
    parameters: str
    protocol: Protocol
    columns: dict[str, np.ndarray]
    segment_labels: tuple[str, ...] = ()
    solver_stats: tuple[dict[str, int], ...] = ()

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"no column '{name}'; columns: {', '.join(self.columns)}") from None

    @property
    def time(self) -> np.ndarray:
        return self.columns["time_s"]

    @property
    def solver_totals(self) -> dict[str, int]:
        """:attr:`solver_stats` summed over the segments."""
        return {key: sum(stats[key] for stats in self.solver_stats) for key in _SOLVER_STAT_KEYS}

    def to_dataframe(self):
        """The columns as a pandas DataFrame (pandas is imported on demand)."""
        import pandas as pd

        return pd.DataFrame(self.columns)

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the log-format CSV (docs/log_format.md) atomically."""
        write_text_atomic(self.to_dataframe().to_csv(index=False, float_format="%.10g"), path)


# ----------------------------------------------------------------------------------------------
# Waveforms as CasADi expressions


def triangle(x):
    """0 at integer x, 1 at half-integers, linear in between."""
    return 1.0 - ca.fabs(2.0 * (x - ca.floor(x)) - 1.0)


def _level_expression(t, values):
    start, end, ramp, amplitude, frequency = (values[i] for i in range(5))
    return start + (end - start) * ca.fmin(t / ramp, 1.0) + amplitude * triangle(frequency * t)


def power_expressions(t, values, profile: PowerProfile, n_wires: int) -> list:
    """Each wire's power (W) at time ``t`` (s) for a ``triangle`` or ``alternating`` profile, as CasADi expressions.

    ``values`` holds the constant powers (W, one per wire), the amplitudes (W, one per wire), the
    frequency (Hz) and the delay (s), as the segment's parameters carry them.
    """
    constant, amplitude = values[0:n_wires], values[n_wires : 2 * n_wires]
    frequency, delay = values[2 * n_wires], values[2 * n_wires + 1]
    local = t - delay
    started = local >= 0
    wave = triangle(frequency * local)
    if profile.kind == "triangle":
        return [constant[i] + ca.if_else(started, amplitude[i] * wave, 0.0) for i in range(n_wires)]
    if profile.kind == "alternating":
        period = ca.floor(frequency * local)
        slot = period - n_wires * ca.floor(period / n_wires)
        return [constant[i] + ca.if_else(ca.logic_and(started, slot == i), amplitude[i] * wave, 0.0)
                for i in range(n_wires)]
    raise ValueError(f"unknown power kind {profile.kind!r}")


def _series_interpolant(name: str, times: Sequence[float], values: Sequence[float]) -> ca.Function:
    return ca.interpolant(name, "linear", [list(times)], list(values))


# ----------------------------------------------------------------------------------------------


def _resolve_system(system, parameters, smoothing) -> WireSystem:
    if isinstance(system, WireSystem):
        if parameters is not None and parameters is not system.params:
            raise ValueError("pass parameters either in the system or as 'parameters', not both")
        return system
    params = parameters if isinstance(parameters, ParameterSet) else load_parameters(parameters)
    cls = system_class(system) if isinstance(system, str) else system
    return cls(params, smoothing)


#: Most output samples one run may have (every sample stores each state and output of every wire).
MAX_SAMPLES = 10_000_000
#: Longest protocol one run may have, s (30 days).
MAX_DURATION_S = 30 * 86400.0


#: Wire temperature (K) above which a run is warned about (WireTemperatureWarning): 773 K (500 C), where NiTi's
#: shape setting anneals out; above :data:`sma_opt.identify.logs.MELTING_TEMPERATURE_K` (1583 K) it is refused.
WARN_WIRE_TEMPERATURE_K = 773.0
#: Temperature (K) at which a run is refused: the melting point of NiTi.
MELTING_TEMPERATURE_K = 1583.0


class WireTemperatureWarning(UserWarning):
    """A protocol's power heats the wire above :data:`WARN_WIRE_TEMPERATURE_K` (the user may mean it)."""


def heating_estimate(params: ParameterSet, power_W: float, duration_s: float) -> float:
    """Wire temperature (K) after ``duration_s`` at ``power_W`` from ambient: the lumped wire with convection only.

    ``T = T_0 + P / (h A) (1 - exp(-t / tau))`` with ``A = 2 pi R L`` and ``tau = rho c R / (2 h)``: no latent
    heat and no conduction to the clamps, both of which only lower it, so it bounds the simulated temperature
    of a wire heated from ambient.
    """
    radius, length, h = params["wire_radius"], params["wire_length"], params["convection_coefficient"]
    tau = params["density"] * params["specific_heat"] * radius / (2.0 * h)
    rise = power_W / (h * 2.0 * np.pi * radius * length)
    return float(params["ambient_temperature"] + rise * -np.expm1(-duration_s / tau))


def _peak_power(profile: PowerProfile) -> float:
    if profile.kind == "series":
        return float(np.max(profile.series[1])) if profile.series is not None else 0.0
    return max((c + a for c, a in zip(profile.constant_W, profile.amplitude_W)), default=0.0)


def check_power_limits(system: WireSystem, segments: Sequence[Segment]) -> None:
    """Refuse powers that would melt the wire; warn (WireTemperatureWarning) above 773 K.

    Each segment's highest power per wire, held for the segment's duration from ambient, by
    :func:`heating_estimate`.

    Raises
    ------
    SimulationError
        Naming the segment, its power and the estimated temperature, when that exceeds
        :data:`MELTING_TEMPERATURE_K`.
    """
    import warnings

    for index, segment in enumerate(segments, 1):
        power = _peak_power(segment.power)
        if power <= 0.0:
            continue
        estimate = heating_estimate(system.params, power, segment.duration_s)
        what = (f"segment {index} ('{segment.label}'): {power:g} W per wire for {segment.duration_s:g} s heats the "
                f"wire to about {estimate:.0f} K (lumped wire, convection only)")
        if estimate > MELTING_TEMPERATURE_K:
            raise SimulationError(f"{what}, above NiTi's melting point ({MELTING_TEMPERATURE_K:g} K): check the power "
                                  "(W per wire, not mW or W/mm)")
        if estimate > WARN_WIRE_TEMPERATURE_K:
            warnings.warn(WireTemperatureWarning(f"{what}, above {WARN_WIRE_TEMPERATURE_K:g} K (500 C), where NiTi's "
                                                 "shape memory anneals out; the model does not know that"), stacklevel=3)


def resolve_protocol(protocol: Protocol | str, params: ParameterSet, system: str | None = None) -> Protocol:
    """``protocol`` itself, or the preset (:data:`sma_opt.protocols.PRESETS`) or protocol file (.json) it names.

    Raises
    ------
    UnknownPresetError
        For an unknown preset name (the error lists the presets), or a preset made for another system.
    ProtocolError
        For a malformed protocol file, or a value that is neither a Protocol nor a name.
    """
    from pathlib import Path

    from sma_opt.protocols import preset
    from sma_opt.protocols.protocol import ProtocolError

    if isinstance(protocol, Protocol):
        return protocol
    if isinstance(protocol, (str, os.PathLike)):
        text = os.fspath(protocol)
        if text.endswith(".json") or Path(text).is_file():
            return Protocol.from_file(text)
        return preset(text, params, system=system)
    raise ProtocolError(f"protocol must be a Protocol, a preset name or a protocol file (.json), got "
                        f"{type(protocol).__name__}")


def check_run(system: str | type[WireSystem] | WireSystem, parameters: ParameterSet | str | None,
              protocol: Protocol | str, settings: SimulationSettings | None = None,
              smoothing: RateSmoothing | None = None) -> tuple[WireSystem, Protocol]:
    """Check a run before it starts; return the system and the protocol :func:`simulate` would run.

    Every parameter key the system needs is present (a missing key is an UnknownParameterError
    before any segment runs), the protocol's steps fit the system (wire counts), and the run
    stays within :data:`MAX_DURATION_S` (s) and :data:`MAX_SAMPLES` output samples, so a huge
    duration or cycle count is refused before anything is allocated; powers that would melt the
    wire are refused and those heating it above 773 K warned about (:func:`check_power_limits`).

    Raises
    ------
    SimulationError
        A run longer than the limits, or a power that would melt the wire.
    UnknownParameterError, ProtocolError, UnknownPresetError, ValueError
        Missing keys, a protocol that does not fit the system.
    """
    system = _resolve_system(system, parameters, smoothing)
    settings = settings or SimulationSettings()
    protocol = resolve_protocol(protocol, system.params, system.name)
    system.check_parameters()
    segments = protocol.segments(system.n_wires)
    duration = sum(segment.duration_s for segment in segments)
    if not duration <= MAX_DURATION_S:
        raise SimulationError(f"protocol '{protocol.name}' lasts {duration:.6g} s; a run may last at most "
                              f"{MAX_DURATION_S:g} s (30 days): shorten its durations or cycle counts")
    samples = sum(max(1, int(round(segment.duration_s * settings.sample_rate_hz))) for segment in segments)
    if samples > MAX_SAMPLES:
        raise SimulationError(f"protocol '{protocol.name}' at sample_rate_hz = {settings.sample_rate_hz:g} Hz gives "
                              f"{samples} samples; a run may have at most {MAX_SAMPLES} (lower the rate or shorten it)")
    check_power_limits(system, segments)
    return system, protocol


def _grid(duration: float, rate: float) -> np.ndarray:
    count = max(1, int(round(duration * rate)))
    return np.linspace(0.0, duration, count + 1)


def _segment_parameters(system: WireSystem, segment: Segment, lock: list[float], level: LevelProfile) -> list[float]:
    power = segment.power
    values = list(lock) + [0.0] * (system.n_lock - len(lock))
    values += [level.start, level.start if level.end is None else level.end, level.ramp_s, level.amplitude, level.frequency_hz]
    if power.kind in ("triangle", "alternating"):
        values += list(power.constant_W) + list(power.amplitude_W) + [power.frequency_hz, power.delay_s]
    return [float(v) for v in values]


def cvodes_options(settings: SimulationSettings, max_step_s: float | None = None) -> dict[str, Any]:
    """CasADi options of a CVODES integrator of the wire dynamics (the simulator's and the MPC plant's).

    Tolerances and JIT compilation from ``settings``, at most a million steps per call, dense LU,
    and a step ceiling of ``max_step_s`` seconds if given.
    """
    options: dict[str, Any] = {"abstol": settings.atol, "reltol": settings.rtol, "max_num_steps": 1_000_000,
                               "print_stats": False,
                               # CasADi's default sparse QR turns the 1e-150 Jacobian entries of a
                               # stable phase into 0/0; dense LU (LAPACK) handles them, and is the
                               # fastest choice for these few states.
                               "linear_solver": "lapacklu"}
    if max_step_s is not None:
        options["max_step_size"] = max_step_s
    if settings.jit:
        options.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"], "verbose": False}})
    return options


def _build(system: WireSystem, mode: str, segment: Segment, grid: np.ndarray, settings: SimulationSettings):
    """Integrator and output Function for one segment shape."""
    n = system.n_wires
    series = segment.power.kind == "series" or segment.level.series is not None
    sym = ca.MX if series else ca.SX
    x, t = sym.sym("x", system.n_states), sym.sym("t")
    n_params = system.n_lock + 5 + (2 * n + 2 if segment.power.kind != "series" else 0)
    p = sym.sym("p", n_params)
    lock = [p[i] for i in range(system.n_lock)]
    level_values = p[system.n_lock : system.n_lock + 5]
    if segment.level.series is not None:
        level = _series_interpolant("level_series", *segment.level.series)(t)
    else:
        level = _level_expression(t, level_values)
    if segment.power.kind == "series":
        times, rows = segment.power.series
        powers = [_series_interpolant(f"power_series_{i}", times, row)(t) for i, row in enumerate(rows)]
    else:
        powers = power_expressions(t, p[system.n_lock + 5 :], segment.power, n)
    stresses = system.stresses(x, mode, level, lock)
    ode = system.rhs(x, stresses, powers)
    frequency = segment.power.frequency_hz if segment.power.kind != "series" else 0.0
    frequency = max(frequency, segment.level.frequency_hz)
    max_step = grid[-1] / 20.0
    if frequency > 0:
        max_step = min(max_step, 0.125 / frequency)
    integrator = ca.integrator("segment", "cvodes", {"x": x, "p": p, "t": t, "ode": ode}, 0.0, list(grid),
                               cvodes_options(settings, max_step))
    outputs = system.outputs(x, stresses, mode, lock)
    names = list(outputs) + [f"power_W{system.suffix(i)}" for i in range(n)]
    output_function = ca.Function("segment_outputs", [x, t, p], [ca.vertcat(*outputs.values(), *powers)])
    # the parameters are shared by every sample (reduce_in), so they are not tiled per sample
    mapped = output_function.map("segment_outputs_map", "serial", grid.size, [2], [])
    if settings.jit and not series:
        mapped = compile_function(mapped)
    return _SegmentRunner(BufferedFunction(integrator), BufferedFunction(mapped), names)


@dataclass
class _SegmentRunner:
    """A built segment: integrator and output map, called through preallocated buffers."""

    integrator: BufferedFunction
    outputs: BufferedFunction
    names: list[str]

    def run(self, x0: np.ndarray, parameters: list[float], grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        function = self.integrator.function
        args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        args[function.index_in("x0")] = x0
        args[function.index_in("p")] = np.asarray(parameters, dtype=float)
        states = self.integrator(*args)[function.index_out("xf")].copy()
        values = self.outputs(states, grid, np.asarray(parameters, dtype=float))[0].copy()
        return states, values

    def solver_stats(self) -> dict[str, int]:
        """CVODES' work in the last :meth:`run`."""
        stats = self.integrator.stats()
        return {key: int(stats[name]) for key, name in _SOLVER_STAT_KEYS.items()}


def _cached_build(system: WireSystem, mode: str, segment: Segment, grid: np.ndarray, settings: SimulationSettings):
    if segment.power.kind == "series" or segment.level.series is not None:
        return _build(system, mode, segment, grid, settings)
    cache = system.__dict__.setdefault("_integrator_cache", {})
    key = (mode, segment.power.kind, grid.size, float(grid[-1]), settings)
    if key not in cache:
        cache[key] = _build(system, mode, segment, grid, settings)
    return cache[key]


def simulate(
    system: str | type[WireSystem] | WireSystem,
    parameters: ParameterSet | str | None,
    protocol: Protocol | str,
    *,
    initial_state: Sequence[float] | None = None,
    settings: SimulationSettings | None = None,
    smoothing: RateSmoothing | None = None,
    progress: bool = False,
) -> SimulationResult:
    """Run ``protocol`` on ``system`` with ``parameters``.

    Parameters
    ----------
    system : str, WireSystem class or instance
        ``"single_wire"``, ``"single_spring"``, ``"opposing"``, a class, or a built system
        (then ``parameters`` must be None or the system's own).
    parameters : ParameterSet or str
        A set or the name of a built-in set.
    protocol : Protocol or str
        The steps to run, or the name of a preset (:data:`sma_opt.protocols.PRESETS`) or
        protocol file (.json). Checked with :func:`check_run` before anything runs.
    initial_state : sequence of float, optional
        ``[x+, x-, T (K)]`` per wire (a polycrystal's sub-populations all alike), or the full state
        (``system.n_states`` values); default: every wire austenite at ambient.
    settings : SimulationSettings, optional
        Sample rate and tolerances.
    smoothing : RateSmoothing, optional
        Rate ceiling for the wire model (default exact rates).
    progress : bool
        Show a progress bar over the segments.

    Returns
    -------
    SimulationResult
    """
    settings = settings or SimulationSettings()
    system, protocol = check_run(system, parameters, protocol, settings, smoothing)
    state = np.asarray(system.expand_state(initial_state) if initial_state is not None else system.initial_state(),
                       dtype=float)
    segments = protocol.segments(system.n_wires)

    mode, lock = "stress", []
    current = {"stress": 0.0, "strain": 0.0}
    strains_now, stresses_now = equilibrium(system, state, mode, 0.0, lock)
    current["strain"] = float(np.mean(strains_now))
    chunks: list[dict[str, np.ndarray]] = []
    labels, solver_stats = [], []
    offset = 0.0
    iterator = segments
    if progress:
        from tqdm import tqdm

        iterator = tqdm(segments, desc="simulate", unit="segment")
    for index, segment in enumerate(iterator):
        new_mode = segment.mode or mode
        if new_mode == "coupled" and (mode != "coupled" or not lock):
            lock = system.lock_values(list(strains_now), list(stresses_now))
        if new_mode == "stress":
            current["stress"] = float(stresses_now[0])
        current["strain"] = float(np.mean(strains_now))
        mode = new_mode
        level = segment.level
        start = level.start if level.start is not None else current.get(mode, 0.0)
        level = LevelProfile(start, level.end if level.end is not None else start, level.ramp_s, level.amplitude,
                             level.frequency_hz, level.series)
        if segment.mode is None and mode != "coupled":
            level = LevelProfile(current[mode], current[mode])
        grid = _grid(segment.duration_s, settings.sample_rate_hz)
        runner = _cached_build(system, mode, segment, grid, settings)
        parameters_now = _segment_parameters(system, segment, lock if mode == "coupled" else [], level)
        try:
            states, values = runner.run(state, parameters_now, grid)
        except RuntimeError as exc:
            raise SimulationError(f"segment {index + 1} ('{segment.label}') failed to integrate: {exc}") from None
        if not np.all(np.isfinite(states)):
            raise SimulationError(f"segment {index + 1} ('{segment.label}') produced non-finite states")
        names = runner.names
        chunk = {"time_s": offset + grid}
        chunk.update({name: values[i] for i, name in enumerate(names)})
        for k, name in enumerate(system.state_names()):
            chunk[name.replace("temperature", "temperature_K")] = states[k]
        chunk["segment"] = np.full(grid.size, index)
        if chunks:  # the first sample repeats the previous segment's last
            chunk = {k: v[1:] for k, v in chunk.items()}
        chunks.append(chunk)
        labels.append(segment.label)
        solver_stats.append(runner.solver_stats())
        state = states[:, -1]
        if segment.end_transform is not None:
            state = segment.end_transform(state, system.state_names())
        strains_now, stresses_now = equilibrium(system, state, mode, float(level_end(level, segment)), lock)
        offset += segment.duration_s
    columns = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
    ordered = _ordered_columns(system, columns)
    return SimulationResult(system.name, system.params.name, protocol, ordered, tuple(labels), tuple(solver_stats))


def level_end(level: LevelProfile, segment: Segment) -> float:
    """Boundary value at the end of a segment (for the state carried into the next one)."""
    if level.series is not None:
        return level.series[1][-1]
    values = [level.start, level.end, level.ramp_s, level.amplitude, level.frequency_hz]
    return float(_level_expression(segment.duration_s, values))  # the integrator's own expression, numerically


def equilibrium(system: WireSystem, state: np.ndarray, mode: str, level: float, lock: list[float]
                ) -> tuple[list[float], list[float]]:
    """Numeric wire strains and stresses (Pa) of ``state`` under ``mode`` at the boundary ``level`` (Pa or strain)."""
    stresses = system.stresses(ca.DM(state), mode, level, lock)
    strains = system.strains(ca.DM(state), stresses)
    return [float(e) for e in strains], [float(s) for s in stresses]


def _ordered_columns(system: WireSystem, columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    order = ["time_s"]
    for base in ("power_W", "resistance_ohm", "force_N"):
        order += [f"{base}{system.suffix(i)}" for i in range(system.n_wires)]
    order.append("displacement_m")
    for base in ("strain", "stress_Pa", "x_plus", "x_minus", "temperature_K"):
        order += [f"{base}{system.suffix(i)}" for i in range(system.n_wires)]
    order += [name for name in columns if name not in order and name != "segment"]
    order.append("segment")
    return {name: columns[name] for name in order}
