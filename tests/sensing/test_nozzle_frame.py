"""Nozzle coordinate frames (2.2.3.1, eq. 2.49-2.55 as corrected)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sma_opt.sensing.nozzle_frame import AXES, deltas_to_xy, frame_from_calibration_lines, sector, xy_to_deltas


def test_forward_transform_is_eq_2_49_to_2_51():
    s3 = math.sqrt(3.0)
    printed = {0: np.array([[0, s3 / 2, 0], [1, -0.5, 0]]), 1: np.array([[0, s3 / 2, -s3 / 2], [0, -0.5, -0.5]]),
               2: np.array([[0, 0, -s3 / 2], [1, 0, -0.5]])}
    rng = np.random.default_rng(0)
    for k, matrix in printed.items():
        d = rng.uniform(0, 1e-3, 3)
        d[(k + 2) % 3] = 0.0  # the far actuator is off in each printed sector form
        assert deltas_to_xy(d) == pytest.approx(matrix @ d, abs=1e-15)


@pytest.mark.parametrize("phi_deg", [1, 30, 60, 90, 119, 121, 180, 239, 241, 300, 359])
def test_inverse_round_trip_with_two_non_negative_deflections(phi_deg):
    r = 0.8e-3
    x, y = r * math.sin(math.radians(phi_deg)), r * math.cos(math.radians(phi_deg))
    d = xy_to_deltas(x, y)
    assert deltas_to_xy(d) == pytest.approx([x, y], abs=1e-15)
    assert np.all(d >= -1e-15) and np.count_nonzero(np.abs(d) > 1e-15) <= 2
    assert sector(x, y) == phi_deg // 120


def test_points_on_an_axis_move_one_actuator():
    for i, axis in enumerate(AXES):
        d = xy_to_deltas(*(0.5e-3 * axis))
        expected = np.zeros(3)
        expected[i] = 0.5e-3
        assert d == pytest.approx(expected, abs=1e-15)


def test_the_printed_inverse_does_not_round_trip():
    """Eq. 2.53 as printed (2 sqrt3/2) and eq. 2.54 as printed (+sqrt3/3 x for d3) miss the point."""
    s3 = math.sqrt(3.0)
    x, y = 0.3e-3, 0.4e-3  # sector 1-2
    printed_253 = np.array([s3 / 3 * x + y, 2 * s3 / 2 * x, 0.0])
    assert abs(deltas_to_xy(printed_253)[0] - x) > 0.1e-3
    x, y = 0.2e-3, -0.5e-3  # sector 2-3
    printed_254 = np.array([0.0, s3 / 3 * x - y, s3 / 3 * x - y])
    assert abs(deltas_to_xy(printed_254)[0] - x) > 0.1e-3


def test_camera_centring_recovers_centre_and_rotation():
    centre, theta = np.array([0.16, 1.64]), math.radians(-133.8 + 180)  # the text's example, mod 180 degrees
    lines = []
    for axis in AXES:
        c, s = math.cos(theta), math.sin(theta)
        direction = np.array([c * axis[0] + s * axis[1], -s * axis[0] + c * axis[1]])  # rotated clockwise by theta
        slope = direction[1] / direction[0]
        lines.append((slope, centre[1] - slope * centre[0]))
    found_centre, found_angle = frame_from_calibration_lines(lines)
    assert found_centre == pytest.approx(centre, abs=1e-12)
    assert math.remainder(found_angle - theta, math.pi) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="parallel"):
        frame_from_calibration_lines([(1.0, 0.0), (1.0, 1.0), (0.0, 0.0)])
