"""The nozzle's coordinate frames (2.2.3.1): actuator deflections [d1, d2, d3] against the camera's [x, y].

Actuator ``i`` bends the tip along its own axis, the unit vector ``e_i`` at the angle ``phi_i`` from
the y axis counted clockwise: ``phi = 0, 2 pi/3, 4 pi/3`` (eq. 2.49-2.51: ``e1 = (0, 1)``,
``e2 = (sqrt3/2, -1/2)``, ``e3 = (-sqrt3/2, -1/2)``). The tip position is the superposition
``[x, y] = sum_i d_i e_i`` (eq. 2.49-2.51 are this sum with the far actuator's d = 0).

The inverse over-constrains the three deflections; as 2.2.3.1 does, a point is reached with the
two actuators whose axes bound its 120-degree sector, the third at zero. The printed inverse
(eq. 2.52-2.55) has three slips, corrected here and in docs/corrections.md: the sectors are
``[0, 2pi/3), [2pi/3, 4pi/3), [4pi/3, 2pi)`` (printed ``[0, pi/3), [pi/3, 2pi/3), [2pi/3, 2pi)``,
which cannot cover three 120-degree sectors), eq. 2.53's ``d2 = 2 sqrt3/3 x`` (printed
``2 sqrt3/2``), and eq. 2.54's ``d3 = -sqrt3/3 x - y`` (printed ``+sqrt3/3 x - y``). Each follows
from solving ``[x, y] = d_a e_a + d_b e_b`` and is tested by the round trip.
"""

from __future__ import annotations

import math

import numpy as np

#: Actuator axes as unit vectors in the camera frame (x, y), actuator 1 along +y.
AXES = np.array([[math.sin(phi), math.cos(phi)] for phi in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)])


def deltas_to_xy(deltas) -> np.ndarray:
    """Tip position [x, y] (m) from the three actuator deflections (m): eq. 2.49-2.51 as one sum."""
    deltas = np.asarray(deltas, dtype=float)
    if deltas.shape[-1] != 3:
        raise ValueError(f"deltas must have 3 components (one per actuator), got shape {deltas.shape}")
    return deltas @ AXES


def sector(x: float, y: float) -> int:
    """0, 1 or 2: the pair of actuators (1-2, 2-3, 3-1) whose axes bound the point (eq. 2.52, corrected)."""
    phi = math.atan2(x, y) % (2 * math.pi)  # clockwise from +y
    return min(int(phi // (2 * math.pi / 3)), 2)


def xy_to_deltas(x: float, y: float) -> np.ndarray:
    """The two adjacent actuators' deflections (m) that reach [x, y]; the third is 0 (eq. 2.53-2.55, corrected)."""
    s3 = math.sqrt(3.0)
    k = sector(x, y)
    if k == 0:  # between actuators 1 and 2, eq. 2.53
        return np.array([s3 / 3 * x + y, 2 * s3 / 3 * x, 0.0])
    if k == 1:  # between 2 and 3, eq. 2.54
        return np.array([0.0, s3 / 3 * x - y, -s3 / 3 * x - y])
    return np.array([-s3 / 3 * x + y, 0.0, -2 * s3 / 3 * x])  # between 3 and 1, eq. 2.55


def frame_from_calibration_lines(lines: list[tuple[float, float]]) -> tuple[np.ndarray, float]:
    """Camera centring (2.2.3.1, steps 6-8) from the three fitted lines ``y = slope x + intercept``.

    Returns the centre (mean of the three pairwise intersections, camera units) and the angle
    (rad) of actuator 1's line against the camera's y axis (the rotation that aligns the frames).
    """
    if len(lines) != 3:
        raise ValueError(f"need the three actuators' lines, got {len(lines)}")
    points = []
    for i in range(3):
        (m1, c1), (m2, c2) = lines[i], lines[(i + 1) % 3]
        if math.isclose(m1, m2):
            raise ValueError(f"the lines of actuators {i + 1} and {(i + 1) % 3 + 1} are parallel: no centre")
        x = (c2 - c1) / (m1 - m2)
        points.append((x, m1 * x + c1))
    centre = np.mean(points, axis=0)
    slope = lines[0][0]
    angle = math.atan2(1.0, slope)  # direction (1, slope) measured from +y, clockwise positive
    return centre, angle
