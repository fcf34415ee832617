"""Finite-volume grids along a clamped wire, fine at the clamps where the thermal boundary layer sits."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sma_opt.errors import SmaOptError


class GridError(SmaOptError, ValueError):
    """A grid that cannot be built from the given sizes."""


@dataclass(frozen=True)
class HalfWireGrid:
    """Cells from the clamp (x = 0) to the wire's centre (x = L/2); the wire is symmetric about its centre.

    The first cell is ``first_cell_m`` wide, each next one ``growth`` times wider, up to
    ``max_cell_m``; the cells are then scaled uniformly so they fill exactly ``L/2``.

    Attributes
    ----------
    length_m : float
        Whole wire length L (m).
    widths : numpy.ndarray
        Cell widths (m), clamp first; they sum to L/2.
    """

    length_m: float
    widths: np.ndarray

    @classmethod
    def stretched(cls, length_m: float, first_cell_m: float = 5e-5, growth: float = 1.2,
                  max_cell_m: float = 4e-3) -> "HalfWireGrid":
        """A geometrically stretched grid (sizes in m); the defaults are the grid the convergence study chose."""
        if not length_m > 0:
            raise GridError(f"wire length must be positive (m), got {length_m}")
        if not 0 < first_cell_m <= max_cell_m:
            raise GridError(f"need 0 < first_cell_m <= max_cell_m, got {first_cell_m} and {max_cell_m}")
        if not 1.0 <= growth <= 2.0:
            raise GridError(f"growth must lie in [1, 2], got {growth}")
        half, widths, width = 0.5 * length_m, [], first_cell_m
        while sum(widths) < half:
            widths.append(width)
            width = min(width * growth, max_cell_m)
        widths = np.array(widths) * half / sum(widths)
        return cls(float(length_m), widths)

    @classmethod
    def uniform(cls, length_m: float, cells: int) -> "HalfWireGrid":
        """``cells`` equal cells on the half wire."""
        if cells < 1:
            raise GridError(f"need at least one cell, got {cells}")
        return cls(float(length_m), np.full(cells, 0.5 * length_m / cells))

    @property
    def cells(self) -> int:
        return int(self.widths.size)

    @property
    def centres(self) -> np.ndarray:
        """Cell centres (m from the clamp)."""
        return np.cumsum(self.widths) - 0.5 * self.widths

    @property
    def weights(self) -> np.ndarray:
        """Fraction of the whole wire each cell stands for (both halves): sums to 1."""
        return self.widths / (0.5 * self.length_m)
