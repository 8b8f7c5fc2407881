"""How large a photo's texture is: its repeat and correlation length, from the autocorrelation.

Used by the methods that fit a tile (``server.twoshot``'s master tile,
``server.oneshot``'s tile) to choose a tile holding a few repeats. Lengths are
in pixels of the image measured; the structure image is log luminance less a
wide local mean (:func:`structure_image`), so slow shading (a flash's
fall-off, vignetting) does not read as texture.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from ._colour import luminance

__all__ = ["PATTERN_TOO_LARGE", "TILE_REPEATS", "TILE_CORRELATIONS", "TextureScale", "scale_structure",
           "structure_image", "texture_scale"]

PATTERN_TOO_LARGE = "The pattern repeats too slowly for this framing: step back or crop less."
"""Message of the ``pattern_too_large`` warning: a tile of the methods cannot hold two repeats in this frame.

The warning's ``value`` is the tile side the texture needs and its ``threshold`` the side used (px)."""
TILE_REPEATS = 2.0
"""A tile (two-shot's master, one-shot's) holds this many repeats of a periodic texture ..."""
TILE_CORRELATIONS = 4.0
"""... and this many correlation lengths of any texture."""


def structure_image(image, *, flatten_sigma=24.0):
    """Log luminance minus its Gaussian local mean: the texture, without slow shading.

    Parameters
    ----------
    image : (H, W, 3) ndarray
        Linear RGB.
    flatten_sigma : float
        Sigma (pixels) of the local mean removed; larger than the texture.

    Returns
    -------
    (H, W) ndarray of float32
    """
    lum = luminance(np.asarray(image, np.float32))
    log = np.log(lum + (1e-3 + 0.01 * float(lum.mean())))
    return (log - cv2.GaussianBlur(log, (0, 0), float(flatten_sigma), borderType=cv2.BORDER_REFLECT)).astype(np.float32)


def scale_structure(image):
    """The structure image for :func:`texture_scale`: :func:`structure_image` flattened at an eighth of the long side.

    Repeats up to about a third of the frame survive the removal of the local mean.

    Parameters
    ----------
    image : (H, W, 3) ndarray
        Linear RGB (a no-flash guide, or a flash photo divided by its shading).

    Returns
    -------
    (H, W) ndarray of float32
    """
    return structure_image(image, flatten_sigma=max(np.shape(image)[:2]) / 8.0)


@dataclasses.dataclass(frozen=True)
class TextureScale:
    """How large a texture is (see :func:`texture_scale`); all lengths in pixels of the image measured.

    Attributes
    ----------
    period_px : float or None
        The dominant repeat: the larger of ``period_rows_px`` and
        ``period_cols_px``; None when neither axis shows a clear repeat.
    period_rows_px, period_cols_px : float or None
        Repeat along the rows axis (a vertical shift, row lag) and along the
        cols axis (a horizontal shift, col lag); None where there is none.
    correlation_px : float
        Correlation length: the lag at which the radially averaged
        autocorrelation first drops below 1/e (at most the longest lag
        measured, half the short side, for textures smoother than that).
    strength : float
        How clearly periodic, in [0, 1]: the normalised autocorrelation at the
        reported repeat(s) (the larger over the two axes; 0 when aperiodic).
    """

    period_px: float | None
    period_rows_px: float | None
    period_cols_px: float | None
    correlation_px: float
    strength: float

    def as_dict(self):
        """JSON-ready description."""
        return dataclasses.asdict(self)


def _checked_input(structure, valid):
    """``structure`` as float64 and ``valid`` as bool of its shape (all True when None); ValueError if unfit."""
    structure = np.asarray(structure, np.float64)
    if structure.ndim != 2 or min(structure.shape) < 16:
        raise ValueError(f"structure must be a 2-D image of at least 16 x 16 pixels, got shape {structure.shape}")
    if valid is None:
        return structure, np.ones(structure.shape, bool)
    valid = np.asarray(valid, bool)
    if valid.shape != structure.shape:
        raise ValueError(f"valid must have the structure's shape {structure.shape}, got {valid.shape}")
    if valid.sum() < 64:
        raise ValueError("valid must mark at least 64 pixels")
    return structure, valid


def _autocorrelation(structure, valid):
    """Hann-windowed, overlap-normalised autocorrelation, 1 at lag 0.

    Returns ``(rho, overlap)``: (R2, C2) arrays over wrapped lags (index i is
    lag i, or i - R2 past the middle), and the window's own autocorrelation
    relative to lag 0 (how much data each lag rests on).
    """
    from scipy import fft

    rows, cols = structure.shape
    window = np.outer(np.hanning(rows + 2)[1:-1], np.hanning(cols + 2)[1:-1])
    window = window * valid
    values = structure - np.sum(structure * window) / np.sum(window)
    size = (fft.next_fast_len(2 * rows, real=True), fft.next_fast_len(2 * cols, real=True))
    power = [np.abs(fft.rfft2(a, size, workers=-1)) ** 2 for a in (values * window, window)]
    signal, overlap = (fft.irfft2(p, size, workers=-1) for p in power)
    overlap = overlap / overlap[0, 0]
    rho = signal / np.maximum(overlap, 1e-6)
    return rho / max(rho[0, 0], 1e-30), overlap


