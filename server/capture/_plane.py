"""Placing one photo of a flat sample on another taken from elsewhere: :func:`match_plane`.

The photos of a multi-flash series look at the same plane from places tens
of degrees apart, each under its own flash, so the pair alignment of
:func:`server.capture.align_pair` (a re-take from the same place) does not
apply. Both photos are compared as structure images
(:mod:`server.capture._align_structure`: log luminance with its local mean
removed and its local contrast normalised, which cancels flash fall-off,
vignetting and exposure) with the flash highlight and clipped pixels
masked out (:func:`feature_mask`: the highlight moves with the camera and
would match itself, not the sample).

1. SIFT [1]_ keypoints on both, Lowe's ratio test, a robust homography
   (``cv2.USAC_MAGSAC``); where too few matches pass the ratio test (a
   repeating pattern, whose features all look alike), mutual nearest
   neighbours instead, among which the robust fit finds the consistent set
   (on a perfectly periodic pattern possibly shifted by whole periods,
   which leaves the texture aligned); where both fail (views tens of
   degrees apart), the photo seen more obliquely in a few directions, as
   ASIFT [2]_ does;
2. the photo warped by it onto the reference, keypoints again and matches
   kept only near where the first homography puts them, a second robust
   fit: the perspective between the two views no longer hurts the
   descriptors, so the second set is larger and more precise.

References
----------
.. [1] D. G. Lowe, "Distinctive image features from scale-invariant
   keypoints", IJCV 60(2), 2004.
.. [2] J.-M. Morel and G. Yu, "ASIFT: A new framework for fully affine
   invariant image comparison", SIAM J. Imaging Sciences 2(2), 2009.

Conventions: points are OpenCV pixel coordinates ``(x, y) = (col, row)``;
the homography maps the photo's full-resolution pixels to the reference's,
``[x_r, y_r, 1] ~ H @ [x_p, y_p, 1]``.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from ._align_grid import _corners, _grid, _normalise, _to_grid
from ._align_matches import _as_u8
from ._align_structure import _structure
from ._colour import luminance
from ._errors import NoOverlap
from ._masks import CLIP_LEVEL, clipped_mask

__all__ = ["PlaneMatch", "match_plane", "plane_overlap", "feature_mask", "MIN_INLIERS", "MIN_OVERLAP"]

FEATURE_SIDE = 1600
"""Long side (pixels) of the grids the keypoints are found on."""
MAX_FEATURES = 5000
RATIO = 0.8
"""Lowe's ratio test."""
MIN_INLIERS = 24
"""Fewest inlier matches that place a photo."""
MIN_OVERLAP = 0.3
"""Share of a photo that must land inside the reference for :func:`plane_overlap` to pass."""
HIGHLIGHT_SIGMA = 0.015
"""Gaussian sigma (fraction of the long side) of the luminance the highlight spot is found in."""
HIGHLIGHT_CONTRAST = 0.7
"""Log ratio of the blurred maximum over the median above which a photo has a highlight spot to mask."""
TILTS = (1.5, 2.2)
"""Extra obliquities (1 / cos of about 48 and 63 degrees) a photo is seen at when direct matching fails."""
TILT_ANGLES = tuple(np.radians([0.0, 45.0, 90.0, 135.0]))
"""Directions of those obliquities."""
_REMATCH_RADIUS = 8.0
"""Grid pixels within which second-round matches must land where the first homography puts them."""

_ADVICE = ("Keep most of the sample in view in every shot, and move the phone by a few tens of degrees between "
           "shots rather than to another spot.")


