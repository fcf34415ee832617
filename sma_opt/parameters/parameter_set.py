"""Immutable parameter sets with units and provenance, loaded from JSON data files.

A data file looks like::

    {
      "name": "furst2012_opposing",
      "source": "Furst (2012), Tables 8 and 9",
      "description": "...",
      "parameters": {
        "modulus_austenite": {"value": 71.1e9, "unit": "Pa", "source": "Table 8, row E_A"},
        ...
      }
    }

Values are stored in SI, in the unit :data:`sma_opt.parameters.schema.SPECS`
gives for the key; a file whose unit disagrees is rejected, never converted.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

from sma_opt.atomic import write_json_atomic
from sma_opt.errors import ParameterFileError, ParameterRangeError, ParameterTypeError, UnknownParameterError
from sma_opt.parameters.schema import SPECS, ParameterSpec


@dataclass(frozen=True)
class Parameter:
    """One value with its SI unit and where it comes from.

    Attributes
    ----------
    value : float
        Value in the SI unit ``unit``.
    unit : str
        SI unit (as in the schema).
    source : str
        Table and row, or the text passage, the value comes from.
    note : str
        Why the value departs from the print, if it does (see docs/corrections.md).
    """

    value: float
    unit: str
    source: str
    note: str = ""


@dataclass(frozen=True)
class ParameterSet(Mapping[str, float]):
    """An immutable mapping ``key -> value (SI float)`` with units and sources.

    ``params["modulus_austenite"]`` gives the float in SI; :meth:`entry` gives
    the full :class:`Parameter`. :meth:`with_values` returns a changed copy,
    checked against each key's allowed range.
    """

    name: str
    source: str
    entries: Mapping[str, Parameter]
    description: str = ""
    provenance: Mapping[str, Any] = field(default_factory=dict)
    #: The file the set was read from ("" for a built-in set or one made in code), named in errors; not saved.
    origin: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        checked = {}
        for key, entry in self.entries.items():
            spec = _spec(key, where=self.where)
            if entry.unit != spec.unit:
                raise ParameterFileError(
                    f"parameter set '{self.name}': '{key}' has unit '{entry.unit}', "
                    f"expected the SI unit '{spec.unit}'"
                )
            value = spec.check(entry.value)  # a string or bool raises; an int is stored as its float
            checked[key] = entry if type(entry.value) is float else Parameter(value, entry.unit, entry.source, entry.note)
        object.__setattr__(self, "entries", MappingProxyType(checked))
        object.__setattr__(self, "provenance", MappingProxyType(dict(self.provenance)))

    # Mapping protocol -------------------------------------------------------
    def __getitem__(self, key: str) -> float:
        return self.entry(key).value

    def __iter__(self) -> Iterator[str]:
        return iter(self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def __hash__(self) -> int:
        return hash((self.name, tuple(sorted((k, e.value) for k, e in self.entries.items()))))

    # Access -------------------------------------------------------------------
    def entry(self, key: str) -> Parameter:
        """The :class:`Parameter` for ``key``; raises UnknownParameterError with suggestions."""
        try:
            return self.entries[key]
        except KeyError:
            raise UnknownParameterError(key, self.entries, where=self.where) from None

    @property
    def where(self) -> str:
        """The set as errors name it: ``parameter set 'NAME'``, and the file it came from if any."""
        return f"parameter set '{self.name}'" + (f" ({self.origin})" if self.origin else "")

    def require(self, *keys: str) -> None:
        """Raise UnknownParameterError naming the first of ``keys`` this set lacks."""
        for key in keys:
            self.entry(key)

    def with_values(self, source: str = "user", **values: float) -> ParameterSet:
        """A copy with some values replaced (SI units), each checked against its range.

        Keys must already exist in the set or in the schema; unknown keys raise
        UnknownParameterError with suggestions.
        """
        entries = dict(self.entries)
        for key, value in values.items():
            spec = _spec(key, where=self.where)
            entries[key] = Parameter(spec.check(value), spec.unit, source)
        return ParameterSet(self.name, self.source, entries, self.description, dict(self.provenance), self.origin)

    # Serialisation --------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict in the data-file format."""
        parameters = {}
        for key, entry in self.entries.items():
            item: dict[str, Any] = {"value": entry.value, "unit": entry.unit, "source": entry.source}
            if entry.note:
                item["note"] = entry.note
            parameters[key] = item
        out: dict[str, Any] = {"name": self.name, "source": self.source}
        if self.description:
            out["description"] = self.description
        if self.provenance:
            out["provenance"] = dict(self.provenance)
        out["parameters"] = parameters
        return out

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the set as JSON, atomically (temporary file, then rename)."""
        return write_json_atomic(self.to_dict(), path)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], origin: str = "<dict>") -> ParameterSet:
        """Build a set from the data-file dict; errors name ``origin`` and the key."""
        for required in ("name", "source", "parameters"):
            if required not in data:
                raise ParameterFileError(f"{origin}: missing top-level field '{required}'")
        raw = data["parameters"]
        if not isinstance(raw, Mapping) or not raw:
            raise ParameterFileError(f"{origin}: 'parameters' must be a non-empty object of key -> entry")
        entries = {}
        for key, item in raw.items():
            if not isinstance(item, Mapping) or not {"value", "unit", "source"} <= set(item):
                raise ParameterFileError(f"{origin}: parameter '{key}' needs 'value', 'unit' and 'source'")
            spec = _spec(key, where=origin)
            if str(item["unit"]) != spec.unit:
                raise ParameterFileError(f"{origin}: '{key}' has unit '{item['unit']}', expected the SI unit '{spec.unit}' "
                                         "(values are stored in SI, never converted)")
            try:
                value = spec.check(item["value"])
            except ParameterTypeError as exc:
                raise ParameterTypeError(f"{origin}: {exc}") from None
            except ParameterRangeError as exc:
                raise ParameterRangeError(f"{origin}: {exc}") from None
            entries[key] = Parameter(value, str(item["unit"]), str(item["source"]), str(item.get("note", "")))
        return cls(
            name=str(data["name"]),
            source=str(data["source"]),
            entries=entries,
            description=str(data.get("description", "")),
            provenance=dict(data.get("provenance", {})),
        )


class ParameterView(Mapping):
    """A parameter set with some values replaced by CasADi symbols (for fitting).

    Reads like the set it wraps (``view[key]``, ``require``, ``name``); the keys in
    ``symbols`` return their symbol instead of the stored float.
    """

    def __init__(self, base: ParameterSet, symbols: Mapping[str, Any]) -> None:
        for key in symbols:
            base.entry(key)  # raises UnknownParameterError with suggestions
        self._base = base
        self._symbols = dict(symbols)
        self.name = base.name

    def __getitem__(self, key: str):
        if key in self._symbols:
            return self._symbols[key]
        return self._base[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._base)

    def __len__(self) -> int:
        return len(self._base)

    def require(self, *keys: str) -> None:
        self._base.require(*keys)

    def entry(self, key: str) -> Parameter:
        return self._base.entry(key)

    @property
    def base(self) -> ParameterSet:
        """The wrapped set (its numeric values are the start values of a fit)."""
        return self._base


def _spec(key: str, where: str) -> ParameterSpec:
    try:
        return SPECS[key]
    except KeyError:
        raise UnknownParameterError(key, SPECS, where=where) from None


def _data_dir():
    return resources.files("sma_opt.parameters") / "data"


def available_sets() -> list[str]:
    """Names of the built-in parameter sets."""
    return sorted(p.name[: -len(".json")] for p in _data_dir().iterdir() if p.name.endswith(".json"))


def load_parameters(name_or_path: str | os.PathLike[str]) -> ParameterSet:
    """Load a built-in set by name, or a set file by path.

    Raises
    ------
    UnknownParameterError
        For an unknown built-in name (with close suggestions).
    ParameterFileError
        For a malformed file.
    """
    text_path = os.fspath(name_or_path)
    if not text_path.strip():
        raise ParameterFileError(f"the parameter set name is empty ({text_path!r}): give a built-in set name "
                                 "(sma-opt params list) or a .json file")
    path = Path(text_path)
    if path.suffix == ".json" or path.exists():
        if not path.is_file():
            raise ParameterFileError(f"parameter file '{path}' does not exist")
        origin = str(path)
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ParameterFileError(f"{origin}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
        except OSError as exc:
            raise ParameterFileError(f"{origin}: cannot be read ({exc.strerror or exc})") from None
    else:
        names = available_sets()
        if text_path not in names:
            raise UnknownParameterError(text_path, names, where="the built-in parameter sets")
        origin = f"built-in set '{text_path}'"
        text = (_data_dir() / f"{text_path}.json").read_text(encoding="utf-8")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParameterFileError(f"{origin}: not valid JSON ({exc})") from None
    except RecursionError:
        raise ParameterFileError(f"{origin}: JSON nested too deeply") from None
    if not isinstance(data, Mapping):
        raise ParameterFileError(f"{origin}: a parameter set is a JSON object with 'name', 'source' and 'parameters'")
    pset = ParameterSet.from_dict(data, origin=origin)
    return pset if origin.startswith("built-in") else replace(pset, origin=origin)
