"""The dissertation's resistance-to-displacement mappings (2.2.1.1), as objects that save and load.

:class:`LinearMapping` is eq. 2.44, ``delta = k R + delta_0``, valid between the power limits
found at calibration (outside them the resistance-strain curve hooks back and the map is not
one-to-one).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sma_opt.atomic import write_json_atomic
from sma_opt.errors import SmaOptError


class MappingError(SmaOptError, ValueError):
    """A mapping that cannot be built or read."""


def _read_mapping(path: str | os.PathLike[str]) -> dict:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise MappingError(f"cannot read mapping {path}: {exc}") from None
    if not isinstance(data, dict):
        raise MappingError(f"{path}: a mapping file holds a JSON object")
    return data


@dataclass(frozen=True)
class LinearMapping:
    """Eq. 2.44: displacement (m) from resistance (ohm), ``delta = slope R + offset``.

    Attributes
    ----------
    slope_m_per_ohm, offset_m : float
        The least-squares line.
    power_min_W, power_max_W : float
        The power range in which the map holds (the controller's limits, 2.2.1.1).
    displacement_min_m, displacement_max_m : float
        The displacement range seen at calibration (the sensor's full scale).
    source : str
        How the mapping was made.
    """

    slope_m_per_ohm: float
    offset_m: float
    power_min_W: float
    power_max_W: float
    displacement_min_m: float
    displacement_max_m: float
    source: str = ""

    def __post_init__(self) -> None:
        for name in ("slope_m_per_ohm", "offset_m", "power_min_W", "power_max_W", "displacement_min_m",
                     "displacement_max_m"):
            if not np.isfinite(getattr(self, name)):
                raise MappingError(f"LinearMapping.{name} must be finite, got {getattr(self, name)}")
        if not 0.0 <= self.power_min_W < self.power_max_W:
            raise MappingError(f"need 0 <= power_min_W < power_max_W, got {self.power_min_W} and {self.power_max_W}")

    def __call__(self, resistance_ohm):
        """Displacement (m) for a resistance (ohm) or an array of them."""
        return self.slope_m_per_ohm * np.asarray(resistance_ohm, dtype=float) + self.offset_m

    @property
    def full_scale_m(self) -> float:
        return self.displacement_max_m - self.displacement_min_m

    def save(self, path: str | os.PathLike[str]) -> Path:
        return write_json_atomic({"type": "linear", **asdict(self)}, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "LinearMapping":
        data = _read_mapping(path)
        if data.pop("type", None) != "linear":
            raise MappingError(f"{path}: not a linear mapping (field 'type' must be 'linear')")
        try:
            return cls(**data)
        except TypeError as exc:
            raise MappingError(f"{path}: {exc}") from None


class OpposingMapping:
    """The opposing pair's mapping (2.2.2.1, eq. 2.47 with the "convert" rule and the running average).

    Each wire has its own :class:`LinearMapping` of its resistance to the junction displacement.
    The estimate is the one of the wire powered in the previous control step (the wire whose power
    stands furthest above its minimum), averaged over the last ``window`` steps (4 in the text) to
    damp the chatter where the power switches sides. Call it with the measured resistances and the
    powers just applied; it keeps the running-average state, so use one per run.
    """

    def __init__(self, wire_1: LinearMapping, wire_2: LinearMapping, window: int = 4) -> None:
        if window < 1:
            raise MappingError(f"OpposingMapping.window must be at least 1, got {window}")
        self.wires = (wire_1, wire_2)
        self.window = window
        self._recent: list[float] = []

    @property
    def power_min_W(self) -> tuple[float, float]:
        return self.wires[0].power_min_W, self.wires[1].power_min_W

    def chosen_wire(self, powers) -> int:
        """0 or 1: the wire powered above its minimum the most in ``powers`` (W)."""
        excess = [float(p) - m.power_min_W for p, m in zip(np.atleast_1d(powers), self.wires)]
        return 0 if excess[0] >= excess[1] else 1

    def __call__(self, resistances, powers) -> float:
        wire = self.chosen_wire(powers)
        self._recent.append(float(self.wires[wire](np.atleast_1d(resistances)[wire])))
        if len(self._recent) > self.window:
            self._recent.pop(0)
        return float(np.mean(self._recent))

    def save(self, path: str | os.PathLike[str]) -> Path:
        return write_json_atomic({"type": "opposing", "window": self.window,
                                  "wires": [asdict(m) for m in self.wires]}, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "OpposingMapping":
        data = _read_mapping(path)
        if data.get("type") != "opposing" or len(data.get("wires", [])) != 2:
            raise MappingError(f"{path}: not an opposing-pair mapping (type 'opposing' with two wires)")
        return cls(*(LinearMapping(**w) for w in data["wires"]), window=int(data.get("window", 4)))


class NozzleMapping:
    """The nozzle's mapping (2.2.3.1): uncoupled (eq. 2.56) or power-coupled (eqs. 2.57-2.58), and the tip from it.

    Each actuator's :class:`LinearMapping` turns its resistance into its deflection ``delta_i``
    along its own axis, ``delta_i = k_i R_i + delta_0i``. Power-coupled, the slopes and offsets
    move with the other channels' powers: ``k = k_0 + S_k P`` and ``delta_0 = delta_00 + S_delta P``
    with zero diagonals (``slope_sensitivity`` in m/(ohm W), ``offset_sensitivity`` in m/W; the text
    words the coupling as "scaled by the resistance of the other actuators", but its equations and
    its calibration procedure use the powers, and so do we). Zero matrices (the default) are the
    uncoupled mapping. The tip is the superposition over the two most deflected actuators (the
    third, on the far side of the point, is taken as zero, as eqs. 2.49-2.51 do).
    """

    def __init__(self, channels: tuple[LinearMapping, LinearMapping, LinearMapping],
                 slope_sensitivity=None, offset_sensitivity=None) -> None:
        if len(channels) != 3:
            raise MappingError(f"NozzleMapping needs three channel mappings, got {len(channels)}")
        self.channels = tuple(channels)
        self.slope_sensitivity = self._matrix("slope_sensitivity", slope_sensitivity)
        self.offset_sensitivity = self._matrix("offset_sensitivity", offset_sensitivity)

    @staticmethod
    def _matrix(name: str, value) -> np.ndarray:
        matrix = np.zeros((3, 3)) if value is None else np.array(value, dtype=float)
        if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
            raise MappingError(f"NozzleMapping.{name} must be a finite 3x3 matrix, got {value!r}")
        if np.any(np.diag(matrix) != 0.0):
            raise MappingError(f"NozzleMapping.{name} must have a zero diagonal (a channel is not coupled to its own "
                               f"power, eqs. 2.57-2.58), got diagonal {np.diag(matrix)}")
        return matrix

    @property
    def coupled(self) -> bool:
        return bool(np.any(self.slope_sensitivity) or np.any(self.offset_sensitivity))

    def deltas(self, resistances, powers=None) -> np.ndarray:
        """Deflections (m) along the three actuator axes (eq. 2.56 with eqs. 2.57-2.58 at ``powers``, W)."""
        r = np.atleast_1d(np.asarray(resistances, dtype=float))
        p = np.zeros(3) if powers is None else np.atleast_1d(np.asarray(powers, dtype=float))
        if r.shape != (3,) or p.shape != (3,):
            raise MappingError(f"NozzleMapping needs three resistances and three powers, got {r.shape} and {p.shape}")
        slopes = np.array([m.slope_m_per_ohm for m in self.channels]) + self.slope_sensitivity @ p
        offsets = np.array([m.offset_m for m in self.channels]) + self.offset_sensitivity @ p
        return slopes * r + offsets

    def __call__(self, resistances, powers=None) -> np.ndarray:
        """Tip position [x, y] (m) in the nozzle frame; ``powers`` (W) are the ones just applied."""
        from sma_opt.sensing.nozzle_frame import deltas_to_xy

        deltas = self.deltas(resistances, powers)
        deltas[int(np.argmin(deltas))] = 0.0
        return deltas_to_xy(deltas)

    def save(self, path: str | os.PathLike[str]) -> Path:
        return write_json_atomic({"type": "nozzle", "channels": [asdict(m) for m in self.channels],
                                  "slope_sensitivity_m_per_ohm_W": self.slope_sensitivity.tolist(),
                                  "offset_sensitivity_m_per_W": self.offset_sensitivity.tolist()}, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> "NozzleMapping":
        data = _read_mapping(path)
        if data.get("type") != "nozzle" or len(data.get("channels", [])) != 3:
            raise MappingError(f"{path}: not a nozzle mapping (type 'nozzle' with three channels)")
        return cls(tuple(LinearMapping(**c) for c in data["channels"]), data.get("slope_sensitivity_m_per_ohm_W"),
                   data.get("offset_sensitivity_m_per_W"))