@dataclasses.dataclass(frozen=True)
class PlaneMatch:
    """Where a photo lands on the reference photo.

    Attributes
    ----------
    homography : (3, 3) ndarray of float64
        Photo pixels to reference pixels (full resolution), ``H[2, 2] == 1``.
    photo_points, reference_points : (M, 2) ndarray of float64
        The inlier correspondences (full-resolution pixels).
    matches : int
        Ratio-test matches of the second round.
    overlap : float
        Share of the photo's area that lands inside the reference photo, in [0, 1].
    rms_px : float
        Root-mean-square distance (reference pixels) of the inliers from the homography.
    """

    homography: np.ndarray
    photo_points: np.ndarray
    reference_points: np.ndarray
    matches: int
    overlap: float
    rms_px: float

    @property
    def inliers(self):
        """Number of inlier correspondences."""
        return len(self.photo_points)


def feature_mask(image, *, clip_level=CLIP_LEVEL):
    """Pixels of a flash photo keypoints may come from: neither clipped nor in the flash's highlight spot.

    The spot is where the luminance, blurred by :data:`HIGHLIGHT_SIGMA` of the
    long side, exceeds the geometric mean of its median and its maximum, in
    photos whose blurred maximum stands out (:data:`HIGHLIGHT_CONTRAST`);
    spot and clipped pixels are grown by 2 % and 1 % of the long side.

    Parameters
    ----------
    image : (H, W, 3) ndarray
        Linear RGB.
    clip_level : float
        Linear value at or above which a channel counts as clipped.

    Returns
    -------
    (H, W) ndarray of bool
    """
    lum = luminance(np.asarray(image, np.float32))
    side = max(lum.shape)
    blurred = cv2.GaussianBlur(lum, (0, 0), HIGHLIGHT_SIGMA * side, borderType=cv2.BORDER_REFLECT)
    median, peak = max(float(np.median(blurred)), 1e-6), float(blurred.max())
    masked = np.zeros(lum.shape, np.uint8)
    if np.log(max(peak, 1e-6) / median) > HIGHLIGHT_CONTRAST:
        masked |= _grow(blurred > np.sqrt(median * peak), 0.02 * side)
    masked |= _grow(clipped_mask(image, clip_level, axis=-1), 0.01 * side)
    return masked == 0


def _grow(mask, radius):
    size = 2 * max(1, round(radius)) + 1
    return cv2.dilate(mask.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))


def _keypoints(structure, mask):
    sift = cv2.SIFT_create(nfeatures=MAX_FEATURES)
    keys, descriptors = sift.detectAndCompute(_as_u8(structure), mask.astype(np.uint8) * 255)
    points = np.float32([k.pt for k in keys]).reshape(-1, 2)
    return points, descriptors


def _ratio_matches(photo, reference):
    """Ratio-test matches between two (points, descriptors): (photo points, reference points)."""
    (p_pts, p_desc), (r_pts, r_desc) = photo, reference
    if p_desc is None or r_desc is None or len(p_pts) < 2 or len(r_pts) < 2:
        return np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32)
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(p_desc, r_desc, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < RATIO * p[1].distance]
    return (np.float32([p_pts[m.queryIdx] for m in good]).reshape(-1, 2),
            np.float32([r_pts[m.trainIdx] for m in good]).reshape(-1, 2))


def _mutual_matches(photo, reference):
    """Mutual nearest neighbours (no ratio test): for repeating patterns, whose features all look alike."""
    (p_pts, p_desc), (r_pts, r_desc) = photo, reference
    if p_desc is None or r_desc is None or len(p_pts) < 2 or len(r_pts) < 2:
        return np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32)
    good = cv2.BFMatcher(cv2.NORM_L2, crossCheck=True).match(p_desc, r_desc)
    return (np.float32([p_pts[m.queryIdx] for m in good]).reshape(-1, 2),
            np.float32([r_pts[m.trainIdx] for m in good]).reshape(-1, 2))


def _fit(src, dst, threshold):
    if len(src) < 4:
        return None, np.zeros(len(src), bool)
    h, inliers = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, threshold, maxIters=10000, confidence=0.9999)
    if h is None or not np.isfinite(h).all() or abs(h[2, 2]) < 1e-12:
        return None, np.zeros(len(src), bool)
    return _normalise(h), inliers.ravel().astype(bool)


