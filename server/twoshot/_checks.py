"""Step 1a: the two-shot method's own input check, the flash's light.

The two-shot method needs what :mod:`server.capture` cannot judge alone:

- the flash must visibly light the sample: the flash / no-flash ratio has to
  show the flash's bright spot (fall-off plus highlight), else
  :class:`NoHighlight` (:func:`check_highlight`; the spot is found by
  :func:`server.capture.find_highlight`).

Whether the material looks alike in every tile is the shared
:func:`server.capture.stationarity_map` of the guide, against the master
tile: its ``not_stationary`` warning, and confidence 0 in the unlike tiles.
"""

from __future__ import annotations

import cv2
import numpy as np

from server.capture import CaptureError, Issue, find_highlight, luminance

__all__ = ["NoHighlight", "highlight_contrast", "check_highlight", "MIN_HIGHLIGHT_CONTRAST", "RATIO_SIGMA",
           "RATIO_PERCENTILES"]

MIN_HIGHLIGHT_CONTRAST = 0.25
"""Smallest log contrast of the blurred flash / no-flash ratio (see :func:`highlight_contrast`)."""

RATIO_SIGMA = 2.0 / 64
"""Blur of the flash / no-flash ratio in :func:`highlight_contrast`: 2 pixels of its 64-pixel thumbnail."""

RATIO_PERCENTILES = (10, 99)
"""Percentiles of the blurred ratio whose log ratio is the contrast of :func:`highlight_contrast`."""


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
