"""Correspondences between structure images and the robust fit through them (stages 1 and 2).

1. **Features** (:func:`_feature_matches`): SIFT [1]_ (or ORB) keypoints on
   the structure images at no more than ``feature_side`` pixels, Lowe's
   ratio test.
2. **Blocks** (:func:`_block_homography`), when features do not give enough
   inliers (fabrics, fine textures that look different under the two
   lights): coarse to fine over long sides 128, 256, ... ``ecc_side``,
   starting from a global phase correlation [2]_ (:func:`_global_shift`); at
   each level the no-flash image is warped by the current estimate,
   half-overlapping blocks (1/8 of the long side, 32 to 64 px) are
   phase-correlated (:func:`_block_matches`), and a fit through the block
   centres updates the estimate. It works on the blurred mid-frequency
   structure the two lightings share.

Both fit by RANSAC (:func:`_robust_fit`, deterministic): a homography
(``cv2.findHomography``) on the plain structure images, a similarity
(rotation, scale, shift; ``cv2.estimateAffinePartial2D``) on the sparse
across-streak structure.

References
----------
.. [1] D. G. Lowe, "Distinctive image features from scale-invariant
   keypoints", IJCV 60(2), 2004 (SIFT, the ratio test).
.. [2] C. D. Kuglin and D. C. Hines, "The phase correlation image alignment
   method", Proc. IEEE Conf. Cybernetics and Society, 1975.
"""

from __future__ import annotations

import cv2
import numpy as np

from ._align_grid import _from_grid, _grid, _normalise, _overlap, _to_grid, _valid, _warp
from ._align_structure import _structure

_MIN_BLOCK_RESPONSE = 0.05


def _as_u8(structure):
    return np.clip(128.0 + 32.0 * structure, 0, 255).astype(np.uint8)


def _feature_matches(a, b, detector, max_features, ratio):
    """Ratio-test matches from ``b`` (no-flash) to ``a`` (flash): (src, dst) float32 (N, 2)."""
    if detector == "sift":
        det, norm = cv2.SIFT_create(nfeatures=max_features), cv2.NORM_L2
    else:
        det, norm = cv2.ORB_create(nfeatures=max_features), cv2.NORM_HAMMING
    kf, df = det.detectAndCompute(_as_u8(a), None)
    kn, dn = det.detectAndCompute(_as_u8(b), None)
    empty = np.zeros((0, 2), np.float32)
    if df is None or dn is None or len(kf) < 2 or len(kn) < 2:
        return empty, empty
    pairs = cv2.BFMatcher(norm).knnMatch(dn, df, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    if not good:
        return empty, empty
    src = np.float32([kn[m.queryIdx].pt for m in good])
    dst = np.float32([kf[m.trainIdx].pt for m in good])
    return src, dst


def _block_matches(a, b, h):
    """Block correspondences from ``b`` (no-flash) to ``a`` (flash) on one grid, given a guess ``h``.

    ``b`` is warped by ``h`` onto ``a``; blocks of both are phase-correlated
    on a half-overlapping grid. A block at ``p`` whose content sits at
    ``p + d`` in ``a`` gives the correspondence ``h^-1(p) -> p + d``.
    Returns (src, dst), float32 (N, 2), confident blocks only.
    """
    size = int(np.clip(max(a.shape) // 8, 32, 64))
    warped = _warp(b, h, a.shape)
    valid = _valid(h, b.shape, a.shape)
    window = cv2.createHanningWindow((size, size), cv2.CV_64F)
    centre = (size - 1) / 2.0
    points, shifts = [], []
    for row in range(0, a.shape[0] - size + 1, size // 2):
        for col in range(0, a.shape[1] - size + 1, size // 2):
            if not valid[row : row + size, col : col + size].all():
                continue
            (dx, dy), response = cv2.phaseCorrelate(
                warped[row : row + size, col : col + size].astype(np.float64),
                a[row : row + size, col : col + size].astype(np.float64),
                window,
            )
            if response >= _MIN_BLOCK_RESPONSE and max(abs(dx), abs(dy)) < size / 4:
                points.append((col + centre, row + centre))
                shifts.append((dx, dy))
    points = np.float32(points).reshape(-1, 1, 2)
    src = cv2.perspectiveTransform(points, np.linalg.inv(h)).reshape(-1, 2) if len(points) else points.reshape(-1, 2)
    return src.astype(np.float32), (points.reshape(-1, 2) + np.float32(shifts).reshape(-1, 2))


def _global_shift(a, b):
    """Translation (grid pixels) taking ``b`` to ``a``, by phase correlation of the whole images."""
    (dx, dy), _ = cv2.phaseCorrelate(
        b.astype(np.float64), a.astype(np.float64), cv2.createHanningWindow(a.shape[::-1], cv2.CV_64F)
    )
    return np.array([[1.0, 0, dx], [0, 1.0, dy], [0, 0, 1.0]])


def _block_homography(grey_f, grey_n, ecc_side, threshold, needed, streaks, motion):
    """Coarse-to-fine block matching: (full-resolution homography, src, dst, inliers, matches) or None.

    Levels have long sides 128, 256, ... up to ``ecc_side``; each refines the
    previous level's estimate, a ``motion`` fitted to the blocks.
    src/dst/inliers are those of the last level, in full-resolution pixels.
    """
    shape_f, shape_n = grey_f.shape, grey_n.shape
    sides = [side for side in (128, 256, 512, 1024, 2048) if side < ecc_side] + [ecc_side]
    h_full, result = None, None
    for side in sides:
        grid = _grid(shape_f, side)
        to_f, to_n = _to_grid(shape_f, grid), _to_grid(shape_n, grid)
        a, b = _structure(grey_f, grid, blur=1, streaks=streaks), _structure(grey_n, grid, blur=1, streaks=streaks)
        h = _global_shift(a, b) if h_full is None else _normalise(to_f @ h_full @ np.linalg.inv(to_n))
        src, dst = _block_matches(a, b, h)
        h_new, inliers = _robust_fit(src, dst, threshold, motion)
        if h_new is None or inliers.sum() < needed or _overlap(h_new, grid) == 0.0:
            if h_full is None:
                h_full = _normalise(np.linalg.inv(to_f) @ h @ to_n)  # keep the global shift
            continue
        h_full = _normalise(np.linalg.inv(to_f) @ h_new @ to_n)
        result = (src, dst, inliers, to_f, to_n)
    if result is None:
        return None
    src, dst, inliers, to_f, to_n = result
    return h_full, _from_grid(src, to_n), _from_grid(dst, to_f), inliers


def _robust_fit(src, dst, threshold, motion):
    """RANSAC fit of a ``motion`` ('homography' or 'similarity') taking src to dst: (3 x 3 or None, inlier mask)."""
    if len(src) < 4:
        return None, np.zeros(len(src), bool)
    if motion == "homography":
        h, inliers = cv2.findHomography(src, dst, cv2.RANSAC, threshold, maxIters=2000, confidence=0.999)
    else:
        h, inliers = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=threshold,
                                                 maxIters=2000, confidence=0.999)
        h = None if h is None else np.vstack([h, [0.0, 0.0, 1.0]])
    if h is None or not np.isfinite(h).all() or abs(h[2, 2]) < 1e-12:
        return None, np.zeros(len(src), bool)
    return _normalise(h), inliers.ravel().astype(bool)