def _axis_period(profile, *, min_strength, prominence):
    """Dominant repeat (pixels, sub-pixel) and its height of a 1-D autocorrelation profile (lag 0 first).

    The repeat is the first peak reaching 80 % of the highest prominent peak
    (so a multiple of the period never wins over the period itself).
    """
    from scipy.signal import find_peaks

    peaks, _ = find_peaks(profile, prominence=prominence, height=min_strength)
    if len(peaks) == 0:
        return None, 0.0
    heights = profile[peaks]
    k = int(peaks[np.argmax(heights >= 0.8 * heights.max())])
    left, mid, right = profile[k - 1], profile[k], profile[k + 1]
    curvature = left - 2.0 * mid + right
    shift = 0.5 * (left - right) / curvature if curvature < 0 else 0.0
    return float(k + np.clip(shift, -0.5, 0.5)), float(np.clip(mid, 0.0, 1.0))


def _correlation_length(rho, max_lag):
    """First lag (pixels, linearly interpolated) where the radial mean of ``rho`` drops below 1/e."""
    lag_r = np.r_[0:max_lag + 1, -max_lag:0]
    lag_c = np.r_[0:max_lag + 1, -max_lag:0]
    block = rho[np.ix_(lag_r % rho.shape[0], lag_c % rho.shape[1])]
    radius = np.rint(np.hypot(lag_r[:, None], lag_c[None, :])).astype(np.int64).ravel()
    keep = radius <= max_lag
    radial = (np.bincount(radius[keep], block.ravel()[keep], max_lag + 1)
              / np.maximum(np.bincount(radius[keep], minlength=max_lag + 1), 1))
    below = np.flatnonzero(radial < np.exp(-1.0))
    if len(below) == 0:
        return float(max_lag)
    k = int(below[0])
    if k == 0:                                  # a featureless image: no correlation at all
        return 0.0
    return float(k - 1 + (radial[k - 1] - np.exp(-1.0)) / (radial[k - 1] - radial[k]))


def texture_scale(structure, valid=None, *, min_strength=0.2, prominence=0.1):
    """The texture's repeat and correlation length, from the autocorrelation of its structure image.

    Parameters
    ----------
    structure : (H, W) ndarray
        Grey structure image (log luminance minus a wide local mean:
        :func:`scale_structure`), at least 16 x 16 pixels.
    valid : (H, W) ndarray of bool, optional
        Pixels with data; the others are left out (weight 0).
    min_strength : float
        Lowest autocorrelation (in [0, 1]) at a peak that counts as a repeat.
    prominence : float
        Lowest prominence of such a peak over its surrounding dips.

    Returns
    -------
    TextureScale
        Lengths in pixels of ``structure``.

    Raises
    ------
    ValueError
        For a ``structure`` that is not 2-D of at least 16 x 16, a ``valid`` of
        another shape, or one with fewer than 64 valid pixels.

    Notes
    -----
    The structure image, less its weighted mean, is multiplied by a Hann
    window :math:`w` (times ``valid``) and zero padded to twice its size; its
    autocorrelation is taken by FFT and divided by that of the window,

    .. math:: \\rho(\\Delta) = \\frac{(s w \\star s w)(\\Delta)}{(w \\star w)(\\Delta)}
              \\Big/ \\frac{(s w \\star s w)(0)}{(w \\star w)(0)},

    which removes the window's taper and leaves no wrap-around. Along each
    axis (lags up to half the side) the repeat is the first peak of
    :math:`\\rho` of at least ``min_strength`` and ``prominence`` that reaches
    80 % of the highest such peak, refined by a parabola through its
    neighbours. The correlation length comes from :math:`\\rho` averaged
    over rings of radius up to half the short side.

    Examples
    --------
    >>> cols = np.arange(256)
    >>> stripes = np.tile(np.sin(2 * np.pi * cols / 40.0), (128, 1))
    >>> s = texture_scale(stripes)
    >>> round(s.period_cols_px), s.period_rows_px, s.period_px == s.period_cols_px
    (40, None, True)
    """
    structure, valid = _checked_input(structure, valid)
    structure = np.where(valid, structure, 0.0)
    rho, overlap = _autocorrelation(structure, valid.astype(np.float64))
    rows, cols = structure.shape
    options = {"min_strength": min_strength, "prominence": prominence}
    period_rows, height_rows = _axis_period(np.where(overlap[:rows // 2, 0] > 0.05, rho[:rows // 2, 0], 0.0), **options)
    period_cols, height_cols = _axis_period(np.where(overlap[0, :cols // 2] > 0.05, rho[0, :cols // 2], 0.0), **options)
    found = [p for p in (period_rows, period_cols) if p is not None]
    return TextureScale(period_px=max(found) if found else None, period_rows_px=period_rows,
                        period_cols_px=period_cols, correlation_px=_correlation_length(rho, min(rows, cols) // 2),
                        strength=max(height_rows, height_cols))
