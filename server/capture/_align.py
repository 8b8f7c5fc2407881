"""Aligning the no-flash photo of a pair to the flash photo: :func:`align_pair`.

Conventions: points are OpenCV pixel coordinates ``(x, y) = (col, row)`` with
pixel centres at integers. The homography ``H`` maps a no-flash point to the
flash photo, ``[x_f, y_f, 1] ~ H @ [x_n, y_n, 1]``, in full-resolution pixels
of each photo; ``cv2.warpPerspective(noflash, H, flash_size)`` resamples the
no-flash photo onto the flash photo's pixel grid.

The two photos differ in lighting, not just position, so both are compared
as *structure images* (:mod:`server.capture._align_structure`), which cancel
smooth multiplicative shading and keep the texture. The stages:

1. **Features** (:mod:`server.capture._align_matches`): SIFT (or ORB)
   keypoints on the structure images at no more than ``feature_side``
   pixels, Lowe's ratio test, RANSAC homography.
2. **Blocks** (:mod:`server.capture._align_matches`), if features do not
   give enough inliers: phase-correlated blocks, coarse to fine up to
   ``ecc_side``, from a global phase correlation.
3. **ECC refinement** (:mod:`server.capture._align_ecc`) of the structure
   images at no more than ``ecc_side`` pixels, kept only within a small
   trust region and if it raises the correlation.
4. **Quality**: the median reprojection error of the correspondences, and
   the zero-mean normalised correlation of the aligned structure images.
   Unrelated photos give a correlation near 0; below ``min_correlation``
   the pair is rejected.
5. **Motion prior** (:mod:`server.capture._align_prior`; ``strategy='auto'``,
   not after the across-streak retry below): a near-identity estimate on
   edge structure, preferred unless the estimate of stages 1 to 3 is the
   same solution or clearly better. Periodic multi-material patterns that
   swap polarity between the lightings need it.

Brushed metal and other strongly anisotropic materials defeat the plain
structure images (their flash photo shows streaks the guide does not). A
pair that fails the stages above is therefore tried once more on
*across-streak structure* when the flash photo has a dominant orientation
(:func:`~server.capture._align_structure._streaks`). That structure is
sparse (the scratches), so the retry fits a *similarity* (rotation, scale,
shift) where the first attempt fits a homography, and ECC refines it by a
Euclidean correction (hand-held re-takes from above are nearly
similarities). On 192 x 256 brushed metal captures with few scratches
(``server.synth.brushed_metal`` defaults, four seeds, brushed at 0 and 35
degrees) homographies fitted to the same blocks are off by 1.2 to 6.7
pixels on average, similarities by 0.4 to 3.2; on the benchmark's metals at
that size by 0.6 and 1.1 against 0.35 and 0.6. The retry runs the same
stages with the same guards (different spots of brushed metal correlate at
most about 0.05 on it); when it fails too, the first attempt's error is
raised.

The stages share the grids, homography helpers and correlation measure of
:mod:`server.capture._align_grid`.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from ._align_ecc import _refine_ecc
from ._align_grid import _from_grid, _grid, _normalise, _overlap, _to_grid, _valid, _warp, _zncc
from ._align_matches import _block_homography, _feature_matches, _robust_fit
from ._align_prior import _prefer_near
from ._align_structure import _streaks, _structure
from ._colour import luminance
from ._errors import AlignmentError
from ._photo import Photo

__all__ = ["Alignment", "align_pair", "DETECTORS", "STRATEGIES"]

DETECTORS = ("sift", "orb")
"""Keypoint detectors :func:`align_pair` can use."""

STRATEGIES = ("auto", "features", "blocks")
"""Initial estimates :func:`align_pair` can use: features then blocks, or one of them."""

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
        (stage 5, :mod:`server.capture._align_prior`); the others use one stage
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
