"""The motion prior (stage 5 of :func:`~server.capture.align_pair`): prefer a near-identity estimate.

A hand-held re-take from the same spot moves a few pixels, so with
``strategy='auto'`` (and not after the across-streak retry) a near-identity
candidate is made and preferred (:func:`_prefer_near`). It is ECC from the
identity (frame onto frame), coarse to fine over long sides 128, 256, ...
``ecc_side``, each level within the trust region of stage 3
(:mod:`server.capture._align_ecc`), on *edge structure*
(:mod:`server.capture._align_structure`), which shows a material outline
alike at either contrast polarity (:func:`_near_identity`). The estimate of
stages 1 to 3 is kept when its corners lie within that trust region of the
candidate (the same solution), or when its edge correlation beats the
candidate's by more than ``_PRIOR_MARGIN`` (a genuinely large motion);
otherwise the candidate replaces it (method ``'prior+ecc'``, correlation
and correspondences from the edge structure: blocks within ``ransac_px /
2`` of it). When stages 1 to 3 fail, the candidate is used if its edge
correlation reaches ``min_correlation``; unrelated textures give -0.02 to
0.05 on it, unrelated benchmark materials -0.02 to 0.02.

Why: periodic multi-material patterns whose materials swap polarity
between the lightings (``mosaic_gold_scales``: teal card, grey and gold
foil scales, period a quarter of the frame; the foil mirrors the room in
the guide and is dark under the flash away from the highlight) match a
dark-gold keypoint to a dark-teal one, and every lattice shift aligns the
outlines equally well. At 384 x 512 (capture seed 1) stages 1 to 3 give a
sheared homography 43 px (mean corner distance) from the truth, with
ordinary structure correlation 0.26 against -0.13 at the truth; the edge
correlation is 0.16 there, 0.67 at the truth and 0.55 at the identity.
Mean corner error against the true homography, seeds 1 and 2, of stages 1
to 3 alone and with the prior: ``mosaic_gold_scales`` 43.5 / 42.8 and
1.5 / 1.5 px at 384 x 512, 67.4 / 67.4 and 3.4 / 3.4 px at 768 x 1024 (the
identity is off by 2.8 / 3.1 and 2.8 / 5.6 px; the remaining error is a 1%
scale, the same for both seeds: the bevels' shading moves the outlines
between the lightings). On ``plastic_red``, ``leather_brown``,
``fabric_denim_twill``, ``metal_aluminium``, ``tiles_white_grid`` and
``mosaic_glass_squares`` the prior changes nothing (stages 1 to 3 already
land near the identity). Limitation: a periodic pattern moved by more than
the trust region (about 2% of the frame per level) *and* near a lattice
shift is snapped to the nearer lattice position; that motion cannot be
told from the pattern itself.
"""

from __future__ import annotations

import cv2
import numpy as np

from ._align_ecc import _refine_ecc
from ._align_grid import _corners, _from_grid, _grid, _normalise, _overlap, _to_grid, _valid, _warp, _zncc
from ._align_matches import _block_matches
from ._align_structure import _structure

_PRIOR_MARGIN = 0.1
"""Edge correlation by which an estimate far from the identity must beat the near-identity one (stage 5).

On ``mosaic_gold_scales`` (384 x 512) the lattice-shifted estimate scores
0.16 against the candidate's 0.69; on a 10% shift of a non-periodic texture
(192 x 256, tests/capture/test_align_periodic.py) the far estimate scores
0.94 against 0.01 (the candidate does not converge there).
"""


def _edge_images(grey_f, grey_n, grid):
    return _structure(grey_f, grid, blur=1, edges=True), _structure(grey_n, grid, blur=1, edges=True)


