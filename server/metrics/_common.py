"""Input checks and small reductions shared by the metrics (private)."""

from __future__ import annotations

import math

import numpy as np

from server.material import PointLight, SVBRDF


def check_svbrdf(name, value):
    """Return ``value`` if it is an :class:`SVBRDF`, else raise naming ``name``."""
    if not isinstance(value, SVBRDF):
        raise TypeError(f"{name} must be an SVBRDF, got {type(value).__name__}")
    return value


def check_aligned(estimate, truth):
    """Validate a pixel-aligned pair: two SVBRDFs with maps of one shape."""
    check_svbrdf("estimate", estimate)
    check_svbrdf("truth", truth)
    if estimate.shape != truth.shape:
        raise ValueError(
            f"estimate maps are {estimate.shape} and truth maps are {truth.shape}; "
            "pixel-aligned metrics need equal shapes (use statistics_errors for tiles)")


def check_mask(mask, shape):
    """Validate an optional boolean (H, W) mask; None stays None."""
    if mask is None:
        return None
    mask = np.asarray(mask)
    if mask.dtype != bool or mask.shape != tuple(shape):
        raise ValueError(
            f"mask must be a boolean array of shape {tuple(shape)}, got {mask.dtype} {mask.shape}")
    if not mask.any():
        raise ValueError("mask selects no pixel")
    return mask


def check_points(points, shape):
    """Validate surface points: finite (H, W, 3) matching the maps."""
    points = np.asarray(points, np.float32)
    if points.shape != tuple(shape) + (3,):
        raise ValueError(f"points must have shape {tuple(shape) + (3,)}, got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("points contains NaN or infinite values")
    return points


def check_geometries(geometries):
    """Validate a non-empty sequence of (eye, light) pairs.

    Returns a list of ``((3,) float32 eye, PointLight)``.
    """
    try:
        pairs = list(geometries)
    except TypeError:
        raise ValueError("geometries must be a sequence of (eye, light) pairs") from None
    if not pairs:
        raise ValueError("geometries must hold at least one (eye, light) pair")
    out = []
    for i, pair in enumerate(pairs):
        if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
            raise ValueError(f"geometries[{i}] must be an (eye, light) pair")
        eye = np.asarray(pair[0], np.float32).reshape(-1)
        if eye.shape != (3,) or not np.all(np.isfinite(eye)):
            raise ValueError(f"geometries[{i}] eye must be 3 finite numbers, got {pair[0]!r}")
        if not isinstance(pair[1], PointLight):
            raise ValueError(f"geometries[{i}] light must be a PointLight, got {type(pair[1]).__name__}")
        out.append((eye, pair[1]))
    return out


def check_sigma(sigma_px, shape, *, fraction=16):
    """Validate a low-pass width in pixels: a positive finite number; None gives ``max(shape) / fraction``.

    Returns the width as a float.
    """
    if sigma_px is None:
        return max(int(v) for v in shape) / fraction
    try:
        sigma = float(sigma_px)
    except (TypeError, ValueError):
        raise ValueError(f"sigma_px must be a positive number of pixels or None, got {sigma_px!r}") from None
    if not (math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma_px must be a positive number of pixels or None, got {sigma_px!r}")
    return sigma


def select(array, mask):
    """Pixels of an (H, W) or (H, W, C) array as an (N, C) float64 array.

    All pixels when ``mask`` is None, else those where ``mask`` is True.
    """
    array = np.asarray(array, np.float64)
    if array.ndim == 2:
        array = array[..., None]
    return array.reshape(-1, array.shape[-1]) if mask is None else array[mask]


def least_squares_scale(estimate, truth):
    """The scalar s minimising ``sum((s * estimate - truth)**2)``; 1 if ``estimate`` is all zero."""
    denominator = float(np.sum(estimate * estimate))
    if denominator == 0.0:
        return 1.0
    return float(np.sum(estimate * truth)) / denominator


def rmse(estimate, truth):
    """Root-mean-square difference of two equally shaped arrays."""
    return float(np.sqrt(np.mean((estimate - truth) ** 2)))
