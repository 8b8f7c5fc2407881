"""Clipped and dark pixels and the flash highlight (server.capture._masks), shared by every method."""

import doctest

import numpy as np
import pytest

from server.capture import (CLIP_LEVEL, Highlight, clipped_mask, dark_mask, find_highlight, luminance,
                            off_centre_distance)
from server.capture import _masks


def test_doctests():
    assert doctest.testmod(_masks).failed == 0


@pytest.fixture
def image():
    rng = np.random.default_rng(4)
    return rng.uniform(0.0, 1.0, (24, 32, 3)).astype(np.float32)


def test_clipped_per_value_and_per_pixel(image):
    assert clipped_mask(image).shape == image.shape
    np.testing.assert_array_equal(clipped_mask(image, 0.9), image >= 0.9)
    per_pixel = clipped_mask(image, 0.9, axis=-1)
    np.testing.assert_array_equal(per_pixel, image.max(axis=2) >= 0.9)
    np.testing.assert_array_equal(~per_pixel, np.all(image < 0.9, axis=-1))
    assert clipped_mask(image, 0.9, axis=(0, 2)).shape == (32,)


def test_clip_level_is_compared_in_the_image_dtype():
    level = np.float32(CLIP_LEVEL)                      # 0.98 rounded to float32 is just above 0.98
    below = np.nextafter(level, np.float32(0))
    assert clipped_mask(np.array([level, below]), CLIP_LEVEL).tolist() == [True, False]


def test_one_clip_level_per_tile():
    tiles = np.full((3, 2, 2, 3), 0.5, np.float32)
    levels = np.array([0.4, 0.5, 0.6]).reshape(-1, 1, 1, 1)
    assert clipped_mask(tiles, levels, axis=-1).all(axis=(1, 2)).tolist() == [True, True, False]


def test_dark_per_value_and_per_pixel(image):
    np.testing.assert_array_equal(dark_mask(image, 0.1), image <= 0.1)
    np.testing.assert_array_equal(~dark_mask(image, 0.1, axis=-1), np.all(image > 0.1, axis=-1))
    assert dark_mask(np.zeros((2, 2)), 0.0).all()


def test_nan_values_are_neither_clipped_nor_dark():
    values = np.array([np.nan, 1.0, 0.0])
    assert clipped_mask(values).tolist() == [False, True, False]
    assert dark_mask(values, 0.0).tolist() == [False, False, True]


@pytest.mark.parametrize("mask", [clipped_mask, dark_mask])
def test_nan_level_is_refused(mask):
    with pytest.raises(ValueError, match="level"):
        mask(np.zeros(3), np.nan)


def spot(shape=(48, 64), centre=(30.0, 12.0), width=6.0, floor=0.1):
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    return (floor + np.exp(-((rows - centre[0]) ** 2 + (cols - centre[1]) ** 2) / (2 * width ** 2))).astype(
        np.float32)


def test_highlight_peak_and_contrast():
    found = find_highlight(spot(), sigma=0.02)
    assert isinstance(found, Highlight) and found.peak == (30, 12)
    assert found.level > found.background > 0
    assert found.contrast == pytest.approx(np.log(found.level / found.background))


def test_evenly_lit_image_has_no_contrast():
    assert find_highlight(np.full((16, 16), 0.3, np.float32)).contrast == pytest.approx(0.0, abs=1e-6)
    black = find_highlight(np.zeros((16, 16), np.float32))
    assert black.contrast == 0.0 and black.background == 0.0


def test_highlight_only_among_valid_pixels():
    image = spot()
    valid = np.ones(image.shape, bool)
    valid[:, :32] = False                               # the spot's half left out
    found = find_highlight(image, sigma=0.02, valid=valid)
    assert found.peak[1] >= 32 and found.level < find_highlight(image, sigma=0.02).level


def test_percentiles_ignore_a_few_bright_pixels():
    image = np.full((64, 64), 0.2, np.float32)
    image[5, 5] = 1000.0                                # one hot pixel
    assert find_highlight(image, sigma=0.01).contrast > 1.0
    assert find_highlight(image, sigma=0.01, percentiles=(10, 99)).contrast < 0.01


def test_highlight_of_a_photo_luminance():
    photo = np.repeat(spot()[..., None], 3, axis=2) * np.float32([1.0, 0.8, 0.6])
    assert find_highlight(luminance(photo), sigma=0.02).peak == (30, 12)


@pytest.mark.parametrize("kwargs, match", [
    ({"image": np.zeros((4, 4, 3))}, "2-D"),
    ({"sigma": 0.0}, "sigma"),
    ({"valid": np.ones((3, 3), bool)}, "shape"),
    ({"valid": np.zeros((8, 8), bool)}, "at least one"),
    ({"percentiles": (10, 101)}, "percentiles"),
])
def test_find_highlight_refuses(kwargs, match):
    kwargs = {"image": np.ones((8, 8)), **kwargs}
    with pytest.raises(ValueError, match=match):
        find_highlight(kwargs.pop("image"), **kwargs)


def test_off_centre_distance():
    assert off_centre_distance((0, 0), (5, 9)) == 1.0
    assert off_centre_distance((4, 8), (5, 9)) == 1.0
    assert off_centre_distance((2, 4), (5, 9)) == 0.0
    assert off_centre_distance((2, 0), (5, 9)) == pytest.approx(4 / np.hypot(2, 4))
    assert off_centre_distance((0, 0), (1, 1)) == 0.0