def _landed_share(h, shape, reference_shape):
    """Share of a ``shape`` image's area that ``h`` puts inside a ``reference_shape`` image (0 if degenerate)."""
    quad = cv2.perspectiveTransform(_corners(shape).astype(np.float64), h).astype(np.float32)
    if not np.isfinite(quad).all() or not cv2.isContourConvex(quad):
        return 0.0
    area = abs(cv2.contourArea(quad))
    if area <= 0:
        return 0.0
    inter, _ = cv2.intersectConvexConvex(quad.reshape(-1, 2), _corners(reference_shape).reshape(-1, 2))
    return float(np.clip(inter / area, 0.0, 1.0))


def _tilted(structure, mask, tilt, angle):
    """The structure image (and mask) as seen ``tilt`` times more obliquely along ``angle``, and that affine map (3 x 3)."""
    rows, cols = structure.shape
    centre = np.array([[1.0, 0, (cols - 1) / 2.0], [0, 1.0, (rows - 1) / 2.0], [0, 0, 1.0]])
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])
    affine = centre @ rotation.T @ np.diag([1.0, 1.0 / tilt, 1.0]) @ rotation @ np.linalg.inv(centre)
    warp = lambda image, flags: cv2.warpAffine(image, affine[:2], (cols, rows), flags=flags)
    return warp(structure, cv2.INTER_AREA), warp(mask.astype(np.uint8), cv2.INTER_NEAREST) > 0, affine


def _first_round(structure, mask, keys_r, threshold, grid_r):
    """First homography (grid pixels, photo -> reference) and its inliers, or (None, best inlier count).

    Ratio-test matches, then mutual nearest neighbours, then the photo seen
    more obliquely (:data:`TILTS` x :data:`TILT_ANGLES`, the affine
    simulation of ASIFT [2]_) when the views differ too much for the
    descriptors.
    """
    keys_p = _keypoints(structure, mask)
    best, most = None, 0
    for matcher in (_ratio_matches, _mutual_matches):
        h, inliers = _fit(*matcher(keys_p, keys_r), threshold)
        if h is not None and inliers.sum() >= MIN_INLIERS and _landed_share(h, structure.shape, grid_r) > 0:
            return h, int(inliers.sum())
    for tilt in TILTS:
        for angle in TILT_ANGLES:
            image, tilted_mask, affine = _tilted(structure, mask, tilt, angle)
            h, inliers = _fit(*_ratio_matches(_keypoints(image, tilted_mask), keys_r), threshold)
            if h is None or inliers.sum() < max(most + 1, MIN_INLIERS):
                continue
            h = _normalise(h @ affine)
            if _landed_share(h, structure.shape, grid_r) > 0:
                best, most = h, int(inliers.sum())
    return best, most


