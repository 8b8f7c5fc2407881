"""Step 1a: the two-shot method's own input checks, the flash's light and the material's stationarity.

The two-shot method needs what :mod:`server.capture` cannot judge alone:

- the flash must visibly light the sample: the flash / no-flash ratio has to
  show the flash's bright spot (fall-off plus highlight), else
  :class:`NoHighlight` (:func:`check_highlight`; the spot is found by
  :func:`server.capture.find_highlight`);
- the material must look alike in every tile (stationarity): tiles whose
  colour or contrast in the guide differ from the master's, or which match
  it much worse than the others, are reported by :func:`stationarity_issue`
  as a warning; the result still arrives, with low confidence there.
"""

from __future__ import annotations

import cv2
import numpy as np

from server.capture import CaptureError, Issue, find_highlight, luminance

__all__ = ["NoHighlight", "highlight_contrast", "check_highlight", "tile_statistics", "stationarity_issue",
           "MIN_HIGHLIGHT_CONTRAST", "RATIO_SIGMA", "RATIO_PERCENTILES", "STATIONARITY_LIMITS"]

MIN_HIGHLIGHT_CONTRAST = 0.25
"""Smallest log contrast of the blurred flash / no-flash ratio (see :func:`highlight_contrast`)."""

RATIO_SIGMA = 2.0 / 64
"""Blur of the flash / no-flash ratio in :func:`highlight_contrast`: 2 pixels of its 64-pixel thumbnail."""

RATIO_PERCENTILES = (10, 99)
"""Percentiles of the blurred ratio whose log ratio is the contrast of :func:`highlight_contrast`."""

STATIONARITY_LIMITS = {"chroma": 0.2, "contrast": 0.6, "cost": 1.3}
"""When a tile counts as unlike the master (see :func:`stationarity_issue`)."""


class NoHighlight(CaptureError):
    """The flash photo shows no flash light: the flash / no-flash ratio is flat."""

    code = "no_highlight"


def highlight_contrast(flash, guide, mask=None):
    """Log contrast of the flash's light in the photo: how much the flash / no-flash ratio varies.

    Parameters
    ----------
    flash, guide : (H, W, 3) ndarray
        Linear flash photo and the aligned no-flash photo.
    mask : (H, W) ndarray of bool, optional
        Pixels where the guide has data.

    Returns
    -------
    contrast : float
        ``log(p99 / p10)`` of the ratio of luminances, blurred on a 64-pixel
        thumbnail (:func:`server.capture.find_highlight` with
        :data:`RATIO_SIGMA` and :data:`RATIO_PERCENTILES`). A flash at the
        camera makes a bright spot: fall-off alone gives about 0.7 at a 28 mm
        field of view, a highlight more; a photo without flash light stays
        near 0.
    peak : (float, float)
        (row, col) of the ratio's maximum as fractions of the image size.
    """
    lum_f = luminance(np.asarray(flash, np.float32))
    lum_g = luminance(np.asarray(guide, np.float32))
    valid = np.ones(lum_f.shape, np.float32) if mask is None else np.asarray(mask, np.float32)
    side = 64.0 / max(lum_f.shape)
    size = (max(4, round(lum_f.shape[1] * side)), max(4, round(lum_f.shape[0] * side)))
    small = [cv2.resize(a, size, interpolation=cv2.INTER_AREA) for a in (lum_f * valid, lum_g * valid, valid)]
    eps = 1e-4 + 1e-3 * float(np.mean(small[1]))
    ratio = (small[0] + eps) / (small[1] + eps)
    keep = small[2] > 0.99
    if not keep.any():
        return 0.0, (0.5, 0.5)
    spot = find_highlight(ratio, sigma=RATIO_SIGMA, valid=keep, percentiles=RATIO_PERCENTILES)
    return spot.contrast, (spot.peak[0] / ratio.shape[0], spot.peak[1] / ratio.shape[1])


def check_highlight(flash, guide, mask=None, *, min_contrast=MIN_HIGHLIGHT_CONTRAST):
    """Raise :class:`NoHighlight` when the flash photo shows no flash light.

    Returns
    -------
    dict
        ``{"contrast": ..., "peak": [row, col]}`` (fractions) when it does.
    """
    contrast, peak = highlight_contrast(flash, guide, mask)
    if contrast < min_contrast:
        issue = Issue("no_highlight", "error",
                      "The flash photo shows no light from the flash: it looks just like the no-flash photo. "
                      "Force the flash on, hold the phone straight above the surface so the bright flash spot "
                      "is in view, and take the flash photo again.", contrast, min_contrast, "pair")
        raise NoHighlight(issue.message, issue=issue)
    return {"contrast": contrast, "peak": list(peak)}


def tile_statistics(guide, structure, tiling):
    """Per-tile appearance of the guide: log chromaticity (T, 2) and log contrast (T,).

    Chromaticity is ``log(R / G)``, ``log(B / G)`` of the tile's mean colour,
    unaffected by the brightness of the room light; contrast is the log
    standard deviation of the structure image (:func:`server.capture.structure_image`).
    """
    guide = np.asarray(guide, np.float64)
    chroma, contrast = [], []
    for t in range(tiling.n_tiles):
        window = tiling.window(t)
        mean = guide[window].reshape(-1, 3).mean(axis=0) + 1e-4
        chroma.append(np.log([mean[0] / mean[1], mean[2] / mean[1]]))
        contrast.append(np.log(float(np.std(structure[window])) + 1e-6))
    return np.array(chroma), np.array(contrast)


def stationarity_issue(guide, structure, tile_costs, tiling, *, limits=STATIONARITY_LIMITS):
    """A warning when some tiles do not look like the master tile.

    A tile is *unlike* the master when its colour, its contrast or how well it
    matches the master differs by more than ``limits``: the log-chromaticity
    distance (``chroma``), the absolute log contrast ratio (``contrast``) or
    the ratio of its mean match distance to the median over the other tiles
    (``cost``).

    Parameters
    ----------
    guide : (H, W, 3) ndarray
        Aligned no-flash photo at the working resolution.
    structure : (H, W) ndarray
        Its structure image.
    tile_costs : (T,) array_like
        Mean Hamming distance of each tile's best matches to the master tile.
    tiling : Tiling
    limits : dict
        ``chroma``, ``contrast``, ``cost`` as above.

    Returns
    -------
    Issue or None
        Code ``not_stationary``, severity warning; ``value`` is the fraction
        of unlike tiles.
    """
    chroma, contrast = tile_statistics(guide, structure, tiling)
    costs = np.asarray(tile_costs, np.float64)
    m = tiling.master
    others = np.arange(tiling.n_tiles) != m
    typical = float(np.median(costs[others])) if others.any() else 0.0
    unlike = ((np.linalg.norm(chroma - chroma[m], axis=1) > limits["chroma"])
              | (np.abs(contrast - contrast[m]) > limits["contrast"])
              | (costs > limits["cost"] * max(typical, 1.0)))
    fraction = float(np.mean(unlike[others])) if others.any() else 0.0
    if fraction == 0.0:
        return None
    return Issue("not_stationary", "warning",
                 f"{fraction:.0%} of the photo does not look like the rest (the two-shot method assumes the "
                 "same material everywhere). The result is still computed; the confidence map shows where it "
                 "is a guess. For a better result, frame a uniform patch of the material.",
                 fraction, None, "pair")
