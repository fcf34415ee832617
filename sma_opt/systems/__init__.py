"""Wire systems: a single wire, the single SMA-spring, the opposing pair, the three-wire nozzle joint."""

from __future__ import annotations

from sma_opt.errors import SmaOptError
from sma_opt.systems.base import MODES, WireSystem
from sma_opt.systems.nozzle import NozzleJoint
from sma_opt.systems.opposing import OpposingPair
from sma_opt.systems.single import SingleSpring, SingleWire

SYSTEMS: dict[str, type[WireSystem]] = {cls.name: cls for cls in (SingleWire, SingleSpring, OpposingPair, NozzleJoint)}


class UnknownSystemError(SmaOptError, KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


def system_class(name: str) -> type[WireSystem]:
    """The system class registered under ``name``."""
    try:
        return SYSTEMS[name]
    except KeyError:
        raise UnknownSystemError(f"unknown system '{name}'; available: {', '.join(SYSTEMS)}") from None


__all__ = ["MODES", "SYSTEMS", "NozzleJoint", "OpposingPair", "SingleSpring", "SingleWire", "WireSystem", "system_class"]
