"""Map sizes of the downloads: maps reduced to a long side, the one way every writer does it.

Result maps larger than :data:`DEFAULT_MAX_SIDE` on their long side are
area-averaged down for the result folder (``result.zip`` and the viewer);
the maps at the photo's own size go only to ``result_full.zip`` when asked
for. Reduction keeps the aspect ratio (sides rounded to whole pixels),
renormalises the normals and takes anisotropy rotations nearest-neighbour
(an average of angles is not an angle). It never enlarges.

Examples
--------
>>> import numpy as np
>>> from server.material import SVBRDF
>>> reduced(SVBRDF.constant((3000, 4000)), 2048).shape
(1536, 2048)
>>> reduced_shape((100, 80), 2048)
(100, 80)
"""

from __future__ import annotations

import cv2
import numpy as np

DEFAULT_MAX_SIDE = 2048
"""Long side (pixels) of the maps in the result folder and ``result.zip``."""


def reduced_shape(shape, max_side):
    """(rows, cols) of maps of ``shape`` reduced to at most ``max_side`` on the long side (None: unchanged)."""
    rows, cols = (int(v) for v in shape)
    if max_side is None or max(rows, cols) <= max_side:
        return rows, cols
    if isinstance(max_side, bool) or not isinstance(max_side, (int, np.integer)) or max_side < 1:
        raise ValueError(f"max_side must be a positive integer or None, got {max_side!r}")
    factor = max_side / max(rows, cols)
    return max(1, round(rows * factor)), max(1, round(cols * factor))


def resized_image(image, shape):
    """An (H, W) or (H, W, C) float image area-averaged to (rows, cols) ``shape`` (as it is when equal)."""
    rows, cols = shape
    if image.shape[:2] == (rows, cols):
        return image
    return cv2.resize(np.ascontiguousarray(image, np.float32), (cols, rows), interpolation=cv2.INTER_AREA)


def reduced(svbrdf, max_side):
    """``svbrdf`` with its long side at most ``max_side`` pixels (the same object when already small).

    Parameters
    ----------
    svbrdf : SVBRDF
    max_side : int or None
        Largest long side; None keeps the size.

    Returns
    -------
    SVBRDF
    """
    shape = reduced_shape(svbrdf.shape, max_side)
    if shape == tuple(svbrdf.shape):
        return svbrdf
    area = lambda a: resized_image(a, shape)
    normal = area(svbrdf.normal)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    rotation = svbrdf.anisotropy_rotation
    return svbrdf.replace(
        diffuse=area(svbrdf.diffuse), specular=area(svbrdf.specular), roughness=area(svbrdf.roughness),
        normal=normal,
        anisotropy=None if svbrdf.anisotropy is None else area(svbrdf.anisotropy),
        anisotropy_rotation=None if rotation is None
        else cv2.resize(rotation, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST))
