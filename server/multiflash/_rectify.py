"""Resampling the registered photos onto the maps' texel grid, and the dense sub-pixel refinement there.

A photo reaches the grid through ``texel_to_photo`` (3 x 3), which maps a
texel's homogeneous ``(col, row, 1)`` to the photo's pixel ``(x, y, 1)``:
``cv2.warpPerspective(photo, texel_to_photo, (W, H), WARP_INVERSE_MAP)``.
A photo much finer than the grid is first reduced by area averaging (the
warp's bilinear filter alone would alias).

**Dense refinement** (:func:`refine_to_reference`): on the grid every photo is
a fronto-parallel view of the same texels, so what the feature homographies
left is a small warp. Each photo's shading-normalised image
(:func:`server.capture.structure_image`: log luminance minus its local
mean, which cancels fall-off, exposure and most of the lighting) is
aligned to the reference's by ECC (``cv2.findTransformECC``, a homography,
coarse to fine), with the highlights and clipped pixels of both masked;
the correction is kept when it raises the correlation and stays within a
trust region.
"""

from __future__ import annotations

import cv2
import numpy as np

from server.capture import structure_image

__all__ = ["warp_to_grid", "seen_weight", "refine_to_image", "refine_to_reference", "photo_radius"]

EDGE_FEATHER = 0.02
"""Width of the fall of ``seen`` to 0 at a photo's edge, as a fraction of the grid's long side."""
ECC_SIDES = (256, 512)
"""Long sides of the grids the dense refinement runs on, coarse to fine."""
_TRUST_PX = 0.02
"""Largest move (fraction of the grid's long side) the dense refinement may make."""


def _footprint(texel_to_photo, shape):
    """Photo pixels per texel at the grid's centre (the local scale of the map)."""
    rows, cols = shape
    centre = np.array([[(cols - 1) / 2.0, (rows - 1) / 2.0], [(cols + 1) / 2.0, (rows - 1) / 2.0],
                       [(cols - 1) / 2.0, (rows + 1) / 2.0]]).reshape(-1, 1, 2)
    p = cv2.perspectiveTransform(centre, np.asarray(texel_to_photo, np.float64)).reshape(-1, 2)
    (ax, ay), (bx, by) = p[1] - p[0], p[2] - p[0]
    return float(np.sqrt(abs(ax * by - ay * bx)))


def warp_to_grid(image, texel_to_photo, shape, *, interpolation=cv2.INTER_LINEAR):
    """An image (H', W'[, C]) resampled onto a (H, W) texel grid; 0 outside the image.

    Parameters
    ----------
    image : ndarray
        The photo (or a mask of it, as float32).
    texel_to_photo : (3, 3) array_like
        Texel ``(col, row, 1)`` to photo pixel ``(x, y, 1)``.
    shape : (int, int)
        (H, W) of the grid.
    interpolation : int
        OpenCV interpolation flag.

    Returns
    -------
    ndarray of float32
    """
    image = np.asarray(image, np.float32)
    mapping = np.asarray(texel_to_photo, np.float64)
    factor = 1.0 / _footprint(mapping, shape)
    if factor < 0.67 and interpolation != cv2.INTER_NEAREST:   # the photo is finer than the grid: area first
        size = (max(1, round(image.shape[1] * factor)), max(1, round(image.shape[0] * factor)))
        sx, sy = size[0] / image.shape[1], size[1] / image.shape[0]
        mapping = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]]) @ mapping
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return cv2.warpPerspective(image, mapping, (shape[1], shape[0]), flags=interpolation | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def seen_weight(photo_shape, texel_to_photo, shape):
    """Where a photo sees the grid (H, W) float32 in [0, 1]: 1 inside, falling to 0 over :data:`EDGE_FEATHER` at its edge."""
    inside = warp_to_grid(np.ones(photo_shape[:2], np.float32), texel_to_photo, shape, interpolation=cv2.INTER_NEAREST)
    inside = np.pad(inside > 0.5, 1, constant_values=True).astype(np.uint8)   # the grid's own border is no edge
    distance = cv2.distanceTransform(inside, cv2.DIST_L2, 5)[1:-1, 1:-1]
    feather = max(1.0, EDGE_FEATHER * max(shape))
    return np.clip(distance / feather, 0.0, 1.0).astype(np.float32)


def photo_radius(photo_shape, texel_to_photo, shape):
    """Distance (H, W) float32 of every texel's pixel from the photo's centre, in half-diagonals (for vignetting)."""
    rows, cols = shape
    grid = np.stack(np.meshgrid(np.arange(cols, dtype=np.float64), np.arange(rows, dtype=np.float64)), axis=-1)
    pixels = cv2.perspectiveTransform(grid.reshape(-1, 1, 2), np.asarray(texel_to_photo, np.float64)).reshape(rows, cols, 2)
    h, w = photo_shape[:2]
    centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    return (np.linalg.norm(pixels - centre, axis=-1) / np.hypot(w - 1, h - 1) * 2.0).astype(np.float32)


def _structure(image):
    return structure_image(image, flatten_sigma=max(image.shape[:2]) / 50.0)


def _zncc(a, b, mask):
    a, b = a[mask], b[mask]
    if a.size < 16:
        return -1.0
    a, b = a - a.mean(), b - b.mean()
    return float(a @ b / max(np.sqrt((a @ a) * (b @ b)), 1e-12))


def _grid_scale(shape, side):
    """(small shape, full-to-small texel matrix) of a grid of ``shape`` reduced to at most ``side`` on its long side."""
    factor = min(1.0, side / max(shape))
    small = (max(16, round(shape[0] * factor)), max(16, round(shape[1] * factor)))
    return small, np.array([[small[1] / shape[1], 0.0, 0.5 * small[1] / shape[1] - 0.5],
                            [0.0, small[0] / shape[0], 0.5 * small[0] / shape[0] - 0.5], [0.0, 0.0, 1.0]])


def refine_to_image(target, photo, mapping, shape, *, mask=None):
    """A photo's ``texel_to_photo`` refined by ECC so that it lands on ``target`` (module docstring).

    Parameters
    ----------
    target : (h, w, 3) ndarray
        What the photo should look like on a grid of (h, w) covering the
        same square as the full grid: the reference photo there, or the
        photo's own rendering from the fitted maps.
    photo : (H', W', 3) ndarray
        The photo, linear RGB.
    mapping : (3, 3) array_like
        Its ``texel_to_photo`` on the full grid.
    shape : (int, int)
        (H, W) of the full grid.
    mask : (h, w) ndarray of bool, optional
        Texels of ``target`` that count (default: all where the photo has data).

    Returns
    -------
    mapping : (3, 3) ndarray
        The refined ``texel_to_photo`` (the input where refinement did not help).
    moved_px : float
        Largest move of the grid's corners, in texels of the full grid.
    """
    start = np.asarray(mapping, np.float64)
    small = target.shape[:2]
    to_small = np.array([[small[1] / shape[1], 0.0, 0.5 * small[1] / shape[1] - 0.5],
                         [0.0, small[0] / shape[0], 0.5 * small[0] / shape[0] - 0.5], [0.0, 0.0, 1.0]])
    from_small = np.linalg.inv(to_small)
    current = warp_to_grid(photo, start @ from_small, small)
    inside = warp_to_grid(np.ones(photo.shape[:2], np.float32), start @ from_small, small) > 0.99
    mask = inside if mask is None else inside & mask
    mask = cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    if mask.mean() < 0.05:
        return start, 0.0
    a, b = _structure(target), _structure(current)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 60, 1e-6)
    try:
        _, warp = cv2.findTransformECC(a, b, np.eye(3, dtype=np.float32), cv2.MOTION_HOMOGRAPHY, criteria,
                                       mask.astype(np.uint8), 3)
    except cv2.error:
        return start, 0.0
    warp = warp.astype(np.float64) / warp[2, 2]
    candidate = start @ from_small @ warp @ to_small
    if _zncc(a, _structure(warp_to_grid(photo, candidate @ from_small, small)), mask) <= _zncc(a, b, mask):
        return start, 0.0
    corners = np.float64([[0, 0], [shape[1] - 1, 0], [shape[1] - 1, shape[0] - 1], [0, shape[0] - 1]]).reshape(-1, 1, 2)
    moved = float(np.abs(cv2.perspectiveTransform(corners, np.linalg.inv(start) @ candidate) - corners).max())
    if not np.isfinite(moved) or moved > _TRUST_PX * max(shape):
        return start, 0.0
    return candidate, moved


