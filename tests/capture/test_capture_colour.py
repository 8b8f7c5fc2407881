import doctest

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import server.capture
from server.capture import _align, _checks, _colour, _decode, _errors, _exif, _photo
from server.capture import linear_to_srgb, luminance, srgb_to_linear


@pytest.mark.parametrize("module", [server.capture, _align, _checks, _colour, _decode, _errors, _exif, _photo])
def test_doctests(module):
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


@pytest.mark.parametrize(
    "encoded, linear",
    [(0.0, 0.0), (1.0, 1.0), (0.04045, 0.0031308), (0.5, 0.21404114), (0.2, 0.03310477), (0.8, 0.60382734)],
)
def test_known_values(encoded, linear):
    assert_allclose(srgb_to_linear(np.float32(encoded)), linear, rtol=2e-6, atol=1e-7)
    assert_allclose(linear_to_srgb(np.float32(linear)), encoded, rtol=2e-6, atol=1e-6)


def test_known_values_18_percent_grey():
    assert_allclose(linear_to_srgb(np.float64(0.18)), 0.46135613, rtol=1e-6)


def test_float_round_trip():
    v = np.linspace(0, 1, 100001, dtype=np.float32)
    assert np.abs(linear_to_srgb(srgb_to_linear(v)) - v).max() < 1e-6
    assert np.abs(srgb_to_linear(linear_to_srgb(v)) - v).max() < 1e-6


def test_uint8_round_trip_is_exact():
    codes = np.arange(256, dtype=np.uint8)
    back = np.round(linear_to_srgb(srgb_to_linear(codes)) * 255).astype(np.uint8)
    assert_array_equal(back, codes)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_integer_tables_match_formula(dtype):
    codes = np.arange(np.iinfo(dtype).max + 1, dtype=np.int64).astype(dtype)
    expected = srgb_to_linear(codes.astype(np.float64) / np.iinfo(dtype).max)
    assert_allclose(srgb_to_linear(codes), expected, rtol=1e-6, atol=1e-8)


def test_linear_codes_encode_like_floats():
    codes = np.arange(256, dtype=np.uint8)
    assert_allclose(linear_to_srgb(codes), linear_to_srgb(codes / 255.0), atol=1e-7)


def test_monotonic_and_continuous_at_breakpoint():
    v = np.linspace(0, 1, 4097)
    assert np.all(np.diff(srgb_to_linear(v)) > 0)
    assert np.all(np.diff(linear_to_srgb(v)) > 0)
    below, above = srgb_to_linear(np.array([0.04045 - 1e-7, 0.04045 + 1e-7]))
    assert abs(above - below) < 1e-7


def test_shape_and_dtype_kept():
    image = np.random.default_rng(0).random((4, 5, 3))
    for f in (srgb_to_linear, linear_to_srgb):
        out = f(image)
        assert out.shape == image.shape and out.dtype == np.float32


def test_out_of_range_is_clipped():
    assert_array_equal(srgb_to_linear(np.array([-0.5, 1.5])), [0.0, 1.0])
    assert_array_equal(linear_to_srgb(np.array([-0.5, 1.5])), [0.0, 1.0])


@pytest.mark.parametrize("bad", [np.array([True, False]), np.array(["a"]), np.array([1, 2], dtype=np.int32)])
def test_rejects_non_image_dtypes(bad):
    with pytest.raises(ValueError, match="encoded"):
        srgb_to_linear(bad)
    with pytest.raises(ValueError, match="linear"):
        linear_to_srgb(bad)


def test_luminance():
    assert_allclose(luminance(np.array([[1.0, 1.0, 1.0]])), [1.0], rtol=1e-6)
    assert_allclose(luminance(np.eye(3)), [0.2126, 0.7152, 0.0722], rtol=1e-6)
    with pytest.raises(ValueError, match="linear"):
        luminance(np.zeros((2, 2)))
