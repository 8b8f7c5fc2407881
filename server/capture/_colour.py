"""The sRGB transfer curve: the project's one home for it.

Images inside the project are float32 linear RGB in [0, 1]. Phone JPEGs and
8-bit colour outputs are sRGB-encoded with the piecewise curve of
IEC 61966-2-1:1999, whose breakpoints are 0.04045 (encoded) and 0.0031308
(linear):

.. math::

    L = \\begin{cases} V / 12.92 & V \\le 0.04045 \\\\
        \\left(\\frac{V + 0.055}{1.055}\\right)^{2.4} & V > 0.04045 \\end{cases}

Integer inputs are read as encoded code values: uint8 over 255 and uint16
over 65535. Float inputs are taken as values in [0, 1]; anything outside is
clipped to that range. Results are float32.

Examples
--------
>>> import numpy as np
>>> print(srgb_to_linear(np.array([0, 128, 255], dtype=np.uint8)).round(4))
[0.     0.2159 1.    ]
>>> print(linear_to_srgb(np.array([0.0, 0.0031308, 0.18, 1.0])).round(6))
[0.       0.04045  0.461356 1.      ]
>>> v = np.linspace(0, 1, 11, dtype=np.float32)
>>> bool(np.abs(linear_to_srgb(srgb_to_linear(v)) - v).max() < 1e-6)
True
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["srgb_to_linear", "linear_to_srgb", "luminance"]

REC709_LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
"""Relative luminance weights of linear sRGB / Rec. 709 primaries."""


def _decode(v):
    """sRGB-encoded values in [0, 1] -> linear, in v's float dtype."""
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _encode(v):
    """Linear values in [0, 1] -> sRGB-encoded, in v's float dtype.

    ``1 + 1.055 (v^(1/2.4) - 1)`` is ``1.055 v^(1/2.4) - 0.055`` written so
    that 1 maps to exactly 1 in float32.
    """
    return np.where(v <= 0.0031308, v * 12.92, 1.0 + 1.055 * (v ** (1.0 / 2.4) - 1.0))


@functools.cache
def _decode_table(bits):
    """Linear value of every code of a ``bits``-bit encoding, computed in float64."""
    codes = np.arange(2**bits, dtype=np.float64) / (2**bits - 1)
    table = _decode(codes).astype(np.float32)
    table.setflags(write=False)
    return table


def _as_unit_float(values, name):
    values = np.asarray(values)
    if values.dtype.kind == "b" or values.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be a numeric array, got dtype {values.dtype}")
    if values.dtype.kind == "f":
        return np.clip(values.astype(np.float32, copy=False), 0.0, 1.0)
    if values.dtype in (np.uint8, np.uint16):
        return values.astype(np.float32) / np.float32(np.iinfo(values.dtype).max)
    raise ValueError(f"{name} must be float, uint8 or uint16, got dtype {values.dtype}")


def srgb_to_linear(encoded):
    """Remove the sRGB curve.

    Parameters
    ----------
    encoded : ndarray, any shape
        sRGB-encoded values: uint8 (0..255), uint16 (0..65535) or float in
        [0, 1] (clipped to it).

    Returns
    -------
    linear : ndarray of float32, same shape
        Linear values in [0, 1].

    Notes
    -----
    The IEC 61966-2-1 piecewise curve, see the module docstring. Integer
    inputs use an exact lookup table computed in float64.
    """
    encoded = np.asarray(encoded)
    if encoded.dtype in (np.uint8, np.uint16):
        return _decode_table(8 * encoded.dtype.itemsize)[encoded]
    return _decode(_as_unit_float(encoded, "encoded")).astype(np.float32, copy=False)


def linear_to_srgb(linear):
    """Apply the sRGB curve.

    Parameters
    ----------
    linear : ndarray, any shape
        Linear values, float in [0, 1] (clipped to it), or uint8 / uint16
        code values of a linear encoding.

    Returns
    -------
    encoded : ndarray of float32, same shape
        sRGB-encoded values in [0, 1]; multiply by 255 and round for 8 bits.

    Notes
    -----
    The inverse of :func:`srgb_to_linear` (IEC 61966-2-1), see the module
    docstring.
    """
    return _encode(_as_unit_float(linear, "linear")).astype(np.float32, copy=False)


def luminance(linear):
    """Relative luminance of linear RGB.

    Parameters
    ----------
    linear : (..., 3) ndarray of float
        Linear RGB.

    Returns
    -------
    lum : (...) ndarray of float32
        ``0.2126 R + 0.7152 G + 0.0722 B`` (Rec. 709 weights).
    """
    linear = np.asarray(linear)
    if linear.ndim < 1 or linear.shape[-1] != 3:
        raise ValueError(f"linear must have 3 channels in its last axis, got shape {linear.shape}")
    return linear.astype(np.float32, copy=False) @ REC709_LUMA
