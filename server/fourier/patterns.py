"""Monitor patterns: windowed Fourier basis functions as non-negative, timed binary frames.

Conventions (the thesis, 5.1.1), stated once here:

- **Pattern coordinates.** The monitor is the rectangle
  :math:`[-\\pi, \\pi] \\times [-\\pi/a, \\pi/a]` with a = width / height:
  ``x1`` runs along the monitor's columns (left to right), ``x2`` up its rows
  (toward row 0). Pixel centre (row, col) of a W x H monitor sits at
  ``x1 = 2 pi ((col + 0.5) / W - 1/2)``, ``x2 = 2 pi (H/2 - row - 0.5) / W``,
  so one radian is W / (2 pi) pixels along both axes.
- **Basis function** of frequency :math:`\\omega \\in \\mathbb{R}^2` (eq. 5.1):
  :math:`b_\\omega(x) = w(x) e^{-i \\omega^T x}`, with the zero-mean Gaussian
  window :math:`w(x) = \\exp(-\\tfrac12 x^T \\Sigma_w^{-1} x)` of diagonal
  covariance (peak 1, *not* normalised); its standard deviations are
  :data:`WINDOW_FRACTION` of the half-extents by default, so the window is
  :math:`e^{-4.5} \\approx 1\\%` at the monitor's edge midpoints.
- **Frequencies** (:data:`FREQUENCIES`): DC, then k = 1, 2, 3, 4, 6, 8, 10,
  20, 40 along (1, 0), (0, 1), (1, 1) and (1, -1): 37 in all. A frequency
  (k, 0) makes k cycles across the monitor's width.
- **Four parts** (:func:`pattern_parts`): with c = cos(w.x), s = sin(w.x),
  ``P1 = w (1 + c) / 2``, ``P2 = w (1 - c) / 2``, ``P3 = w (1 + s) / 2``,
  ``P4 = w (1 - s) / 2``, all in [0, 1]. By linearity of light transport the
  photos I1..I4 taken under them recombine (:func:`recombine`) to the
  photo under the complex pattern, :math:`z = (I_1 - I_2) - i (I_3 - I_4)`,
  and any constant ambient light cancels in both differences. At DC the parts
  are (w, 0, w/2, w/2).
- **Grey levels as time** (:func:`on_counts`, :func:`binary_frames`): a part
  is shown as ``n_frames`` pure black/white frames; pixel value g is white in
  the first ``floor(g n + u)`` frames, u uniform in [0, 1) per pixel (a fixed
  random dither), so the exposure-averaged emission has expectation exactly g
  and error below 1 / n. Only the on-time of LCD pixels matters, which needs
  no photometric calibration of the panel's grey-level response.

Examples
--------
The four parts recombine to the windowed plane wave:

>>> parts = pattern_parts((4, 0), (9, 16))
>>> parts.shape, bool(parts.min() >= 0 and parts.max() <= 1)
((4, 9, 16), True)
>>> x = pattern_coordinates((9, 16))
>>> wave = window(x) * np.exp(-1j * (4 * x[..., 0]))
>>> bool(np.allclose(recombine(parts), wave, atol=1e-6))
True
"""

from __future__ import annotations

import numpy as np

AXIS_STEPS = (1, 2, 3, 4, 6, 8, 10, 20, 40)
"""Frequency magnitudes measured along each direction (the thesis, 5.1.1)."""

DIRECTIONS = ((1, 0), (0, 1), (1, 1), (1, -1))
"""The four directions of the frequency set: x axis, y axis and the two diagonals."""

FREQUENCIES = np.array([(0, 0)] + [(k * d0, k * d1) for d0, d1 in DIRECTIONS for k in AXIS_STEPS],
                       dtype=np.float64)
"""(37, 2) frequencies (omega1, omega2) in cycles per 2 pi of pattern coordinate; DC first."""

WINDOW_FRACTION = 1.0 / 3.0
"""Default window standard deviation as a fraction of the monitor's half-extent, per axis."""

PART_SIGNS = np.array([1.0, -1.0, -1j, 1j])
"""Coefficients of the four part photos in the complex measurement: z = sum_k PART_SIGNS[k] I_k."""


def window_sigma(shape, *, fraction=WINDOW_FRACTION):
    """Standard deviations (sigma1, sigma2) of the Gaussian window in pattern coordinates.

    Parameters
    ----------
    shape : (int, int)
        Monitor (rows, cols) in pixels (only the aspect ratio matters).
    fraction : float
        Sigma as a fraction of each half-extent (pi and pi / a), in (0, 1].

    Returns
    -------
    (2,) ndarray
    """
    rows, cols = _shape(shape)
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction!r}")
    return np.array([np.pi * fraction, np.pi * rows / cols * fraction])


