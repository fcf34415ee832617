"""Logged tests: read and validate the CSV log format (docs/log_format.md), with a JSON sidecar.

A log ``run.csv`` may have a sidecar ``run.json`` with its metadata::

    {"system": "single_spring", "wire_diameter_m": 5e-5, "wire_length_m": 0.05,
     "stress_Pa": 1e8, "notes": "rig 2, still air"}

Every problem raises :class:`LogError` naming the file, and where it applies the column and
the line (1-based, the header being line 1). Nothing is guessed: a column in the wrong unit is
an error, not a conversion.
"""

from __future__ import annotations

import csv
import difflib
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sma_opt.errors import SmaOptError
from sma_opt.jsonfile import read_json

#: Quantities of the log format and their SI units (the column is ``quantity_unit[_i]``).
QUANTITY_UNITS = {
    "time": "s", "power": "W", "resistance": "ohm", "force": "N", "displacement": "m", "stress": "Pa",
    "temperature": "K", "tip_x": "m", "tip_y": "m", "bending": "rad",
}
#: Dimensionless columns (no unit part).
PLAIN = ("strain", "x_plus", "x_minus", "segment")
#: Metadata fields a sidecar may carry, with their checks.
METADATA_FIELDS = {"system": str, "wire_diameter_m": float, "wire_length_m": float, "stress_Pa": float,
                   "parameters": str, "notes": str, "source": str, "initial_state": list}
MIN_SAMPLES = 3
#: Highest temperature a log may hold, K: the melting point of NiTi (about 1310 C). Temperatures must be > 0 K.
MELTING_TEMPERATURE_K = 1583.0
#: Largest stress a log or sidecar may hold, Pa (1.5 GPa: beyond the ultimate strength of NiTi wire).
MAX_STRESS_PA = 1.5e9
#: Highest power per wire a log may hold, W (as the protocols' :data:`sma_opt.protocols.steps.MAX_POWER_W`).
MAX_POWER_W = 1000.0
#: Largest strain a log may hold (a fraction: 0.2 is 20 %; a strain logged in % is refused, not rescaled).
MAX_STRAIN = 0.2
#: Largest wire diameter and length a sidecar may give, m (the parameter schema's range: radius <= 5 mm, length <= 10 m).
MAX_WIRE_DIAMETER_M = 1e-2
MAX_WIRE_LENGTH_M = 10.0
#: Allowed closed range of each log quantity (SI), with a hint for the usual slip; checked by :func:`validate_columns`.
COLUMN_LIMITS: dict[str, tuple[float, float, str]] = {
    "temperature": (0.0, MELTING_TEMPERATURE_K, "K, above 0 and at most NiTi's melting point; Celsius is not accepted"),
    "resistance": (0.0, math.inf, "ohm, not negative"),
    "power": (0.0, MAX_POWER_W, "W per wire"),
    "stress": (-MAX_STRESS_PA, MAX_STRESS_PA, "Pa; 1.5 GPa is beyond any NiTi wire's strength"),
    "strain": (-MAX_STRAIN, MAX_STRAIN, "a fraction, not %"),
}

_COLUMN = re.compile(r"^(?P<quantity>[a-z_]+?)(?:_(?P<unit>[A-Za-z]+))?(?:_(?P<wire>\d+))?$")


class LogError(SmaOptError, ValueError):
    """A malformed log or sidecar."""


@dataclass(frozen=True)
class LoggedTest:
    """A validated log: SI columns by name, and its metadata.

    Attributes
    ----------
    path : str
        Where it came from (for messages and provenance).
    columns : dict of str -> ndarray
        Every column, SI, float.
    metadata : dict
        Sidecar fields (``system``, ``wire_diameter_m``, ``wire_length_m``, ``stress_Pa``, ...).
    """

    path: str
    columns: dict[str, np.ndarray]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def time(self) -> np.ndarray:
        return self.columns["time_s"]

    @property
    def name(self) -> str:
        return Path(self.path).stem

    def __getitem__(self, column: str) -> np.ndarray:
        try:
            return self.columns[column]
        except KeyError:
            raise LogError(f"{self.path}: no column '{column}'; columns: {', '.join(self.columns)}") from None

    def has(self, column: str) -> bool:
        return column in self.columns

    def every(self, step: int) -> LoggedTest:
        """Every ``step``-th sample (the last one kept), for fitting long quasi-static logs faster."""
        if step < 1:
            raise LogError(f"{self.path}: step must be a positive integer, got {step}")
        index = np.arange(0, self.time.size, step)
        if index[-1] != self.time.size - 1:
            index = np.append(index, self.time.size - 1)
        if index.size < MIN_SAMPLES:
            raise LogError(f"{self.path}: every {step}th sample leaves {index.size}; a log needs {MIN_SAMPLES}")
        return LoggedTest(self.path, {k: v[index] for k, v in self.columns.items()}, dict(self.metadata))


