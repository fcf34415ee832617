"""The exception hierarchy of sma-opt: every error names the field at fault."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class SmaOptError(Exception):
    """Base class of all sma-opt errors."""


class UnknownParameterError(SmaOptError, KeyError):
    """A parameter name that the set (or sma-opt) does not know."""

    def __init__(self, key: str, known: Iterable[str], where: str = "parameter set") -> None:
        known = sorted(known)
        close = difflib.get_close_matches(key, known, n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        self.key = key
        self.suggestions = close
        super().__init__(f"unknown parameter '{key}' in {where}{hint}")

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class ParameterRangeError(SmaOptError, ValueError):
    """A parameter value outside its allowed range."""


class ParameterFileError(SmaOptError, ValueError):
    """A malformed parameter-set data file."""


class ParameterTypeError(SmaOptError, TypeError):
    """A parameter value that is not a number (a string such as "25um", a bool, null)."""


class MissingParameterError(UnknownParameterError):
    """Keys a system needs that a parameter set lacks: all of them, named in the message (``missing``)."""

    def __init__(self, message: str, missing: Iterable[str]) -> None:
        self.missing = tuple(missing)
        self.key = self.missing[0] if self.missing else ""
        self.suggestions = []
        KeyError.__init__(self, message)