def match_plane(reference, photo, *, reference_mask=None, photo_mask=None, side=FEATURE_SIDE, name="the photo"):
    """The homography taking ``photo`` onto ``reference``, two photos of the same flat sample (module docstring).

    Parameters
    ----------
    reference, photo : (H, W, 3) ndarray
        Linear RGB images (sizes may differ).
    reference_mask, photo_mask : (H, W) ndarray of bool, optional
        Pixels keypoints may come from; default :func:`feature_mask` of each.
    side : int
        Long side (pixels) of the grids the keypoints are found on.
    name : str
        How the error message names the photo.

    Returns
    -------
    PlaneMatch

    Raises
    ------
    server.capture.NoOverlap
        Too few consistent matches (:data:`MIN_INLIERS`), or a degenerate homography.
    """
    reference, photo = np.asarray(reference, np.float32), np.asarray(photo, np.float32)
    reference_mask = feature_mask(reference) if reference_mask is None else np.asarray(reference_mask, bool)
    photo_mask = feature_mask(photo) if photo_mask is None else np.asarray(photo_mask, bool)
    grid_r, grid_p = _grid(reference.shape[:2], side), _grid(photo.shape[:2], side)
    to_r, to_p = _to_grid(reference.shape[:2], grid_r), _to_grid(photo.shape[:2], grid_p)
    struct_r = _structure(luminance(reference), grid_r, blur=0)
    struct_p = _structure(luminance(photo), grid_p, blur=0)
    small = lambda mask, grid: cv2.resize(mask.astype(np.uint8), grid[::-1], interpolation=cv2.INTER_NEAREST) > 0
    keys_r = _keypoints(struct_r, small(reference_mask, grid_r))
    h, inliers = _first_round(struct_p, small(photo_mask, grid_p), keys_r, 0.004 * max(grid_r), grid_r)
    if h is None:
        raise NoOverlap(f"{name.capitalize()} could not be placed on the first photo ({inliers} consistent "
                        f"matches, {MIN_INLIERS} needed). {_ADVICE}")
    # second round on the photo warped onto the reference: the perspective between the views is gone
    warped = cv2.warpPerspective(struct_p, h, grid_r[::-1], flags=cv2.INTER_LINEAR)
    warped_mask = cv2.warpPerspective(small(photo_mask, grid_p).astype(np.uint8), h, grid_r[::-1],
                                      flags=cv2.INTER_NEAREST) > 0
    src2, dst2 = _ratio_matches(_keypoints(warped, warped_mask), keys_r)
    near = np.linalg.norm(src2 - dst2, axis=1) < _REMATCH_RADIUS
    back = cv2.perspectiveTransform(src2[near].reshape(-1, 1, 2).astype(np.float64), np.linalg.inv(h)).reshape(-1, 2)
    h2, inliers2 = _fit(back.astype(np.float32), dst2[near], 0.002 * max(grid_r))
    matches = int(near.sum())
    if h2 is None or inliers2.sum() < MIN_INLIERS:
        raise NoOverlap(f"{name.capitalize()} could not be placed on the first photo (its matches do not agree "
                        f"once it is laid onto the first). {_ADVICE}")
    h, src, dst, inliers = h2, back, dst2[near], inliers2
    full = _normalise(np.linalg.inv(to_r) @ h @ to_p)
    photo_points = cv2.perspectiveTransform(src[inliers].reshape(-1, 1, 2).astype(np.float64),
                                            np.linalg.inv(to_p)).reshape(-1, 2)
    reference_points = cv2.perspectiveTransform(dst[inliers].reshape(-1, 1, 2).astype(np.float64),
                                                np.linalg.inv(to_r)).reshape(-1, 2)
    overlap = _landed_share(full, photo.shape[:2], reference.shape[:2])
    if overlap == 0.0:
        raise NoOverlap(f"{name.capitalize()} could not be placed on the first photo (the matches give no "
                        f"consistent view of the sample). {_ADVICE}")
    predicted = cv2.perspectiveTransform(photo_points.reshape(-1, 1, 2), full).reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum((predicted - reference_points) ** 2, axis=1))))
    return PlaneMatch(full, photo_points, reference_points, matches, overlap, rms)


def plane_overlap(reference, photo):
    """How much of ``photo`` lands on ``reference`` (two :class:`server.capture.Photo` objects), for a shot's check.

    Returns
    -------
    dict
        ``{"overlap": share of the photo inside the reference in [0, 1],
        "inliers": int, "ok": bool, "message": str}``; ``ok`` when the photo
        is placed and at least :data:`MIN_OVERLAP` of it lands on the reference.
    """
    try:
        found = match_plane(reference.linear, photo.linear)
    except NoOverlap as error:
        return {"overlap": 0.0, "inliers": 0, "ok": False, "message": error.message}
    ok = found.overlap >= MIN_OVERLAP
    message = (f"{100 * found.overlap:.0f} % of this shot shows the part of the sample in the first shot."
               if ok else f"Only {100 * found.overlap:.0f} % of this shot shows the part of the sample in the "
                          f"first shot. {_ADVICE}")
    return {"overlap": round(found.overlap, 3), "inliers": found.inliers, "ok": ok, "message": message}
