"""Aligning the no-flash photo of a pair to the flash photo.

Conventions: points are OpenCV pixel coordinates ``(x, y) = (col, row)`` with
pixel centres at integers. The homography ``H`` maps a no-flash point to the
flash photo, ``[x_f, y_f, 1] ~ H @ [x_n, y_n, 1]``, in full-resolution pixels
of each photo; ``cv2.warpPerspective(noflash, H, flash_size)`` resamples the
no-flash photo onto the flash photo's pixel grid.

The two photos differ in lighting, not just position: the flash photo has a
strong highlight, flash fall-off and harder shadows. Both are therefore
compared as *structure images*, the log luminance with its local mean removed
and its local contrast normalised. That cancels smooth multiplicative
shading (fall-off, vignetting, exposure) and keeps the texture.

1. **Features**: SIFT (or ORB) keypoints on the structure images at no more
   than ``feature_side`` pixels, Lowe's ratio test, RANSAC homography
   (``cv2.findHomography``, deterministic).
2. **Blocks**, if features do not give enough inliers (fabrics, fine
   textures that look different under the two lights): coarse to fine over
   long sides 128, 256, ... ``ecc_side``, starting from a global phase
   correlation; at each level the no-flash image is warped by the current
   estimate, half-overlapping blocks (1/8 of the long side, 32 to 64 px)
   are phase-correlated, and a RANSAC homography through the block centres
   updates the estimate. It works on the blurred mid-frequency structure
   the two lightings share.
3. **ECC refinement** (``cv2.findTransformECC``, ``MOTION_HOMOGRAPHY``) of
   the structure images at no more than ``ecc_side`` pixels. It is kept only
   if it stays within a small trust region and raises the correlation on the
   pixels both estimates cover (ECC can otherwise "improve" by pushing badly
   matching borders out of view).
4. **Quality**: the median reprojection error of the correspondences, and
   the zero-mean normalised correlation of the aligned structure images.
   Unrelated photos give a correlation near 0.
5. **Motion prior** (``strategy='auto'``, not after the across-streak retry
   below): a hand-held re-take from the same spot moves a few pixels, so a
   near-identity candidate is made and preferred. It is ECC from the
   identity (frame onto frame), coarse to fine over long sides 128, 256,
   ... ``ecc_side``, each level within the trust region of stage 3, on
   *edge structure*: the gradient magnitude of the log luminance with its
   local mean removed and its local contrast normalised, which shows a
   material outline alike at either contrast polarity. The estimate of
   stages 1 to 3 is kept when its corners lie within that trust region of
   the candidate (the same solution), or when its edge correlation beats
   the candidate's by more than ``_PRIOR_MARGIN`` (a genuinely large
   motion); otherwise the candidate replaces it (method ``'prior+ecc'``,
   correlation and correspondences from the edge structure: blocks within
   ``ransac_px / 2`` of it). When stages 1 to 3 fail, the candidate is
   used if its edge correlation reaches ``min_correlation``; unrelated
   textures give -0.02 to 0.05 on it, unrelated benchmark materials -0.02
   to 0.02.

   Why: periodic multi-material patterns whose materials swap polarity
   between the lightings (issue #12; ``mosaic_gold_scales``: teal card,
   grey and gold foil scales, period a quarter of the frame; the foil
   mirrors the room in the guide and is dark under the flash away from the
   highlight) match a dark-gold keypoint to a dark-teal one, and every
   lattice shift aligns the outlines equally well. At 384 x 512 (capture
   seed 1) stages 1 to 3 returned a sheared homography 43 px (mean corner
   distance) from the truth, with ordinary structure correlation 0.26
   against -0.13 at the truth; the edge correlation is 0.16 there, 0.67
   at the truth and 0.55 at the identity. Mean corner error against the
   true homography, seeds 1 and 2, before -> after: ``mosaic_gold_scales``
   43.5 / 42.8 -> 1.5 / 1.5 px at 384 x 512 and 67.4 / 67.4 -> 3.4 / 3.4 px
   at 768 x 1024 (the identity is off by 2.8 / 3.1 and 2.8 / 5.6 px; the
   remaining error is a 1% scale, the same for both seeds: the bevels'
   shading moves the outlines between the lightings); ``plastic_red``,
   ``leather_brown``, ``fabric_denim_twill``, ``metal_aluminium``,
   ``tiles_white_grid`` and ``mosaic_glass_squares`` unchanged (stages 1 to
   3 already near the identity). Limitation: a periodic pattern moved by
   more than the trust region (about 2% of the frame per level) *and* near
   a lattice shift is snapped to the nearer lattice position; that motion
   cannot be told from the pattern itself.

Brushed metal and other strongly anisotropic materials defeat those structure
images: under the flash their fine grooves turn into bright and dark
*streaks* along the brushing direction (the stretched highlight moves across
them), which the dome-lit guide does not show, and the scratches both photos
do show change sign between the highlight (dark on bright) and its wings
(bright on dark).
A pair that fails the stages above is therefore tried once more on
*across-streak structure* when the flash photo has a dominant orientation
(coherence of its structure tensor [4]_ at least ``_MIN_STREAK_COHERENCE``):
the magnitude of the second derivative of the log luminance along the
streaks, ``|t^T H t|`` for the Hessian ``H`` and the unit streak direction
``t``, with its local mean removed and its local contrast normalised.
Whatever is constant along ``t`` (the streaks, the cross-section of the
stretched highlight) drops out, and the magnitude counts a scratch alike at
either polarity. On the synthetic brushed metals of the benchmark
(``server.synth.standard_benchmark_set``, 768 x 1024) the correlation of the
truly aligned structure images goes from -0.06 (aluminium) and -0.004 (gold,
brushed at 35 degrees) to 0.71 and 0.75. That structure is sparse (the
scratches), so the retry fits a *similarity* (rotation, scale, shift;
``cv2.estimateAffinePartial2D``) where the first attempt fits a homography,
and ECC refines it by a Euclidean correction (hand-held re-takes from above
are nearly similarities). On 192 x 256 brushed metal captures with few
scratches (``server.synth.brushed_metal`` defaults, four seeds, brushed at 0
and 35 degrees) homographies fitted to the same blocks were off by 1.2 to 6.7
pixels on average, similarities by 0.4 to 3.2; on the benchmark's metals at
that size by 0.6 and 1.1 against 0.35 and 0.6. The retry runs the same
stages with the same guards (different spots of brushed metal correlate at
most about 0.05 on it); when it fails too, the first attempt's error is
raised.

References
----------
.. [1] D. G. Lowe, "Distinctive image features from scale-invariant
   keypoints", IJCV 60(2), 2004 (SIFT, the ratio test).
.. [2] G. D. Evangelidis and E. Z. Psarakis, "Parametric image alignment
   using enhanced correlation coefficient maximization", IEEE TPAMI 30(10),
   2008 (ECC).
.. [3] C. D. Kuglin and D. C. Hines, "The phase correlation image alignment
   method", Proc. IEEE Conf. Cybernetics and Society, 1975.
.. [4] J. Bigun and G. H. Granlund, "Optimal orientation detection of linear
   symmetry", Proc. ICCV, 1987 (the structure tensor and its coherence).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from ._colour import luminance
from ._errors import AlignmentError
from ._photo import Photo

__all__ = ["Alignment", "align_pair", "DETECTORS", "STRATEGIES"]

DETECTORS = ("sift", "orb")
"""Keypoint detectors :func:`align_pair` can use."""

STRATEGIES = ("auto", "features", "blocks")
"""Initial estimates :func:`align_pair` can use: features then blocks, or one of them."""

_MIN_BLOCK_RESPONSE = 0.05
_MIN_STREAK_COHERENCE = 0.5
"""Coherence of the flash photo's structure tensor above which it counts as streaked.