def pattern_coordinates(shape):
    """Pattern coordinates (rows, cols, 2) of the monitor's pixel centres (see the module notes)."""
    rows, cols = _shape(shape)
    x1 = 2 * np.pi * ((np.arange(cols) + 0.5) / cols - 0.5)
    x2 = 2 * np.pi * (rows / 2 - np.arange(rows) - 0.5) / cols
    out = np.empty((rows, cols, 2))
    out[..., 0] = x1[None, :]
    out[..., 1] = x2[:, None]
    return out


def window(x, *, sigma=None):
    """The Gaussian window ``exp(-x1^2 / (2 s1^2) - x2^2 / (2 s2^2))`` (peak 1).

    Parameters
    ----------
    x : (..., 2) array_like
        Pattern coordinates.
    sigma : (2,) array_like, optional
        Window standard deviations; default :func:`window_sigma` of a 16:9 monitor
        for the x grid's own shape when ``x`` is (rows, cols, 2), else required.
    """
    x = np.asarray(x, np.float64)
    if sigma is None:
        if x.ndim != 3:
            raise ValueError("sigma is required unless x is a (rows, cols, 2) pixel grid")
        sigma = window_sigma(x.shape[:2])
    sigma = np.asarray(sigma, np.float64)
    if sigma.shape != (2,) or not np.all(sigma > 0):
        raise ValueError(f"sigma must be two positive numbers, got {sigma!r}")
    return np.exp(-0.5 * ((x[..., 0] / sigma[0]) ** 2 + (x[..., 1] / sigma[1]) ** 2))


def pattern_parts(frequency, shape, *, sigma=None):
    """The four non-negative parts of one windowed Fourier pattern, as monitor images.

    Parameters
    ----------
    frequency : (2,) array_like
        (omega1, omega2), e.g. a row of :data:`FREQUENCIES`.
    shape : (int, int)
        Monitor (rows, cols) in pixels.
    sigma : (2,) array_like, optional
        Window standard deviations (pattern coordinates); default :func:`window_sigma`.

    Returns
    -------
    (4, rows, cols) float32 ndarray
        Grey levels in [0, 1]: ``P1..P4`` of the module notes.
    """
    omega = np.asarray(frequency, np.float64)
    if omega.shape != (2,) or not np.all(np.isfinite(omega)):
        raise ValueError(f"frequency must be two finite numbers, got {frequency!r}")
    x = pattern_coordinates(shape)
    w = window(x, sigma=window_sigma(shape) if sigma is None else sigma)
    phase = x @ omega
    c, s = np.cos(phase), np.sin(phase)
    return (0.5 * w * np.stack([1 + c, 1 - c, 1 + s, 1 - s])).astype(np.float32)


def recombine(parts, *, axis=0):
    """Complex measurement from the four part images: ``(I1 - I2) - i (I3 - I4)``.

    Parameters
    ----------
    parts : ndarray
        Photos (or pattern images) with the four parts along ``axis``.

    Returns
    -------
    complex ndarray
        ``parts`` without that axis (complex64 for float32 input, else complex128).
    """
    parts = np.moveaxis(np.asarray(parts), axis, 0)
    if parts.shape[0] != 4:
        raise ValueError(f"parts must have 4 entries along axis {axis}, got {parts.shape[0]}")
    dtype = np.complex64 if parts.dtype == np.float32 else np.complex128
    return ((parts[0] - parts[1]) - 1j * (parts[2] - parts[3])).astype(dtype)


def on_counts(part, n_frames, *, rng=None):
    """Per-pixel number of white frames that shows grey levels ``part`` over ``n_frames`` frames.

    Parameters
    ----------
    part : (rows, cols) array_like
        Grey levels in [0, 1].
    n_frames : int
        Frames per exposure (e.g. 120 for 2 s at 60 Hz).
    rng : Generator or int, optional
        Source of the per-pixel dither u.

    Returns
    -------
    (rows, cols) int32 ndarray
        ``floor(g n + u)`` clipped to [0, n]; frame k shows white where ``k < count``.
    """
    g = np.asarray(part, np.float64)
    if g.ndim != 2:
        raise ValueError(f"part must be a (rows, cols) image, got shape {g.shape}")
    if not np.all((g >= 0) & (g <= 1)):
        raise ValueError("part grey levels must lie in [0, 1]")
    if int(n_frames) != n_frames or n_frames < 1:
        raise ValueError(f"n_frames must be a positive integer, got {n_frames!r}")
    u = np.random.default_rng(rng).random(g.shape)
    return np.clip(np.floor(g * n_frames + u), 0, n_frames).astype(np.int32)


def binary_frames(counts, n_frames):
    """Yield the ``n_frames`` pure black/white frames ((rows, cols) uint8, 0 or 255) of :func:`on_counts`."""
    counts = np.asarray(counts)
    for k in range(int(n_frames)):
        yield np.where(counts > k, 255, 0).astype(np.uint8)


def _shape(shape):
    try:
        rows, cols = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape must be (rows, cols), got {shape!r}") from None
    if rows < 1 or cols < 1:
        raise ValueError(f"shape must be positive, got {shape!r}")
    return rows, cols