def _reduced(image, mask, side):
    """An image and its mask reduced to at most ``side`` on the long side, and the matrix from its pixels to theirs."""
    rows, cols = image.shape[:2]
    factor = min(1.0, side / max(rows, cols))
    if factor == 1.0:
        return image, mask, np.eye(3)
    size = (max(1, round(cols * factor)), max(1, round(rows * factor)))
    sx, sy = size[0] / cols, size[1] / rows
    to_small = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
    small_mask = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    return cv2.resize(np.asarray(image, np.float32), size, interpolation=cv2.INTER_AREA), small_mask, to_small


def refine_to_reference(reference, photo, reference_mapping, photo_mapping, shape, *, reference_mask, photo_mask):
    """A photo's ``texel_to_photo`` refined to land on the reference photo's texels, coarse to fine (:data:`ECC_SIDES`).

    ``reference_mask`` and ``photo_mask`` (each photo's size, bool) are the
    pixels that count: without the highlights and clipped pixels
    (:func:`server.capture.feature_mask`), which move with the camera.

    Returns
    -------
    mapping : (3, 3) ndarray
    moved_px : float
        Largest move of the grid's corners, in texels of the full grid.
    """
    start = np.asarray(photo_mapping, np.float64)
    # the grids are at most max(ECC_SIDES) on a side: photos reduced to twice that once, not at every warp
    reference, reference_mask, to_reference = _reduced(reference, reference_mask, 2 * max(ECC_SIDES))
    photo, photo_mask, to_photo = _reduced(photo, photo_mask, 2 * max(ECC_SIDES))
    reference_mapping = to_reference @ np.asarray(reference_mapping, np.float64)
    mapping = to_photo @ start
    for side in ECC_SIDES:
        small, to_small = _grid_scale(shape, side)
        from_small = np.linalg.inv(to_small)
        target = warp_to_grid(reference, reference_mapping @ from_small, small)
        mask = (warp_to_grid(reference_mask.astype(np.float32), reference_mapping @ from_small, small) > 0.99) \
            & (warp_to_grid(photo_mask.astype(np.float32), mapping @ from_small, small) > 0.99)
        mapping, _ = refine_to_image(target, photo, mapping, shape, mask=mask)
    mapping = np.linalg.inv(to_photo) @ mapping
    corners = np.float64([[0, 0], [shape[1] - 1, 0], [shape[1] - 1, shape[0] - 1], [0, shape[0] - 1]]).reshape(-1, 1, 2)
    moved = float(np.abs(cv2.perspectiveTransform(corners, np.linalg.inv(start) @ mapping) - corners).max())
    if not np.isfinite(moved) or moved > _TRUST_PX * max(shape):
        return start, 0.0
    return mapping, moved