def _near_identity(grey_f, grey_n, ecc_side, ecc_iterations, ransac_px):
    """Stage 5's candidate: ECC from the identity on edge structure, coarse to fine.

    Levels have long sides 128, 256, ... up to ``ecc_side``; each is a
    homography ECC (:func:`_refine_ecc`, so at most ``max(3, 0.02 * side)``
    grid pixels of corner motion per level) started from the previous level,
    the first from the identity (frame onto frame). Returns (full-resolution
    homography, src, dst of the block correspondences within ``ransac_px /
    2`` grid pixels of it, candidate blocks, edge correlation) on the
    ``ecc_side`` grid.
    """
    shape_f, shape_n = grey_f.shape, grey_n.shape
    sides = [side for side in (128, 256, 512, 1024, 2048) if side < ecc_side] + [ecc_side]
    h_full = _normalise(np.linalg.inv(_to_grid(shape_f, _grid(shape_f, sides[0])))
                        @ _to_grid(shape_n, _grid(shape_f, sides[0])))
    for side in sides:
        grid = _grid(shape_f, side)
        to_f, to_n = _to_grid(shape_f, grid), _to_grid(shape_n, grid)
        a, b = _edge_images(grey_f, grey_n, grid)
        h = _normalise(to_f @ h_full @ np.linalg.inv(to_n))
        refined = _refine_ecc(a, b, h, ecc_iterations, "homography")
        if refined is not None:
            h_full = _normalise(np.linalg.inv(to_f) @ refined @ to_n)
    h = _normalise(to_f @ h_full @ np.linalg.inv(to_n))
    src, dst = _block_matches(a, b, h)
    mapped = cv2.perspectiveTransform(src.reshape(-1, 1, 2).astype(np.float64), h).reshape(-1, 2)
    close = np.linalg.norm(mapped - dst, axis=-1) < ransac_px / 2 if len(src) else np.zeros(0, bool)
    correlation = _zncc(a, _warp(b, h, grid), _valid(h, grid, grid))
    return h_full, _from_grid(src[close], to_n), _from_grid(dst[close], to_f), len(src), correlation


def _edge_correlation(grey_f, grey_n, h_full, ecc_side):
    """Zero-mean normalised correlation of the edge structure images under ``h_full`` on the ``ecc_side`` grid."""
    grid = _grid(grey_f.shape, ecc_side)
    a, b = _edge_images(grey_f, grey_n, grid)
    h = _normalise(_to_grid(grey_f.shape, grid) @ h_full @ np.linalg.inv(_to_grid(grey_n.shape, grid)))
    return _zncc(a, _warp(b, h, grid), _valid(h, grid, grid))


def _prefer_near(grey_f, grey_n, found, *, ecc_side, ecc_iterations, ransac_px, min_correlation, min_overlap):
    """Stage 5: the estimate ``found`` (an :func:`_estimate` tuple, or None) or the near-identity one.

    Returns an :func:`_estimate` tuple, or None when neither is acceptable.
    """
    shape_f, shape_n = grey_f.shape, grey_n.shape
    h_near, src, dst, n_blocks, near = _near_identity(grey_f, grey_n, ecc_side, ecc_iterations, ransac_px)
    grid = _grid(shape_f, ecc_side)
    h_grid = _normalise(_to_grid(shape_f, grid) @ h_near @ np.linalg.inv(_to_grid(shape_n, grid)))
    acceptable = near >= min_correlation and _overlap(h_grid, grid) >= min_overlap and len(src) >= 4
    if found is not None:
        h_far = found[0]
        grid_far = _normalise(_to_grid(shape_f, grid) @ h_far @ np.linalg.inv(_to_grid(shape_n, grid)))
        moved = np.abs(cv2.perspectiveTransform(_corners(grid), grid_far)
                       - cv2.perspectiveTransform(_corners(grid), h_grid)).max()
        if not acceptable or moved <= max(3.0, 0.02 * max(grid)):
            return found  # the same solution, or no near one
        far = _edge_correlation(grey_f, grey_n, h_far, ecc_side)
        if far > near + _PRIOR_MARGIN:
            return found
    elif not acceptable:
        return None
    return h_near, src, dst, n_blocks, "prior+ecc", near
