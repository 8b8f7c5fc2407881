"""Grids, homographies on them and the correlation measure, shared by the alignment stages.

Every stage of :func:`~server.capture.align_pair` works on a *grid*: a photo
resampled so that its long side is at most some ``side`` (:func:`_grid`).
Points are OpenCV pixel coordinates ``(x, y) = (col, row)`` with pixel
centres at integers; :func:`_to_grid` is the matrix taking full-resolution
coordinates of a photo to those of a grid, so a full-resolution homography
``H`` (no-flash -> flash) reads ``to_f @ H @ inv(to_n)`` on the grids, and
:func:`_from_grid` takes grid points back. Homographies are normalised to
``H[2, 2] == 1`` (:func:`_normalise`).

:func:`_warp` resamples an image by ``H`` onto another grid (0 where it has
no data), :func:`_valid` marks the pixels it fully covers, :func:`_overlap`
gives the covered fraction (0 for a degenerate map or a zoom of more than
about 1.4 between the shots) and :func:`_zncc` is the zero-mean normalised
correlation by which every stage scores an alignment.
"""

from __future__ import annotations

import cv2
import numpy as np


def _grid(shape, side):
    """(rows, cols) of a grid of ``shape`` scaled so its long side is at most ``side``."""
    scale = min(1.0, side / max(shape))
    return max(8, round(shape[0] * scale)), max(8, round(shape[1] * scale))


def _to_grid(shape, grid):
    """Matrix taking full-resolution pixel coordinates of ``shape`` to a ``grid`` resampling."""
    sx, sy = grid[1] / shape[1], grid[0] / shape[0]
    return np.array([[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5], [0, 0, 1.0]])


def _normalise(h):
    return h / h[2, 2]


def _from_grid(points, to_grid):
    return cv2.perspectiveTransform(points.reshape(-1, 1, 2).astype(np.float64), np.linalg.inv(to_grid)).reshape(-1, 2)


def _corners(shape):
    rows, cols = shape
    return np.float32([[0, 0], [cols - 1, 0], [cols - 1, rows - 1], [0, rows - 1]]).reshape(-1, 1, 2)


def _overlap(h, shape):
    """Fraction of a ``shape`` grid covered by another ``shape`` grid mapped by ``h``; 0 if degenerate."""
    quad = cv2.perspectiveTransform(_corners(shape), h)
    if not np.isfinite(quad).all() or not cv2.isContourConvex(quad):
        return 0.0
    area = abs(cv2.contourArea(quad))
    full = float((shape[0] - 1) * (shape[1] - 1))
    if not 0.5 <= area / full <= 2.0:  # more than ~1.4x zoom between the shots: not a re-take
        return 0.0
    inter, _ = cv2.intersectConvexConvex(quad.reshape(-1, 2), _corners(shape).reshape(-1, 2))
    return float(inter) / full


def _warp(image, h, shape, interpolation=cv2.INTER_LINEAR):
    return cv2.warpPerspective(
        image, h, (shape[1], shape[0]), flags=interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0
    )


def _valid(h, src_shape, dst_shape):
    return _warp(np.ones(src_shape, np.float32), h, dst_shape) > 0.999


def _zncc(a, b, mask):
    """Zero-mean normalised correlation of two images over ``mask``."""
    if mask.sum() < 16:
        return 0.0
    x, y = a[mask] - a[mask].mean(), b[mask] - b[mask].mean()
    denom = float(np.sqrt((x * x).sum() * (y * y).sum()))
    return float((x * y).sum()) / denom if denom > 0 else 0.0