Measured on the synthetic benchmark captures (flash / guide, 512-pixel grid):
brushed metals 0.92 and 0.88 (their guides 0.15 and 0.13), paint strokes
0.54, denim twill 0.47, leather, plastic and tiles <= 0.04, and wood 0.98
(its grain shows in the guide as well; it aligns at the first attempt).
"""
_STREAK_SIGMA_PX = 1.0
"""Gaussian pre-smoothing (grid pixels) of the second derivative along the streaks."""
_PRIOR_MARGIN = 0.1
"""Edge correlation by which an estimate far from the identity must beat the near-identity one (stage 5).

On ``mosaic_gold_scales`` (384 x 512) the lattice-shifted estimate scores
0.16 against the candidate's 0.69; on a 10% shift of a non-periodic texture
(192 x 256, tests/capture/test_align_periodic.py) the far estimate scores
0.94 against 0.01 (the candidate does not converge there).
"""
_ADVICE = "Hold the phone still between the two shots, keep the same spot in view, and take both photos again."


@dataclasses.dataclass(frozen=True, eq=False)
class Alignment:
    """The no-flash photo aligned to the flash photo (result of :func:`align_pair`).

    Attributes
    ----------
    homography : (3, 3) ndarray of float64
        Maps no-flash pixel coordinates ``(col, row, 1)`` to flash ones,
        full resolution, normalised so ``homography[2, 2] == 1``.
    warped : (H, W, 3) ndarray of float32
        The no-flash linear image resampled onto the flash photo's grid
        (bilinear); 0 where it has no data.
    mask : (H, W) ndarray of bool
        Flash pixels fully covered by the no-flash photo.
    n_matches : int
        Candidate correspondences (ratio-test feature matches, or confident
        blocks).
    n_inliers : int
        Correspondences consistent with the homography.
    residual_px : float
        Median reprojection error of the inliers under the final
        homography, in flash-photo pixels.
    correlation : float
        Zero-mean normalised correlation, in [-1, 1], of the two structure
        images after alignment, at the ECC scale (the edge structure for
        ``'prior+ecc'``, the across-streak structure when ``streak_deg`` is
        set). About 0 for unrelated photos; 0.3 and up for a good real pair.
    overlap : float
        Fraction of the flash photo covered by the no-flash photo.
    method : str
        ``'features'`` or ``'blocks'``, with ``'+ecc'`` when ECC refined it;
        ``'prior+ecc'`` for the near-identity estimate of stage 5.
    streak_deg : float or None
        When the pair was aligned on across-streak structure (the flash
        photo streaked, as brushed metal is): the streaks' direction in
        degrees in [0, 180), counter-clockwise from image right (image up
        is +90, as ``server.synth``'s ``brushing_deg``); None when the
        ordinary structure images aligned.
    """

    homography: np.ndarray
    warped: np.ndarray
    mask: np.ndarray
    n_matches: int
    n_inliers: int
    residual_px: float
    correlation: float
    overlap: float
    method: str
    streak_deg: float | None = None

    @property
    def refined(self):
        """Whether ECC refinement was applied."""
        return self.method.endswith("+ecc")


def _linear_of(image, name):
    if isinstance(image, Photo):
        return image.linear
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype.kind != "f":
        raise ValueError(f"{name} must be a Photo or a (H, W, 3) float linear image, got {image.dtype} {image.shape}")
    return image.astype(np.float32, copy=False)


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


def _log_luminance(grey, grid):
    small = cv2.resize(grey, grid[::-1], interpolation=cv2.INTER_AREA)
    return np.log(small + (1e-3 + 0.01 * float(small.mean())))


def _structure(grey, grid, *, blur, streaks=None, edges=False):
    """Locally normalised log luminance on ``grid``, float32.

    Local mean and contrast use a Gaussian of sigma = 1/50 of the long side,
    then a Gaussian pre-blur of ``blur`` times 1/250 of the long side. With
    ``streaks`` (unit direction ``(x, y)`` in grid pixels, rows down), the
    detail normalised is the across-streak structure: the magnitude of the
    second derivative of the log luminance along the streaks, after a
    Gaussian of ``_STREAK_SIGMA_PX``, minus its local mean. With ``edges``,
    it is the *edge structure*: the gradient magnitude of the log luminance
    (Sobel, after a Gaussian of ``_STREAK_SIGMA_PX``) minus its local mean,
    which is the same for an outline at either contrast polarity.
    """
    log = _log_luminance(grey, grid)
    sigma = max(grid) / 50.0
    if edges:
        smooth = cv2.GaussianBlur(log, (0, 0), _STREAK_SIGMA_PX)
        magnitude = np.hypot(cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3))
        detail = magnitude - cv2.GaussianBlur(magnitude, (0, 0), sigma)
    elif streaks is None:
        detail = log - cv2.GaussianBlur(log, (0, 0), sigma)
    else:
        smooth = cv2.GaussianBlur(log, (0, 0), _STREAK_SIGMA_PX)
        tx, ty = streaks
        along = np.abs(tx * tx * cv2.Sobel(smooth, cv2.CV_32F, 2, 0, ksize=3)
                       + 2.0 * tx * ty * cv2.Sobel(smooth, cv2.CV_32F, 1, 1, ksize=3)
                       + ty * ty * cv2.Sobel(smooth, cv2.CV_32F, 0, 2, ksize=3))
        detail = along - cv2.GaussianBlur(along, (0, 0), sigma)
    spread = np.sqrt(cv2.GaussianBlur(detail * detail, (0, 0), sigma))
    out = detail / (spread + 0.1 * float(spread.mean()) + 1e-6)
    if blur:
        out = cv2.GaussianBlur(out, (0, 0), blur * max(grid) / 250.0)
    return out.astype(np.float32)


def _streaks(grey, side):
    """Unit direction ``(x, y)`` (rows down) of the streaks of ``grey``, or None if it has no dominant orientation.

    The structure tensor of the log luminance detail (its local mean removed
    as in :func:`_structure`), Sobel gradients after a Gaussian of 1 pixel,
    averaged over the whole image on a grid of long side ``side``; the
    streaks run across its main eigenvector. None when its coherence
    ``(l1 - l2) / (l1 + l2)`` is below ``_MIN_STREAK_COHERENCE``.
    """
    grid = _grid(grey.shape, side)
    log = _log_luminance(grey, grid)
    detail = cv2.GaussianBlur(log - cv2.GaussianBlur(log, (0, 0), max(grid) / 50.0), (0, 0), 1.0)
    gx, gy = cv2.Sobel(detail, cv2.CV_64F, 1, 0, ksize=3), cv2.Sobel(detail, cv2.CV_64F, 0, 1, ksize=3)
    jxx, jyy, jxy = float((gx * gx).mean()), float((gy * gy).mean()), float((gx * gy).mean())
    if jxx + jyy <= 0 or np.hypot(jxx - jyy, 2.0 * jxy) < _MIN_STREAK_COHERENCE * (jxx + jyy):
        return None
    across = 0.5 * np.arctan2(2.0 * jxy, jxx - jyy)  # the dominant gradient direction
    return -np.sin(across), np.cos(across)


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


def _fail(reason):
    return AlignmentError(f"The flash and no-flash photos do not show the same spot ({reason}). {_ADVICE}")


def _estimate(grey_f, grey_n, streaks, *, detector, feature_side, ecc_side, max_features, ratio, ransac_px,
              min_inliers, min_blocks, min_correlation, min_overlap, refine, ecc_iterations, strategy):
    """Stages 1 to 3 and the correlation guard on one kind of structure image (``streaks``: see :func:`_structure`).

    Returns (homography, inlier src, inlier dst, candidate count, method,
    correlation), full-resolution pixels; raises :class:`AlignmentError`.
    """
    shape_f, shape_n = grey_f.shape, grey_n.shape
    motion = "homography" if streaks is None else "similarity"
    estimate = None  # (homography, inlier src, inlier dst, candidate count, stage), full resolution
    if strategy != "blocks":  # feature stage on the feature grid
        grid = _grid(shape_f, feature_side)
        to_f, to_n = _to_grid(shape_f, grid), _to_grid(shape_n, grid)
        src, dst = _feature_matches(
            _structure(grey_f, grid, blur=0, streaks=streaks), _structure(grey_n, grid, blur=0, streaks=streaks),
            detector, max_features, ratio,
        )
        h_grid, inliers = _robust_fit(src, dst, ransac_px, motion)
        if h_grid is not None and inliers.sum() >= min_inliers and _overlap(h_grid, grid) >= min_overlap:
            h_full = _normalise(np.linalg.inv(to_f) @ h_grid @ to_n)
            estimate = (h_full, _from_grid(src[inliers], to_n), _from_grid(dst[inliers], to_f), len(src), "features")
        elif strategy == "features":
            raise _fail(f"only {int(inliers.sum())} consistent feature matches between them, {min_inliers} needed")
    if estimate is None:  # block stage, coarse to fine up to the ECC grid
        blocks = _block_homography(grey_f, grey_n, ecc_side, ransac_px / 2, min_blocks, streaks, motion)
        if blocks is None:
            raise _fail(f"fewer than {min_blocks} consistent matches between them")
        h_full, src_full, dst_full, inliers = blocks
        estimate = (h_full, src_full[inliers], dst_full[inliers], len(inliers), "blocks")
        grid = _grid(shape_f, ecc_side)
        h_grid = _normalise(_to_grid(shape_f, grid) @ h_full @ np.linalg.inv(_to_grid(shape_n, grid)))
        if _overlap(h_grid, grid) < min_overlap:
            raise _fail(f"they overlap by less than {min_overlap:.0%}")
    h_full, src_full, dst_full, n_matches, method = estimate

    # ECC refinement and the correlation measure on the ECC grid.
    grid = _grid(shape_f, ecc_side)
    to_f, to_n = _to_grid(shape_f, grid), _to_grid(shape_n, grid)
    a_ecc, b_ecc = _structure(grey_f, grid, blur=1, streaks=streaks), _structure(grey_n, grid, blur=1, streaks=streaks)
    h_ecc = _normalise(to_f @ h_full @ np.linalg.inv(to_n))
    if refine:
        refined = _refine_ecc(a_ecc, b_ecc, h_ecc, ecc_iterations, motion)
        if refined is not None:
            h_ecc, method = refined, method + "+ecc"
            h_full = _normalise(np.linalg.inv(to_f) @ h_ecc @ to_n)
    valid = _valid(h_ecc, grid, grid)
    correlation = _zncc(a_ecc, _warp(b_ecc, h_ecc, grid), valid)
    if correlation < min_correlation:
        raise _fail(f"after the best alignment found they still differ, correlation {correlation:.2f}")

    return h_full, src_full, dst_full, n_matches, method, correlation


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


def _corner_motion(h_full, shape_n, shape_f, ecc_side):
    """Largest corner displacement (``ecc_side`` grid pixels) of ``h_full`` against the frame-onto-frame map."""
    grid = _grid(shape_f, ecc_side)
    h = _normalise(_to_grid(shape_f, grid) @ h_full @ np.linalg.inv(_to_grid(shape_n, grid)))
    return float(np.abs(cv2.perspectiveTransform(_corners(grid), h) - _corners(grid)).max())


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


def align_pair(
    flash,
    noflash,
    *,
    detector="sift",
    feature_side=1000,
    ecc_side=512,
    max_features=2000,
    ratio=0.75,
    ransac_px=3.0,
    min_inliers=20,
    min_blocks=10,
    min_correlation=0.1,
    min_overlap=0.5,
    refine=True,
    ecc_iterations=100,
    strategy="auto",
):
    """Align the no-flash photo to the flash photo with a homography.

    Parameters
    ----------
    flash, noflash : Photo or (H, W, 3) ndarray of float
        The two photos (linear RGB); sizes may differ.
    detector : {'sift', 'orb'}, optional
        Keypoint detector of the feature stage.
    feature_side : int, optional
        Long side (pixels) at which keypoints are found.
    ecc_side : int, optional
        Long side (pixels) of the block matching, ECC refinement and the
        correlation measure.
    max_features : int, optional
        Keypoints per photo.
    ratio : float, optional
        Lowe's ratio-test threshold, in (0, 1).
    ransac_px : float, optional
        RANSAC inlier threshold in pixels at the feature scale (half of it
        at the block scale).
    min_inliers : int, optional
        Fewest feature inliers to accept the feature stage.
    min_blocks : int, optional
        Fewest consistent blocks to accept the block stage.
    min_correlation : float, optional
        Lowest accepted :attr:`Alignment.correlation`.
    min_overlap : float, optional
        Lowest accepted fraction of the flash photo covered.
    refine : bool, optional
        Refine with ECC.
    ecc_iterations : int, optional
        Iteration cap of the ECC refinement.
    strategy : {'auto', 'features', 'blocks'}, optional
        ``'auto'`` tries features, then blocks, and applies the motion prior
        (stage 5 of :mod:`server.capture._align`); the others use one stage
        only.

    Returns
    -------
    Alignment

    Raises
    ------
    AlignmentError
        The photos cannot be aligned: too few consistent matches, too little
        overlap or too low a correlation. The message tells the user to
        retake the pair.
    ValueError
        An argument is invalid.
    """
    a_lin, b_lin = _linear_of(flash, "flash"), _linear_of(noflash, "noflash")
    if detector not in DETECTORS:
        raise ValueError(f"detector must be one of {DETECTORS}, got {detector!r}")
    for name, value in (("feature_side", feature_side), ("ecc_side", ecc_side), ("max_features", max_features)):
        if not isinstance(value, int) or value < 64:
            raise ValueError(f"{name} must be an int >= 64, got {value!r}")
    if not 0 < ratio < 1:
        raise ValueError(f"ratio must be in (0, 1), got {ratio!r}")
    if not ransac_px > 0:
        raise ValueError(f"ransac_px must be positive, got {ransac_px!r}")
    if not 0 <= min_overlap <= 1:
        raise ValueError(f"min_overlap must be in [0, 1], got {min_overlap!r}")
    for name, value in (("min_inliers", min_inliers), ("min_blocks", min_blocks), ("ecc_iterations", ecc_iterations)):
        if not isinstance(value, int) or value < 4:
            raise ValueError(f"{name} must be an int >= 4, got {value!r}")
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    shape_f, shape_n = a_lin.shape[:2], b_lin.shape[:2]
    if min(shape_f) < 16 or min(shape_n) < 16:
        raise AlignmentError(
            f"The photos are too small to align ({shape_f[1]} x {shape_f[0]} and {shape_n[1]} x {shape_n[0]} "
            "pixels). Take them at the camera's full resolution."
        )
    grey_f, grey_n = luminance(a_lin), luminance(b_lin)
    settings = dict(detector=detector, feature_side=feature_side, ecc_side=ecc_side, max_features=max_features,
                    ratio=ratio, ransac_px=ransac_px, min_inliers=min_inliers, min_blocks=min_blocks,
                    min_correlation=min_correlation, min_overlap=min_overlap, refine=refine,
                    ecc_iterations=ecc_iterations, strategy=strategy)
    streaks, found, first = None, None, None
    try:
        found = _estimate(grey_f, grey_n, None, **settings)
    except AlignmentError as error:  # retry on across-streak structure if the flash photo is streaked
        first, streaks = error, _streaks(grey_f, ecc_side)
        if streaks is not None:
            try:
                found = _estimate(grey_f, grey_n, streaks, **settings)
            except AlignmentError:
                streaks = None
    if strategy == "auto" and streaks is None:  # stage 5, the motion prior
        found = _prefer_near(grey_f, grey_n, found, ecc_side=ecc_side, ecc_iterations=ecc_iterations,
                             ransac_px=ransac_px, min_correlation=min_correlation, min_overlap=min_overlap)
    if found is None:
        raise first
    h_full, src_full, dst_full, n_matches, method, correlation = found
    streak_deg = None if streaks is None else float(np.degrees(np.arctan2(-streaks[1], streaks[0])) % 180.0)

    mapped = cv2.perspectiveTransform(src_full.reshape(-1, 1, 2).astype(np.float64), h_full).reshape(-1, 2)
    errors = np.linalg.norm(mapped - dst_full, axis=-1)
    mask = _valid(h_full, shape_n, shape_f)
    return Alignment(
        homography=h_full,
        warped=_warp(b_lin, h_full, shape_f),
        mask=mask,
        n_matches=int(n_matches),
        n_inliers=len(src_full),
        residual_px=float(np.median(errors)),
        correlation=correlation,
        overlap=float(mask.mean()),
        method=method,
        streak_deg=streak_deg,
    )
