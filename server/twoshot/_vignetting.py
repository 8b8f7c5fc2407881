"""Step 1a: the lens's vignetting, fitted to the no-flash guide.

The photos' vignetting (the lens darkening the corners) must be divided out
of the flash photo, or the fit explains it as a broad retro-reflective lobe.
:func:`estimate_vignetting` fits it to the guide, whose soft light leaves
mostly the lens's radial fall-off and a gentle directional gradient.
"""

from __future__ import annotations

import cv2
import numpy as np

from server.capture import dark_mask, luminance

__all__ = ["estimate_vignetting"]

def estimate_vignetting(guide, valid=None, *, max_loss=0.6):
    """The lens's radial fall-off, fitted to the no-flash guide photo.

    The guide's log luminance, blurred far beyond the texture (a 32-pixel
    thumbnail), is fitted by least squares with
    ``c0 + c1 x + c2 y + v2 rho**2 + v4 rho**4`` (x, y, rho in units of the
    centre-to-corner distance): the linear terms take the room light's
    gradient, the radial ones the vignetting ``V = exp(v2 rho**2 + v4 rho**4)``
    (1 at the centre).

    Parameters
    ----------
    guide : (H, W, 3) ndarray
        Linear no-flash photo (aligned to the flash photo).
    valid : (H, W) ndarray of bool, optional
        Pixels with data.
    max_loss : float
        V is kept within [1 - max_loss, 1] (a fit gone wrong cannot do much harm).

    Returns
    -------
    vignetting : (H, W) ndarray of float32
        Multiply a vignetting-free image by it to get the photo; divide the
        photo by it to undo it.
    corner_loss : float
        ``1 - V`` at the corners.
    """
    lum = luminance(np.asarray(guide, np.float32))
    rows, cols = lum.shape
    weight = np.ones(lum.shape, np.float32) if valid is None else np.asarray(valid, np.float32)
    side = 32.0 / max(rows, cols)
    size = (max(4, round(cols * side)), max(4, round(rows * side)))
    small_w = cv2.resize(weight, size, interpolation=cv2.INTER_AREA)
    small = cv2.resize(lum * weight, size, interpolation=cv2.INTER_AREA) / np.maximum(small_w, 1e-6)
    keep = (small_w > 0.99) & ~dark_mask(small, 0.0)          # covered, and with a log

    def coordinates(n_rows, n_cols):
        """x right, y up, rho: in units of the centre-to-corner distance."""
        half = np.hypot(n_rows / 2.0, n_cols / 2.0)
        y = ((n_rows - 1) / 2.0 - np.arange(n_rows) - 0.0) / half
        x = (np.arange(n_cols) - (n_cols - 1) / 2.0) / half
        x, y = np.meshgrid(x, y)
        return x, y, np.hypot(x, y)

    x, y, rho = coordinates(*small.shape)
    if keep.sum() < 8:
        return np.ones((rows, cols), np.float32), 0.0
    design = np.stack([np.ones_like(x), x, y, rho ** 2, rho ** 4], axis=-1)[keep]
    coef, *_ = np.linalg.lstsq(design, np.log(small[keep]), rcond=None)
    _, _, rho_full = coordinates(rows, cols)
    log_v = np.clip(coef[3] * rho_full ** 2 + coef[4] * rho_full ** 4, np.log(1.0 - max_loss), 0.0)
    loss = 1.0 - float(np.exp(np.clip(coef[3] + coef[4], np.log(1.0 - max_loss), 0.0)))
    return np.exp(log_v).astype(np.float32), loss
