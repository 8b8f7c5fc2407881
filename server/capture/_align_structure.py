"""Structure images: what a flash photo and its no-flash guide share, whatever the lighting.

The two photos of a pair differ in lighting, not just position: the flash
photo has a strong highlight, flash fall-off and harder shadows. Both are
therefore compared as *structure images* (:func:`_structure`): the log
luminance on a grid with its local mean removed and its local contrast
normalised. That cancels smooth multiplicative shading (fall-off,
vignetting, exposure) and keeps the texture. Two variants serve the cases
where that detail itself differs between the lightings:

- *Edge structure* (``edges=True``; the motion prior of
  :mod:`server.capture._align_prior`): the gradient magnitude of the log
  luminance with its local mean removed and its local contrast normalised,
  which shows a material outline alike at either contrast polarity.
- *Across-streak structure* (``streaks``; the retry of
  :func:`~server.capture.align_pair` on streaked photos). Brushed metal and
  other strongly anisotropic materials defeat the plain structure images:
  under the flash their fine grooves turn into bright and dark *streaks*
  along the brushing direction (the stretched highlight moves across them),
  which the dome-lit guide does not show, and the scratches both photos do
  show change sign between the highlight (dark on bright) and its wings
  (bright on dark). The across-streak structure is the magnitude of the
  second derivative of the log luminance along the streaks, ``|t^T H t|``
  for the Hessian ``H`` and the unit streak direction ``t``, with its local
  mean removed and its local contrast normalised. Whatever is constant
  along ``t`` (the streaks, the cross-section of the stretched highlight)
  drops out, and the magnitude counts a scratch alike at either polarity.
  On the synthetic brushed metals of the benchmark
  (``server.synth.standard_benchmark_set``, 768 x 1024) the correlation of
  the truly aligned structure images is -0.06 (aluminium) and -0.004 (gold,
  brushed at 35 degrees) on the plain structure, 0.71 and 0.75 on the
  across-streak structure.

:func:`_streaks` tells whether a photo is streaked, and along which
direction: the coherence of its structure tensor [1]_ must reach
``_MIN_STREAK_COHERENCE``.

References
----------
.. [1] J. Bigun and G. H. Granlund, "Optimal orientation detection of linear
   symmetry", Proc. ICCV, 1987 (the structure tensor and its coherence).
"""

from __future__ import annotations

import cv2
import numpy as np

from ._align_grid import _grid

_MIN_STREAK_COHERENCE = 0.5
"""Coherence of the flash photo's structure tensor above which it counts as streaked.

Measured on the synthetic benchmark captures (flash / guide, 512-pixel grid):
brushed metals 0.92 and 0.88 (their guides 0.15 and 0.13), paint strokes
0.54, denim twill 0.47, leather, plastic and tiles <= 0.04, and wood 0.98
(its grain shows in the guide as well; it aligns at the first attempt).
"""
_STREAK_SIGMA_PX = 1.0
"""Gaussian pre-smoothing (grid pixels) of the second derivative along the streaks."""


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
