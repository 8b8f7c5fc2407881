"""Which pixels of a photo are clipped or dark, and where its flash highlight is.

Every reconstruction method needs the same three answers about its photos:
which values the camera clipped (they only say "at least this bright"), which
are too dark to take a logarithm of, and where the flash's bright spot is and
how much it stands out. They are answered here, once, on linear images:

- :func:`clipped_mask`: a value is clipped when it is at or above ``level``
  (:data:`CLIP_LEVEL`, about sRGB 253/255, for photos decoded to [0, 1]; a
  raw white level for sensor codes);
- :func:`dark_mask`: a value is dark when it is at or below ``level``;
- :func:`find_highlight`: the peak of the image blurred by a Gaussian whose
  sigma is a fraction of the long side, and its log contrast against the
  image's typical level;
- :func:`off_centre_distance`: how far a pixel (such as that peak) lies from
  the image centre, in half-diagonals.

With ``axis`` the masks answer per pixel: a pixel is clipped (or dark) when
any of its values along ``axis`` is (``axis=-1``: any colour channel). NaN
values are neither clipped nor dark.

Examples
--------
>>> import numpy as np
>>> image = np.array([[[0.5, 0.5, 0.99], [0.2, 0.3, 0.4]]], np.float32)
>>> clipped_mask(image, axis=-1)
array([[ True, False]])
>>> dark_mask(image, 0.25)
array([[[False, False, False],
        [ True, False, False]]])
"""

from __future__ import annotations

import typing

import cv2
import numpy as np

__all__ = ["CLIP_LEVEL", "HIGHLIGHT_SIGMA", "Highlight", "clipped_mask", "dark_mask", "find_highlight",
           "off_centre_distance"]

CLIP_LEVEL = 0.98
"""Linear value at or above which a channel of a decoded photo counts as clipped (about sRGB 253/255)."""

HIGHLIGHT_SIGMA = 0.05
"""Default Gaussian sigma of :func:`find_highlight`, as a fraction of the image's long side."""

LEVEL_FLOOR = 1e-12
"""Both levels of :attr:`Highlight.contrast` are at least this (an unlit image has contrast 0, not NaN)."""


def _threshold_mask(values, axis):
    return values if axis is None else np.any(values, axis=axis)


def _check_level(level):
    if np.any(np.isnan(level)):
        raise ValueError(f"level must be a number (or an array of them), not NaN, got {level!r}")


def clipped_mask(image, level=CLIP_LEVEL, *, axis=None):
    """Where the camera clipped: values at or above ``level``.

    Parameters
    ----------
    image : ndarray
        Linear values, any shape and dtype (compared as they are, so a
        float32 image is compared with ``level`` in float32).
    level : float or ndarray
        Clipping level, in the units of ``image`` (:data:`CLIP_LEVEL` for a
        photo in [0, 1]); an array broadcasts against ``image`` (one level
        per tile, say).
    axis : int or tuple of int, optional
        Axes along which one clipped value marks the whole: ``-1`` makes a
        pixel of an (H, W, 3) image clipped when any channel is. None (the
        default) answers per value.

    Returns
    -------
    ndarray of bool
        ``image``'s shape, less ``axis``.

    Raises
    ------
    ValueError
        For a NaN ``level``.
    """
    _check_level(level)
    return _threshold_mask(np.asarray(image) >= level, axis)


HALO_RADII = 1.5
""":func:`clear_of_highlight` leaves out this many radii of the largest clipped spot around it."""


def clear_of_highlight(image, level=CLIP_LEVEL):
    """Pixels clear of the clipped highlight: not clipped, and outside a halo round the largest clipped spot.

    What a texture measure (:func:`server.capture.measure_lattice`) is given
    for a flash photo: the bright, unclipped ring round a clipped spot is not
    texture either. The halo's radius is :data:`HALO_RADII` times the
    largest clipped spot's (the radius of a disc of its area), plus 2 px.

    Parameters
    ----------
    image : (H, W, 3) ndarray
        Linear photo.
    level : float
        Clip level (:func:`clipped_mask`).

    Returns
    -------
    (H, W) ndarray of bool
    """
    import cv2

    clipped = clipped_mask(image, level, axis=-1).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(clipped, connectivity=8)
    if count < 2:
        return ~clipped.astype(bool)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    radius = int(np.ceil(HALO_RADII * np.sqrt(stats[largest, cv2.CC_STAT_AREA] / np.pi))) + 2
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    halo = cv2.dilate((labels == largest).astype(np.uint8), disc).astype(bool)
    return ~(halo | clipped.astype(bool))


def dark_mask(image, level, *, axis=None):
    """Where a photo is dark: values at or below ``level``.

    Parameters
    ----------
    image : ndarray
        Linear values, any shape and dtype (compared as they are).
    level : float or ndarray
        Darkness level, in the units of ``image``; there is no default, as
        what is too dark depends on the use (0 for a value that must have a
        logarithm, the floor of a log for one that must have a useful one).
    axis : int or tuple of int, optional
        Axes along which one dark value marks the whole (``-1``: any
        channel); None answers per value.

    Returns
    -------
    ndarray of bool
        ``image``'s shape, less ``axis``.

    Raises
    ------
    ValueError
        For a NaN ``level``.
    """
    _check_level(level)
    return _threshold_mask(np.asarray(image) <= level, axis)


