"""Does the photo show one material everywhere? The stationarity measure every method warns with.

The photo methods summarise the material in one tile (one-shot) or spread a
master tile over the photo (two-shot), so a photo with separate regions,
objects or large carvings gives maps that are a guess there.
:func:`stationarity_map` cuts the image into a grid of ``tile``-pixel tiles
and compares each tile with a reference tile (the medoid: the tile most
like all the others, or the one the caller names) by

- colour: the distance of the tiles' log chromaticities
  ``(log R/G, log B/G)`` of their mean colour (the room light's brightness
  and the flash fall-off cancel), over :data:`UNLIKE_LIMITS` ``chroma``;
- contrast: the absolute log ratio of the standard deviation of the log
  luminance once its blur by an eighth of a tile is removed (the shading
  cancels; plus :data:`CONTRAST_FLOOR`), over ``contrast``.

A tile past either limit is *unlike*; ``fraction`` is the share of the
image in unlike tiles, and above :data:`NOT_STATIONARY_AREA`
:func:`stationarity_issue` warns ``not_stationary``. On the repository's
13 real flash photos (256 px, 64-px tiles) the stationary ones (asphalt,
plaster, plain and speckled surfaces, a spotted fabric) are at 0; the
carved wood 0.44-0.75, the warning sign 0.5, the strap 0.88 and the peeling
paint 0.25; the tufted leather and the marble with pale patches stay
below (their tiles differ in layout, not in colour or contrast). The towel
pair's no-flash photo is at 0.12.

Examples
--------
>>> import numpy as np
>>> texture = 0.8 + 0.4 * np.random.default_rng(0).random((128, 256, 1))
>>> image = texture * np.array([0.3, 0.2, 0.1])
>>> stationarity_map(image, 64).fraction
0.0
>>> image[:, 192:] = texture[:, 192:] * np.array([0.1, 0.2, 0.3])   # another colour in the last tiles
>>> stationarity_map(image, 64).fraction
0.25
"""

from __future__ import annotations

import typing

import cv2
import numpy as np

from ._checks import Issue
from ._colour import luminance

__all__ = ["Stationarity", "stationarity_map", "stationarity_issue", "UNLIKE_LIMITS", "NOT_STATIONARY_AREA"]

UNLIKE_LIMITS = {"chroma": 0.2, "contrast": 0.6}
"""When a tile is unlike the reference: log-chromaticity distance and absolute log contrast ratio."""

NOT_STATIONARY_AREA = 0.2
"""Share of the image in unlike tiles above which :func:`stationarity_issue` warns."""

CONTRAST_FLOOR = 0.01
"""Added to a tile's detail contrast before its log: plain tiles compare as plain, whatever their noise."""


class Stationarity(typing.NamedTuple):
    """What :func:`stationarity_map` found.

    Attributes
    ----------
    likeness : (H, W) ndarray of float32
        1 where the pixel's tile looks like the reference tile, 0 where it is unlike.
    fraction : float
        Share of the (valid) image in unlike tiles, in [0, 1].
    tiles : int
        Tiles compared.
    """

    likeness: np.ndarray
    fraction: float
    tiles: int


def _spans(length, tile):
    return [(int(s[0]), int(s[-1]) + 1) for s in np.array_split(np.arange(length), max(1, length // tile))]


def stationarity_map(image, tile, *, valid=None, reference=None, limits=UNLIKE_LIMITS):
    """Which parts of an image do not look like the rest (the module docstring).

    Parameters
    ----------
    image : (H, W, 3) ndarray
        Linear RGB: a no-flash photo, or a flash photo over its shading.
    tile : int
        Side of the grid's tiles in pixels (the method's tile); the grid
        spreads the remainder over the tiles.
    valid : (H, W) ndarray of bool, optional
        Pixels with data; tiles less than half valid are not compared.
    reference : (int, int), optional
        A (row, col) pixel whose tile is the reference (the two-shot
        master); default the medoid tile.
    limits : dict
        ``chroma`` and ``contrast``, as :data:`UNLIKE_LIMITS`.

    Returns
    -------
    Stationarity
    """
    image = np.asarray(image, np.float32)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3), got shape {image.shape}")
    if not isinstance(tile, (int, np.integer)) or tile < 8:
        raise ValueError(f"tile must be an integer of at least 8 pixels, got {tile!r}")
    rows, cols = image.shape[:2]
    valid = np.ones((rows, cols), bool) if valid is None else np.asarray(valid, bool)
    lum = np.maximum(luminance(image), 0.0) + 1e-4
    detail = np.log(lum) - np.log(cv2.GaussianBlur(lum, (0, 0), tile / 8.0))
    windows = [(r, c) for r in _spans(rows, tile) for c in _spans(cols, tile)]
    chroma, contrast, used = [], [], []
    for (r0, r1), (c0, c1) in windows:
        keep = valid[r0:r1, c0:c1]
        used.append(keep.mean() >= 0.5)
        mean = np.maximum(image[r0:r1, c0:c1][keep].mean(axis=0), 0.0) + 1e-4 if keep.any() else np.ones(3)
        chroma.append(np.log([mean[0] / mean[1], mean[2] / mean[1]]))
        contrast.append(np.log(float(detail[r0:r1, c0:c1][keep].std()) + CONTRAST_FLOOR) if keep.any() else 0.0)
    features = np.column_stack([np.array(chroma) / limits["chroma"], np.array(contrast) / limits["contrast"]])
    used = np.array(used)
    likeness = np.ones((rows, cols), np.float32)
    if used.sum() < 2:
        return Stationarity(likeness, 0.0, int(used.sum()))
    if reference is None:
        distance = np.abs(features[used][:, None] - features[used][None]).max(axis=2)
        ref = np.flatnonzero(used)[int(np.argmin(distance.sum(axis=1)))]
    else:
        ref = next(i for i, ((r0, r1), (c0, c1)) in enumerate(windows)
                   if r0 <= reference[0] < r1 and c0 <= reference[1] < c1)
    unlike = (np.linalg.norm(features[:, :2] - features[ref, :2], axis=1) > 1.0) | (
        np.abs(features[:, 2] - features[ref, 2]) > 1.0)
    unlike &= used
    for ((r0, r1), (c0, c1)), bad in zip(windows, unlike):
        if bad:
            likeness[r0:r1, c0:c1] = 0.0
    area = valid & (likeness < 1)
    fraction = float(area.sum() / max(valid.sum(), 1))
    return Stationarity(likeness, round(fraction, 4), int(used.sum()))


def stationarity_issue(stationarity, *, photo="flash", where=""):
    """The ``not_stationary`` warning when more than :data:`NOT_STATIONARY_AREA` of the image is unlike, else None.

    Parameters
    ----------
    stationarity : Stationarity
    photo : {"flash", "noflash", "pair"}
        The photo the finding is about.
    where : str
        How the result shows the unlike parts, a sentence (e.g. the two-shot tint); optional.
    """
    fraction = stationarity.fraction
    if fraction <= NOT_STATIONARY_AREA:
        return None
    return Issue("not_stationary", "warning",
                 f"{fraction:.0%} of the photo does not look like the rest (separate regions, objects, carvings or "
                 "large patterns), and the method assumes one material everywhere, so the maps are a guess there. "
                 f"{where + ' ' if where else ''}For a better result, frame a uniform patch of the material.",
                 fraction, NOT_STATIONARY_AREA, photo)
