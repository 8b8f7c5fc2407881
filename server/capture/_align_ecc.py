"""ECC refinement of an alignment within a trust region (stage 3, and each level of stage 5).

``cv2.findTransformECC`` [1]_ refines an estimate on the structure images at
no more than ``ecc_side`` pixels: a homography as a whole
(``MOTION_HOMOGRAPHY``), or a similarity by a Euclidean correction
(``MOTION_EUCLIDEAN``; hand-held re-takes from above are nearly
similarities). The refinement is kept only if it stays within a small trust
region and raises the correlation on the pixels both estimates cover (ECC
can otherwise "improve" by pushing badly matching borders out of view).

References
----------
.. [1] G. D. Evangelidis and E. Z. Psarakis, "Parametric image alignment
   using enhanced correlation coefficient maximization", IEEE TPAMI 30(10),
   2008 (ECC).
"""

from __future__ import annotations

import cv2
import numpy as np

from ._align_grid import _corners, _normalise, _valid, _warp, _zncc


def _refine_ecc(a, b, h, iterations, motion):
    """ECC-refined ``h`` (grid coordinates, b -> a), or None if rejected.

    The template is the inner part of ``a`` (a margin of 10% cut on every
    side, where flash fall-off and vignetting leave little signal); the
    refinement must stay within a trust region and raise the correlation on
    the pixels both estimates cover. A ``'homography'`` is refined as a
    whole; a ``'similarity'`` keeps its scale and gets a Euclidean correction
    (``MOTION_EUCLIDEAN`` of ``a`` against ``b`` resampled by ``h``).
    """
    rows, cols = a.shape
    top, left = rows // 10, cols // 10
    shift = np.array([[1.0, 0, left], [0, 1.0, top], [0, 0, 1.0]])
    template = np.ascontiguousarray(a[top : rows - top, left : cols - left])
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iterations, 1e-5)
    try:  # ECC's warp maps the template (inner a) to its input image
        if motion == "homography":
            warp = np.linalg.inv(h) @ shift
            _, warp = cv2.findTransformECC(template, b, (warp / warp[2, 2]).astype(np.float32),
                                           cv2.MOTION_HOMOGRAPHY, criteria, None, 1)
            refined = shift @ np.linalg.inv(warp.astype(np.float64))
        else:
            _, warp = cv2.findTransformECC(template, _warp(b, h, a.shape), shift[:2].astype(np.float32),
                                           cv2.MOTION_EUCLIDEAN, criteria, None, 1)
            refined = shift @ np.linalg.inv(np.vstack([warp.astype(np.float64), [0.0, 0.0, 1.0]])) @ h
    except cv2.error:
        return None
    refined = _normalise(refined)
    moved = np.abs(cv2.perspectiveTransform(_corners(b.shape), refined) - cv2.perspectiveTransform(_corners(b.shape), h))
    if not np.isfinite(moved).all() or moved.max() > max(3.0, 0.02 * max(a.shape)):
        return None  # left the trust region: ECC locked onto something else
    common = _valid(h, b.shape, a.shape) & _valid(refined, b.shape, a.shape)
    before = _zncc(a, _warp(b, h, a.shape), common)
    after = _zncc(a, _warp(b, refined, a.shape), common)
    return refined if after > before else None