def check_column_name(name: str, origin: str) -> None:
    """Raise LogError unless ``name`` is a column of the log format in SI units."""
    if name in PLAIN or re.fullmatch(r"(strain|x_plus|x_minus)_\d+", name):
        return
    match = _COLUMN.match(name)
    known = sorted([f"{q}_{u}" for q, u in QUANTITY_UNITS.items()] + list(PLAIN))
    if match:
        quantity, unit = match.group("quantity"), match.group("unit")
        if quantity in QUANTITY_UNITS:
            if unit == QUANTITY_UNITS[quantity]:
                return
            raise LogError(f"{origin}: column '{name}' has unit '{unit}', but sma-opt logs are SI: "
                           f"use '{quantity}_{QUANTITY_UNITS[quantity]}' (convert the values, do not just rename)")
    close = difflib.get_close_matches(re.sub(r"_\d+$", "", name), known, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise LogError(f"{origin}: unknown column '{name}'{hint} (see docs/log_format.md)")


def validate_columns(columns: dict[str, np.ndarray], origin: str) -> dict[str, np.ndarray]:
    """Check names, finiteness, sample count and time; return float arrays."""
    if "time_s" not in columns:
        raise LogError(f"{origin}: missing column 'time_s'")
    out = {}
    length = None
    for name, values in columns.items():
        check_column_name(name, origin)
        try:
            array = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise LogError(f"{origin}: column '{name}' is not numeric") from None
        if length is None:
            length = array.size
        if array.size != length:
            raise LogError(f"{origin}: column '{name}' has {array.size} values, 'time_s' has {length}")
        bad = np.nonzero(~np.isfinite(array))[0]
        if bad.size:
            raise LogError(f"{origin}: column '{name}', line {bad[0] + 2}: value {array[bad[0]]} is not a finite number")
        _check_limits(name, array, origin)
        out[name] = array
    if length < MIN_SAMPLES:
        raise LogError(f"{origin}: {length} samples; a log needs at least {MIN_SAMPLES}")
    steps = np.diff(out["time_s"])
    if np.any(steps <= 0):
        row = int(np.nonzero(steps <= 0)[0][0]) + 1
        raise LogError(f"{origin}: column 'time_s', line {row + 2}: time {out['time_s'][row]} does not increase "
                       f"(previous {out['time_s'][row - 1]})")
    return out


def _check_limits(name: str, array: np.ndarray, origin: str) -> None:
    """Raise LogError at the first value of column ``name`` outside its quantity's :data:`COLUMN_LIMITS`."""
    quantity = re.sub(r"_\d+$", "", name)
    quantity = quantity if quantity in PLAIN else _COLUMN.match(name).group("quantity")
    if quantity not in COLUMN_LIMITS:
        return
    low, high, what = COLUMN_LIMITS[quantity]
    outside = (array <= low) if quantity == "temperature" else (array < low)
    outside |= array > high
    bad = np.nonzero(outside)[0]
    if bad.size:
        low_text = f"({low:g}" if quantity == "temperature" else f"[{low:g}"
        raise LogError(f"{origin}: column '{name}', line {bad[0] + 2}: value {array[bad[0]]:g} is outside the allowed "
                       f"range {low_text}, {high:g}] ({what})")


def _number_list(key: str, value: Any, origin: str) -> list[float]:
    if not isinstance(value, list) or not value:
        raise LogError(f"{origin}: metadata field '{key}' must be a non-empty list of numbers, got {value!r}")
    for i, item in enumerate(value):
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise LogError(f"{origin}: metadata field '{key}'[{i}] must be a finite number, got {item!r}")
    return [float(v) for v in value]


def validate_metadata(metadata: dict[str, Any], origin: str) -> dict[str, Any]:
    """Check a sidecar's fields (types, finiteness, physical ranges); LogError names ``origin`` and the field."""
    out = {}
    for key, value in metadata.items():
        if key not in METADATA_FIELDS:
            close = difflib.get_close_matches(key, METADATA_FIELDS, n=2)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise LogError(f"{origin}: unknown metadata field '{key}'{hint}")
        kind = METADATA_FIELDS[key]
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise LogError(f"{origin}: metadata field '{key}' must be a number, got {value!r}")
            limit = {"wire_diameter_m": MAX_WIRE_DIAMETER_M, "wire_length_m": MAX_WIRE_LENGTH_M}.get(key)
            if limit is not None and not 0 < value <= limit:
                raise LogError(f"{origin}: metadata field '{key}' must be positive and at most {limit:g} m, got {value:g}")
            if key == "stress_Pa" and not abs(value) <= MAX_STRESS_PA:
                raise LogError(f"{origin}: metadata field 'stress_Pa' = {value:g} Pa is outside the allowed range "
                               f"[{-MAX_STRESS_PA:g}, {MAX_STRESS_PA:g}] Pa (1.5 GPa is beyond any NiTi wire's strength)")
            value = float(value)
        elif key == "initial_state":
            value = _number_list(key, value, origin)
        elif not isinstance(value, kind):
            raise LogError(f"{origin}: metadata field '{key}' must be a {kind.__name__}, got {value!r}")
        out[key] = value
    return out


#: Separators a log is sometimes written with by mistake (the log format's is the comma).
_OTHER_SEPARATORS = {";": "semicolons", "\t": "tabs", "|": "bars", " ": "spaces"}


def check_csv_layout(path: Path) -> None:
    """Raise LogError naming ``path`` and the line unless it is comma-separated UTF-8 text whose header names each
    column once and whose every row has one field per column (pandas would otherwise read a row with an extra field
    as an index column and shift every value, or rename a repeated column ``time_s.1``)."""
    try:
        with path.open(encoding="utf-8-sig", newline="") as handle:
            rows = csv.reader(handle)
            header = next(rows, None)
            if header is None:
                raise LogError(f"{path}: empty file; a log starts with a header line of column names")
            names = [name.strip() for name in header]
            if len(names) == 1:
                used = [word for sep, word in _OTHER_SEPARATORS.items() if sep in names[0].strip()]
                if used:
                    raise LogError(f"{path}: line 1: the columns are separated by {used[0]}; a log is comma-separated "
                                   "(docs/log_format.md)")
            if "" in names:
                raise LogError(f"{path}: line 1: column {names.index('') + 1} has no name")
            repeated = sorted({name for name in names if names.count(name) > 1})
            if repeated:
                raise LogError(f"{path}: line 1: column '{repeated[0]}' appears {names.count(repeated[0])} times; "
                               "name each column once")
            for row in rows:
                if row and len(row) != len(names):
                    raise LogError(f"{path}: line {rows.line_num}: {len(row)} field{'' if len(row) == 1 else 's'}, but the header has {len(names)} "
                                   f"columns ({', '.join(names)})")
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except csv.Error as exc:
        raise LogError(f"{path}: not a CSV log ({exc})") from None


def read_log(path: str | os.PathLike[str]) -> LoggedTest:
    """Read ``path`` (CSV, log format) and its sidecar ``path.with_suffix('.json')`` if present."""
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise LogError(f"log '{path}' does not exist")
    check_csv_layout(path)
    try:
        frame = pd.read_csv(path, index_col=False, encoding="utf-8-sig")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise LogError(f"{path}: not a CSV log ({' '.join(str(exc).split())})") from None
    columns = {}
    for name in frame.columns:
        values = pd.to_numeric(frame[name], errors="coerce").to_numpy(dtype=float)
        bad = np.nonzero(np.isnan(values) & frame[name].notna().to_numpy())[0]
        if bad.size:
            raise LogError(f"{path}: column '{name}', line {bad[0] + 2}: '{frame[name].iloc[bad[0]]}' is not a number")
        columns[str(name).strip()] = values
    metadata = {}
    sidecar = path.with_suffix(".json")
    if sidecar.is_file():
        metadata = read_json(sidecar, LogError, "sidecar")
        if not isinstance(metadata, dict):
            raise LogError(f"{sidecar}: the sidecar must be a JSON object")
        metadata = validate_metadata(metadata, str(sidecar))
    return LoggedTest(str(path), validate_columns(columns, str(path)), metadata)


def write_log(test: LoggedTest, path: str | os.PathLike[str]) -> Path:
    """Write a log and its sidecar (atomically)."""
    import pandas as pd

    from sma_opt.atomic import write_json_atomic, write_text_atomic

    path = Path(path)
    write_text_atomic(pd.DataFrame(test.columns).to_csv(index=False, float_format="%.12g"), path)
    if test.metadata:
        write_json_atomic(test.metadata, path.with_suffix(".json"))
    return path


def read_flexinol_constant_stress(path: str | os.PathLike[str], heating_rate_K_per_s: float = 0.1) -> LoggedTest:
    """Convert a ``filtered_data_*MPa.txt`` file of shared/data/flexinol_constant_stress to a log.

    The file has ``Temperature Strain Stress`` (degrees C, strain referenced to the hot austenite
    length, MPa) and no time. A quasi-static ramp is assumed: time advances with the temperature
    path, ``dt = |dT| / heating_rate`` (0.1 K/s by default; the model is rate-insensitive at such
    rates, see the report), with a floor of 0.1 s per sample where the temperature stalls. The
    nominal stress (from the file name, else the median of the stress column) goes to the
    metadata; the measured stress stays a column.
    """
    path = Path(path)
    if not path.is_file():
        raise LogError(f"Flexinol data file '{path}' does not exist")
    if not heating_rate_K_per_s > 0:
        raise LogError(f"heating_rate_K_per_s must be positive, got {heating_rate_K_per_s}")
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise LogError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    header = lines[0].split() if lines else []
    if header != ["Temperature", "Strain", "Stress"]:
        raise LogError(f"{path}: expected the header 'Temperature Strain Stress', got {' '.join(header)!r}")
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        parts = line.split()
        if len(parts) != 3:
            raise LogError(f"{path}: line {number}: expected 3 values, got {len(parts)}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise LogError(f"{path}: line {number}: values {parts} are not numbers") from None
    data = np.array(rows)
    temperature = data[:, 0] + 273.15
    steps = np.maximum(np.abs(np.diff(temperature)) / heating_rate_K_per_s, 0.1)
    time = np.concatenate([[0.0], np.cumsum(steps)])
    match = re.search(r"(\d+(?:\.\d+)?)MPa", path.name)
    nominal = float(match.group(1)) * 1e6 if match else float(np.median(data[:, 2])) * 1e6
    columns = {"time_s": time, "temperature_K": temperature, "strain": data[:, 1], "stress_Pa": data[:, 2] * 1e6}
    metadata = {"system": "constant_stress", "stress_Pa": nominal, "wire_diameter_m": None,
                "source": f"{path.name} (maestrolab/calibrating, data/NiTi_flexinol; see the folder's README)",
                "notes": f"pseudo-time: quasi-static ramp at {heating_rate_K_per_s:g} K/s"}
    metadata = {k: v for k, v in metadata.items() if v is not None}
    return LoggedTest(str(path), validate_columns(columns, str(path)), validate_metadata(metadata, str(path)))


#: The fit models :func:`log_from_simulation` makes logs for, with the simulated system each needs.
SIMULATED_SYSTEMS = {"constant_stress": "single_wire", "single_spring": "single_spring", "opposing": "opposing"}
#: The columns a log of each fit model keeps from a simulation (inputs, measured outputs, and
#: what a rig could also log), in the log format's names.
_SIMULATED_COLUMNS = {
    "constant_stress": ("time_s", "temperature_K", "strain", "power_W", "stress_Pa"),
    "single_spring": ("time_s", "power_W", "resistance_ohm", "force_N", "displacement_m", "temperature_K"),
    "opposing": ("time_s", "power_W_1", "power_W_2", "resistance_ohm_1", "resistance_ohm_2", "force_N_1", "force_N_2",
                 "displacement_m", "temperature_K_1", "temperature_K_2"),
}


def log_from_simulation(result, model: str, start_segment: int = 0, times: np.ndarray | None = None,
                        modulus_austenite: float | None = None, path: str | None = None) -> LoggedTest:
    """A logged test of the fit model ``model`` from a simulation (:func:`sma_opt.simulate.simulate`).

    The log starts where segment ``start_segment`` of the protocol starts: its first sample is the
    last sample of the segment before (the state the simulator locks the system in), time reset
    to 0. The sidecar metadata are what the fit model needs (docs/log_format.md):

    ``constant_stress`` (from a ``single_wire`` run held at a constant stress)
        ``stress_Pa`` (the held stress; it must be constant over the log to 1 ppm) and
        ``initial_state`` ``[x+, x-]``; the ``strain`` column is referred to the hot austenite at
        that stress, ``strain - stress / E_A``, the constant-stress model's convention (pass
        ``modulus_austenite``, Pa); the input is the simulated ``temperature_K``.
    ``single_spring``
        ``stress_Pa`` (the pre-stress at locking) and ``initial_state`` ``[x+, x-, T]`` at locking.
    ``opposing``
        ``stress_Pa`` (the common pre-stress: both wires' stresses at locking must agree to 1 ppm)
        and ``initial_state``, both wires' ``[x+, x-, T]``.

    Parameters
    ----------
    result : SimulationResult
        The run.
    model : str
        The fit model: ``constant_stress``, ``single_spring`` or ``opposing``.
    start_segment : int
        Index (0-based) of the protocol segment where the log begins; for the locked systems, the
        first coupled segment (the lock).
    times : ndarray, optional
        The log's sample times (s from its start); the simulated columns are interpolated
        linearly onto them, so choose the simulation's sample rate such that they are on its grid
        (then the values are exact). Default: the simulation's own samples.
    modulus_austenite : float, optional
        E_A (Pa), needed for ``constant_stress``.
    path : str, optional
        The log's name (default ``<system>_simulated.csv``).

    Returns
    -------
    LoggedTest

    Raises
    ------
    LogError
        An unknown model, a run of another system, a segment out of range or that follows a state
        change (pre-treatment twinning), a stress that is not held constant, unequal opposing
        pre-stresses, or times outside the run.
    """
    if model not in SIMULATED_SYSTEMS:
        raise LogError(f"log_from_simulation: model must be one of {', '.join(SIMULATED_SYSTEMS)}, got '{model}'")
    origin = path or f"{model}_simulated.csv"
    if result.system != SIMULATED_SYSTEMS[model]:
        raise LogError(f"{origin}: the {model} model needs a '{SIMULATED_SYSTEMS[model]}' simulation, got '{result.system}'")
    segment = np.asarray(result["segment"])
    if not 0 <= start_segment <= int(segment.max()):
        raise LogError(f"{origin}: start_segment must lie in [0, {int(segment.max())}], got {start_segment}")
    n_wires = 2 if model == "opposing" else 1
    if start_segment > 0 and result.protocol.segments(n_wires)[start_segment - 1].end_transform is not None:
        raise LogError(f"{origin}: segment {start_segment - 1} ends with a state change (e.g. pre-treatment twinning), so "
                       f"its last sample is not the state segment {start_segment} starts from; start the log later")
    first = int(np.argmax(segment == start_segment))
    first = max(first - 1, 0) if start_segment > 0 else 0
    columns = {name: np.asarray(values, dtype=float)[first:] for name, values in result.columns.items()
               if name != "segment"}
    columns["time_s"] = columns["time_s"] - columns["time_s"][0]
    if model == "constant_stress":
        if modulus_austenite is None or not modulus_austenite > 0:
            raise LogError(f"{origin}: the constant_stress model needs modulus_austenite (Pa, > 0), got {modulus_austenite!r}")
        stress = columns["stress_Pa"]
        if np.ptp(stress) > 1e-6 * max(abs(float(stress[0])), 1.0):
            raise LogError(f"{origin}: the stress is not held constant from segment {start_segment} on "
                           f"({stress.min():.6g} to {stress.max():.6g} Pa); a constant_stress log needs one stress")
        metadata = {"stress_Pa": float(stress[0]), "initial_state": [float(columns["x_plus"][0]), float(columns["x_minus"][0])]}
        columns["strain"] = columns["strain"] - metadata["stress_Pa"] / modulus_austenite
    elif model == "single_spring":
        metadata = {"stress_Pa": float(columns["stress_Pa"][0]),
                    "initial_state": [float(columns[c][0]) for c in ("x_plus", "x_minus", "temperature_K")]}
    else:
        s1, s2 = float(columns["stress_Pa_1"][0]), float(columns["stress_Pa_2"][0])
        if abs(s1 - s2) > 1e-6 * max(abs(s1), abs(s2), 1.0):
            raise LogError(f"{origin}: the opposing model needs both wires at the same pre-stress at locking, got "
                           f"{s1:.6g} and {s2:.6g} Pa")
        metadata = {"stress_Pa": 0.5 * (s1 + s2),
                    "initial_state": [float(columns[f"{c}_{i}"][0]) for i in (1, 2)
                                      for c in ("x_plus", "x_minus", "temperature_K")]}
    metadata = {"system": model, **metadata, "parameters": result.parameters,
                "source": f"sma_opt.simulate (CVODES) of '{result.protocol.name}' from segment {start_segment}"}
    columns = {name: columns[name] for name in _SIMULATED_COLUMNS[model]}
    if times is not None:
        times = np.asarray(times, dtype=float)
        simulated = columns["time_s"]
        tolerance = 1e-9 * max(simulated[-1], 1.0)
        if times.ndim != 1 or times.size == 0 or times[0] < -tolerance or times[-1] > simulated[-1] + tolerance:
            raise LogError(f"{origin}: times must lie within the simulated [0, {simulated[-1]:g}] s")
        columns = {name: (times.copy() if name == "time_s" else np.interp(times, simulated, values))
                   for name, values in columns.items()}
    return LoggedTest(origin, validate_columns(columns, origin), validate_metadata(metadata, origin))
