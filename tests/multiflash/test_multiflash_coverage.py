"""The coverage picture and report (server.multiflash._coverage)."""

import numpy as np
import pytest

from server.multiflash import _coverage
from server.material.geometry import texel_points


def _setup():
    seen = np.zeros((3, 40, 50), np.float32)
    seen[0] = 1.0
    seen[1, :, :30] = 1.0
    seen[2, :20] = 0.5
    points = texel_points((40, 50), 0.01)
    eyes = np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 0.9], [0.0, -0.6, 0.8]])
    return seen, points, eyes, eyes.copy()


def test_counts_and_report():
    seen, points, eyes, lights = _setup()
    counts = _coverage.coverage_counts(seen)
    assert counts[0, 0] == 3 and counts[39, 49] == 1 and counts[30, 10] == 2
    report = _coverage.coverage_report(seen, points, eyes, lights)
    assert report["seen_by_at_least"] == {"1": 1.0, "2": pytest.approx(0.5 + 0.5 * 0.6, abs=1e-4),
                                          "3": pytest.approx(0.5 * 0.6, abs=1e-4)}
    assert 30.0 < report["half_vector_spread_deg"] < 60.0      # the head-on photo against the two tilted ones


def test_half_vectors_of_a_flash_at_the_camera_point_at_the_camera():
    seen, points, eyes, lights = _setup()
    angles = _coverage.half_vector_angles(points, eyes, lights, seen, samples=5)
    assert [len(a) for a in angles] == [25, 15, 10]
    tilted = angles[1]
    assert np.all(np.abs(tilted[:, 1]) < 0.5)                  # toward +x, where the camera is
    x = np.linspace(-0.245, 0.045, 3)                          # the texels it sees, left of the camera
    expected = np.degrees(np.arctan2(0.5 - x, 0.9))
    assert expected.min() - 1 < np.median(tilted[:, 0]) < expected.max() + 1


def test_picture_is_two_display_panels():
    seen, points, eyes, lights = _setup()
    picture = _coverage.coverage_picture(seen, points, eyes, lights)
    assert picture.shape == (_coverage.PANEL, 2 * _coverage.PANEL, 3) and picture.dtype == np.float32
    assert 0.0 <= picture.min() and picture.max() <= 1.0
    assert picture[:, _coverage.PANEL:].std() > 0.02           # the polar plot has rings and dots
