"""The room light of a no-flash guide photo: a smooth irradiance over the albedos.

A guide is lit by the room: a smooth ambient irradiance E that the surface
reflects diffusely *and* specularly,

.. math:: g_k(x) = E_k(x)\\, \\big(\\rho_{d,k}(x) + F_{0,k}(x)\\big)

(the directional albedo of a specular lobe is about F0 under light from
everywhere). So ``log g - log E`` is the log *total* albedo
``rho_d + F0`` the guide says: its chromaticity pins the colour per texel,
and a gold foil, which looks gold in the room and dark under the flash away
from its highlight, is a total albedo that is all specular. ``log E`` is
unknown but smooth: :func:`ambient_field` is the low-pass of
``log g - log(rho_d + F0)`` with the current maps, to alternate with a fit.

Examples
--------
>>> import numpy as np
>>> albedo = np.random.default_rng(0).uniform(0.1, 0.8, (32, 48, 3))
>>> field = ambient_field(albedo * np.array([1.0, 0.9, 0.7]), np.log(albedo), np.ones((32, 48)))
>>> [round(float(v), 3) for v in field[16, 24]]
[0.0, -0.105, -0.357]
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["AMBIENT_SIGMA", "ambient_field"]

AMBIENT_SIGMA = 1.0 / 8.0
"""Gaussian sigma of the ambient irradiance field, as a fraction of the map's long side."""


def ambient_field(guide, log_albedo, weight, *, sigma_fraction=AMBIENT_SIGMA):
    """Log ambient irradiance ``log E`` (H, W, 3): the smooth part of ``log g - log(rho_d + F0)``.

    Parameters
    ----------
    guide : (H, W, 3) ndarray
        The aligned no-flash photo (linear).
    log_albedo : (H, W, 3) ndarray
        Current log total albedo ``log(rho_d + F0)``.
    weight : (H, W) ndarray
        Trust of each texel (0 = unused); texels with a channel at or below
        1e-6 (no useful logarithm) are left out too.
    sigma_fraction : float
        Gaussian sigma as a fraction of the long side.

    Returns
    -------
    (H, W, 3) ndarray of float64
        Normalised convolution of the log ratio, computed on a copy of 64 px
        on the long side and resized back (the field is smooth by design).
    """
    rows, cols = guide.shape[:2]
    factor = min(1.0, 64.0 / max(rows, cols))
    size = (max(2, round(cols * factor)), max(2, round(rows * factor)))
    ratio = np.log(np.maximum(guide, 1e-6)) - log_albedo
    w = np.asarray(weight, np.float64) * np.all(np.asarray(guide) > 1e-6, axis=-1)   # a black channel has no log
    small_w = cv2.resize(w, size, interpolation=cv2.INTER_AREA)
    small = cv2.resize(ratio * w[..., None], size, interpolation=cv2.INTER_AREA)
    sigma = sigma_fraction * max(size)
    blur = lambda a: cv2.GaussianBlur(a, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    field = blur(small) / np.maximum(blur(small_w), 1e-9)[..., None]
    return cv2.resize(field, (cols, rows), interpolation=cv2.INTER_LINEAR).astype(np.float64)
