"""A protocol: an ordered, printable list of steps, loadable from JSON."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sma_opt.errors import SmaOptError
from sma_opt.jsonfile import read_json
from sma_opt.protocols.steps import STEP_TYPES, Segment, Step


class ProtocolError(SmaOptError, ValueError):
    """A malformed protocol (file)."""


@dataclass(frozen=True)
class Protocol:
    """Steps run one after the other, each starting from the state the previous left."""

    steps: tuple[Step, ...]
    name: str = "protocol"

    def __post_init__(self) -> None:
        steps = tuple(self.steps)
        if not steps:
            raise ProtocolError("a protocol needs at least one step")
        for i, step in enumerate(steps):
            if not isinstance(step, Step):
                raise ProtocolError(f"protocol step {i + 1} is a {type(step).__name__}, not a Step")
        object.__setattr__(self, "steps", steps)

    def segments(self, n_wires: int) -> list[Segment]:
        return [segment for step in self.steps for segment in step.segments(n_wires)]

    def duration(self, n_wires: int) -> float:
        """Total duration (s) for a system of ``n_wires``."""
        return sum(segment.duration_s for segment in self.segments(n_wires))

    def __str__(self) -> str:
        lines = [f"{self.name}:"]
        lines += [f"  {i}. {step.describe()}" for i, step in enumerate(self.steps, 1)]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "steps": [step.to_dict() for step in self.steps]}

    @classmethod
    def from_dict(cls, data: dict[str, Any], origin: str = "<dict>") -> Protocol:
        if not isinstance(data, dict) or "steps" not in data:
            raise ProtocolError(f"{origin}: a protocol is an object with a 'steps' list")
        if not isinstance(data["steps"], list) or not data["steps"]:
            raise ProtocolError(f"{origin}: 'steps' must be a non-empty list of step objects, got {data['steps']!r:.60}")
        steps = []
        for i, raw in enumerate(data["steps"], 1):
            if not isinstance(raw, dict) or "step" not in raw:
                raise ProtocolError(f"{origin}: step {i} must be an object with a 'step' field naming its type")
            kind = raw["step"]
            if not isinstance(kind, str) or kind not in STEP_TYPES:
                raise ProtocolError(f"{origin}: step {i} has unknown type {kind!r}; known: {', '.join(STEP_TYPES)}")
            try:
                fields = {k: _tuples(v) for k, v in raw.items() if k != "step"}
                steps.append(STEP_TYPES[kind](**fields))
            except TypeError as exc:
                raise ProtocolError(f"{origin}: step {i} ({kind}): {exc}") from None
            except ValueError as exc:
                raise ProtocolError(f"{origin}: step {i} ({kind}): {exc}") from None
        return cls(tuple(steps), str(data.get("name", Path(origin).stem if origin != "<dict>" else "protocol")))

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> Protocol:
        return cls.from_dict(read_json(path, ProtocolError, "protocol file"), origin=str(path))


def _tuples(value: Any) -> Any:
    """JSON lists as (nested) tuples, the steps' field type; other values unchanged (the step checks them)."""
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def protocol(*steps: Step, name: str = "protocol") -> Protocol:
    """Shorthand: ``protocol(PreTreatment(0.6), PreStress(150e6), TrianglePower(0.4, 0.1))``."""
    return Protocol(tuple(steps), name)


