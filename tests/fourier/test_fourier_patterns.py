"""Patterns: the 37 frequencies, four non-negative parts, timed binary frames, recombination and ambient cancellation."""

import doctest
import importlib

import numpy as np
import pytest

from server.fourier import patterns
from server.fourier.patterns import (FREQUENCIES, binary_frames, on_counts, pattern_coordinates, pattern_parts,
                                     recombine, window, window_sigma)

MONITOR = (27, 48)   # rows, cols: a tiny 16:9 monitor


@pytest.mark.parametrize("name", ["server.fourier", "server.fourier.patterns", "server.fourier.rig",
                                  "server.fourier._samples"])
def test_doctests(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


def test_frequency_set_of_the_thesis():
    assert FREQUENCIES.shape == (37, 2)
    assert tuple(FREQUENCIES[0]) == (0, 0)
    assert len({tuple(f) for f in FREQUENCIES}) == 37
    for direction in patterns.DIRECTIONS:
        d = np.asarray(direction, float)
        along = [f for f in FREQUENCIES[1:] if abs(f[0] * d[1] - f[1] * d[0]) < 1e-12 and f @ d > 0]
        assert sorted(float(f @ d / (d @ d)) for f in along) == list(patterns.AXIS_STEPS)


def test_parts_are_displayable_and_sum_to_the_window():
    x = pattern_coordinates(MONITOR)
    w = window(x, sigma=window_sigma(MONITOR))
    for omega in FREQUENCIES:
        parts = pattern_parts(omega, MONITOR)
        assert parts.dtype == np.float32 and parts.shape == (4,) + MONITOR
        assert parts.min() >= 0 and parts.max() <= 1
        np.testing.assert_allclose(parts[0] + parts[1], w, atol=1e-6)
        np.testing.assert_allclose(parts[2] + parts[3], w, atol=1e-6)


def test_pattern_coordinates_span_the_monitor():
    x = pattern_coordinates(MONITOR)
    assert np.isclose(x[0, 0, 0] - np.pi / MONITOR[1], -np.pi)
    assert np.isclose(x[0, -1, 0] + np.pi / MONITOR[1], np.pi)
    assert np.isclose(x[0, 0, 1] + np.pi / MONITOR[1], np.pi * MONITOR[0] / MONITOR[1])   # row 0 is the top
    sigma = window_sigma(MONITOR)
    assert np.allclose(sigma, [np.pi / 3, np.pi * MONITOR[0] / MONITOR[1] / 3])


def _linear_camera(part, n_frames, rng, *, gain, ambient, noise=0.0):
    """A linear camera watching the monitor directly: it integrates the binary frames of one exposure."""
    counts = on_counts(part, n_frames, rng=rng)
    exposure = sum(frame.astype(np.float64) / 255.0 for frame in binary_frames(counts, n_frames)) / n_frames
    return gain * exposure + ambient + noise * rng.standard_normal(part.shape)


@pytest.mark.parametrize("omega", [(4, 0), (0, 3), (10, 10), (20, -20), (0, 0)])
def test_captured_parts_recombine_to_the_windowed_wave(omega):
    rng = np.random.default_rng(7)
    n_frames, gain = 60, 0.8
    x = pattern_coordinates(MONITOR)
    wave = window(x, sigma=window_sigma(MONITOR)) * np.exp(-1j * (x @ np.asarray(omega, float)))
    photos = np.stack([_linear_camera(p, n_frames, rng, gain=gain, ambient=0.0) for p in pattern_parts(omega, MONITOR)])
    z = recombine(photos)
    # each part's timing error is below one frame; the dither makes it unbiased
    assert np.max(np.abs(z - gain * wave)) <= 2 * gain / n_frames * np.sqrt(2) + 1e-9
    assert abs(np.mean(z - gain * wave)) < 0.2 * gain / n_frames


def test_ambient_light_cancels():
    omega = (6, 0)
    parts = pattern_parts(omega, MONITOR)
    ambient = 0.37 + 0.1 * np.random.default_rng(3).random(MONITOR)   # constant in time, not in space
    lit = np.stack([_linear_camera(p, 30, np.random.default_rng(k), gain=1.0, ambient=ambient)
                    for k, p in enumerate(parts)])
    dark = np.stack([_linear_camera(p, 30, np.random.default_rng(k), gain=1.0, ambient=0.0)
                     for k, p in enumerate(parts)])
    np.testing.assert_allclose(recombine(lit), recombine(dark), atol=1e-12)


def test_on_counts_is_exact_for_representable_levels():
    part = np.array([[0.0, 0.25, 0.5, 1.0]])
    counts = on_counts(part, 4, rng=0)
    np.testing.assert_array_equal(counts, [[0, 1, 2, 4]])
    frames = list(binary_frames(counts, 4))
    assert len(frames) == 4 and all(f.dtype == np.uint8 for f in frames)
    np.testing.assert_array_equal(sum(f // 255 for f in frames), counts)


@pytest.mark.parametrize("kwargs, match", [
    ({"part": np.full((2, 2), 1.5), "n_frames": 10}, "grey levels"),
    ({"part": np.zeros(4), "n_frames": 10}, "part must be"),
    ({"part": np.zeros((2, 2)), "n_frames": 0}, "n_frames"),
])
def test_on_counts_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        on_counts(**kwargs)


def test_bad_pattern_arguments():
    with pytest.raises(ValueError, match="frequency"):
        pattern_parts((1, 2, 3), MONITOR)
    with pytest.raises(ValueError, match="shape"):
        pattern_parts((1, 0), (0, 5))
    with pytest.raises(ValueError, match="4 entries"):
        recombine(np.zeros((3, 2, 2)))
    with pytest.raises(ValueError, match="fraction"):
        window_sigma(MONITOR, fraction=0)