class Highlight(typing.NamedTuple):
    """The flash's bright spot, found by :func:`find_highlight`.

    Attributes
    ----------
    contrast : float
        ``log(level / background)``, both floored at :data:`LEVEL_FLOOR`: 0
        for an evenly lit image, larger the more the spot stands out.
    peak : (int, int)
        (row, col) pixel of the blurred image's maximum (over the valid pixels).
    level : float
        The spot's level in the blurred image: its maximum, or the high percentile.
    background : float
        The typical level: the blurred image's median, or the low percentile.
    """

    contrast: float
    peak: tuple
    level: float
    background: float


def find_highlight(image, *, sigma=HIGHLIGHT_SIGMA, valid=None, percentiles=None):
    """The brightest blurred spot of an image and how much it stands out: the flash's highlight.

    The image (a photo's luminance, or a flash / no-flash ratio) is blurred by
    a Gaussian far wider than the texture, so only the flash's spot, its
    fall-off and slow shading remain; the spot is the blurred maximum and its
    contrast the log ratio

    .. math::

        c = \\log \\frac{\\max(L_{high}, \\epsilon)}{\\max(L_{low}, \\epsilon)}

    of the spot's level over the typical level (:data:`LEVEL_FLOOR` for
    :math:`\\epsilon`).

    Parameters
    ----------
    image : (M, N) ndarray
        Linear, non-negative; blurred in float32.
    sigma : float
        Gaussian sigma as a fraction of the long side, > 0.
    valid : (M, N) ndarray of bool, optional
        Pixels that count for the levels and the peak (the blur uses all).
    percentiles : (float, float), optional
        (low, high) percentiles of the valid blurred values for the typical
        and the spot's level, in [0, 100]: robust to a few stray bright
        pixels. None (the default): the median and the maximum.

    Returns
    -------
    Highlight
        Levels and contrast in float64.

    Raises
    ------
    ValueError
        For an image that is not 2-D, a ``sigma`` that is not positive, a
        ``valid`` of another shape or without a valid pixel, or percentiles
        outside [0, 100].

    Examples
    --------
    >>> rows, cols = np.mgrid[0:64, 0:96]
    >>> spot = 0.1 + np.exp(-((rows - 20.0) ** 2 + (cols - 70.0) ** 2) / 50.0)
    >>> found = find_highlight(spot, sigma=0.02)
    >>> found.peak, round(found.contrast, 2)
    ((20, 70), 2.27)
    """
    image = np.asarray(image, np.float32)
    if image.ndim != 2:
        raise ValueError(f"image must be 2-D (a luminance or a ratio), got shape {image.shape}")
    if not sigma > 0:
        raise ValueError(f"sigma must be a positive fraction of the long side, got {sigma!r}")
    if percentiles is not None and not all(0 <= q <= 100 for q in percentiles):
        raise ValueError(f"percentiles must be a (low, high) pair in [0, 100], got {percentiles!r}")
    blurred = cv2.GaussianBlur(image, (0, 0), sigma * max(image.shape), borderType=cv2.BORDER_REFLECT)
    if valid is None:
        values, candidates = blurred, blurred
    else:
        valid = np.asarray(valid, bool)
        if valid.shape != image.shape:
            raise ValueError(f"valid must have the image's shape {image.shape}, got {valid.shape}")
        if not valid.any():
            raise ValueError("valid must mark at least one pixel")
        values, candidates = blurred[valid], np.where(valid, blurred, -np.inf)
    if percentiles is None:
        background, level = np.median(values), values.max()
    else:
        background, level = (np.percentile(values, q) for q in percentiles)
    background, level = float(background), float(level)
    contrast = float(np.log(max(level, LEVEL_FLOOR) / max(background, LEVEL_FLOOR)))
    peak = np.unravel_index(int(np.argmax(candidates)), blurred.shape)
    return Highlight(contrast, (int(peak[0]), int(peak[1])), level, background)


def off_centre_distance(point, shape):
    """Distance of a (row, col) point from the centre of an image of ``shape``, in half-diagonals.

    Parameters
    ----------
    point : (float, float)
        (row, col), pixels.
    shape : (int, int)
        (rows, cols) of the image; its centre is ``((rows - 1) / 2, (cols - 1) / 2)``.

    Returns
    -------
    float
        0 at the centre, 1 at a corner (0 for a one-pixel image).

    Examples
    --------
    >>> off_centre_distance((0, 0), (5, 9)), off_centre_distance((2, 4), (5, 9))
    (1.0, 0.0)
    """
    rows, cols = (int(v) for v in shape[:2])
    half_diagonal = np.hypot((rows - 1) / 2.0, (cols - 1) / 2.0)
    if half_diagonal == 0:
        return 0.0
    return float(np.hypot(point[0] - (rows - 1) / 2.0, point[1] - (cols - 1) / 2.0) / half_diagonal)
