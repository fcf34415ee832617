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


#: Systems defined outside this package (imported on first use: they build on this package).
LAZY_SYSTEMS: dict[str, str] = {"clamped_wire": "sma_opt.thermal.system:ClampedSingleWire"}


def system_names() -> list[str]:
    """Every system name, built-in and lazily registered."""
    return [*SYSTEMS, *LAZY_SYSTEMS]


def system_class(name: str) -> type[WireSystem]:
    """The system class registered under ``name``."""
    if name in SYSTEMS:
        return SYSTEMS[name]
    if name in LAZY_SYSTEMS:
        import importlib

        module, attribute = LAZY_SYSTEMS[name].split(":")
        return getattr(importlib.import_module(module), attribute)
    raise UnknownSystemError(f"unknown system '{name}'; available: {', '.join(system_names())}")


__all__ = ["MODES", "SYSTEMS", "NozzleJoint", "OpposingPair", "SingleSpring", "SingleWire", "WireSystem", "system_class", "system_names"]
