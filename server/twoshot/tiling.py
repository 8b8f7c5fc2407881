"""Step 1a: working resolution, the tile grid, the master tile and the method's own input checks.

Conventions: pixel coordinates are ``(row, col)`` of the *working image*, the
flash photo resized by ``Tiling.scale`` (at most ``working_side`` pixels on
the long side). Tiles are squares of ``tile`` pixels on a regular grid,
centred in the image (the left-over margin split evenly), numbered row by
row; ``origins[t]`` is the top-left pixel of tile t.

The two-shot method needs what :mod:`server.capture` cannot judge alone:

- the flash must visibly light the sample: the flash / no-flash ratio has to
  show the flash's bright spot (fall-off plus highlight), else
  :class:`NoHighlight`;
- the photos' vignetting (the lens darkening the corners) must be divided
  out of the flash photo, or the fit explains it as a broad retro-reflective
  lobe: :func:`estimate_vignetting` fits it to the guide, whose soft light
  leaves mostly the lens's radial fall-off and a gentle directional gradient;
- the material must look alike in every tile (stationarity): tiles whose
  colour or contrast in the guide differ from the master's, or which match
  it much worse than the others, are reported by :func:`stationarity_issue`
  as a warning; the result still arrives, with low confidence there.

Scale-aware tiling (issue #12): :func:`server.capture.texture_scale` measures the guide's
repeat along rows and cols and its correlation length (pixels) from the
autocorrelation of :func:`server.capture.scale_structure`; :func:`choose_tile` turns that
into a tile side holding two repeats (a ``pattern_too_large`` warning when
``MIN_TILES`` of those do not fit); :func:`choose_master` picks the tile whose
colour, luminance and structure histograms are closest to the whole guide's
(ties to the centre); :func:`working_side_for` suggests a larger working
side for textures finer than 4 pixels. :func:`plan_tiles` itself is
unchanged: pass it the chosen ``tile`` and ``master``.

Examples
--------
>>> t = plan_tiles((768, 1024), tile=192)
>>> t.grid, t.n_tiles, t.master, t.master_origin
((4, 5), 20, 7, (192, 416))
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from server.capture import (PATTERN_TOO_LARGE, TILE_CORRELATIONS, TILE_REPEATS, CaptureError, Issue, TextureScale,
                            dark_mask, find_highlight, luminance)

__all__ = ["Tiling", "NoHighlight", "TooFewTiles", "plan_tiles", "working_scale", "highlight_contrast",
           "estimate_vignetting",
           "check_highlight", "tile_statistics", "stationarity_issue", "MIN_TILES", "MIN_HIGHLIGHT_CONTRAST",
           "STATIONARITY_LIMITS", "DEFAULT_TILE", "TileChoice",
           "choose_tile", "master_distances", "choose_master", "working_side_for"]

MIN_TILES = 4
"""Fewest tiles (observations per master-tile pixel) the fit accepts."""

DEFAULT_TILE = 192
"""Smallest automatic tile side at the working resolution (px)."""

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


class TooFewTiles(CaptureError):
    """The photo holds too few tiles of the requested size."""

    code = "too_few_tiles"


@dataclasses.dataclass(frozen=True)
class Tiling:
    """The tile grid on the working image.

    Attributes
    ----------
    shape : (int, int)
        (rows, cols) of the working image.
    tile : int
        Tile side, pixels.
    origins : (T, 2) ndarray of int
        Top-left (row, col) of each tile, row-major over the grid.
    grid : (int, int)
        Tiles per column and per row.
    master : int
        Index of the master tile.
    scale : float
        Working image size over the photo size (<= 1).
    """

    shape: tuple
    tile: int
    origins: np.ndarray
    grid: tuple
    master: int
    scale: float = 1.0

    @property
    def n_tiles(self):
        return len(self.origins)

    @property
    def master_origin(self):
        """(row, col) of the master tile's top-left pixel."""
        return tuple(int(v) for v in self.origins[self.master])

    def window(self, t):
        """(row slice, col slice) of tile ``t`` in the working image."""
        r, c = self.origins[t]
        return slice(int(r), int(r) + self.tile), slice(int(c), int(c) + self.tile)

    def as_dict(self):
        """JSON-ready description."""
        return {"working_shape": list(self.shape), "scale": self.scale, "tile_px": self.tile,
                "grid": list(self.grid), "n_tiles": self.n_tiles, "master": self.master,
                "master_origin": list(self.master_origin)}


def working_scale(shape, working_side):
    """Scale (<= 1) bringing an image of ``shape`` (rows, cols) to at most ``working_side`` on the long side."""
    if not working_side >= 16:
        raise ValueError(f"working_side must be at least 16 pixels, got {working_side!r}")
    return min(1.0, float(working_side) / max(shape))


def plan_tiles(shape, *, tile=DEFAULT_TILE, master=None, scale=1.0):
    """The tile grid of a working image.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the working image.
    tile : int
        Tile side in pixels (>= 16). It should hold a few repetitions of the
        texture while the flash light stays roughly constant across it.
    master : (int, int), optional
        Grid (row, col) of the master tile; default the tile nearest the
        image centre (sharpest, least vignetted, near the flash highlight).
    scale : float
        Recorded in the result (working size over photo size).

    Returns
    -------
    Tiling

    Raises
    ------
    ValueError
        For a bad ``tile`` or ``master``.
    TooFewTiles
        When fewer than :data:`MIN_TILES` tiles fit.
    """
    if isinstance(tile, bool) or not isinstance(tile, (int, np.integer)) or tile < 16:
        raise ValueError(f"tile must be an integer of at least 16 pixels, got {tile!r}")
    rows, cols = (int(v) for v in shape)
    n_r, n_c = rows // tile, cols // tile
    if n_r * n_c < MIN_TILES:
        raise TooFewTiles(
            f"Only {n_r * n_c} tiles of {tile} pixels fit the {cols} x {rows} working image; the two-shot "
            f"method needs at least {MIN_TILES}. Use a smaller tile size or a larger photo.")
    off_r, off_c = (rows - n_r * tile) // 2, (cols - n_c * tile) // 2
    gr, gc = np.mgrid[0:n_r, 0:n_c]
    origins = np.stack([off_r + gr.ravel() * tile, off_c + gc.ravel() * tile], axis=1).astype(np.int64)
    if master is None:
        centres = origins + (tile - 1) / 2.0
        index = int(np.argmin(np.hypot(centres[:, 0] - (rows - 1) / 2.0, centres[:, 1] - (cols - 1) / 2.0)))
    else:
        try:
            mr, mc = (int(v) for v in master)
        except (TypeError, ValueError):
            raise ValueError(f"master must be a grid (row, col) pair, got {master!r}") from None
        if not (0 <= mr < n_r and 0 <= mc < n_c):
            raise ValueError(f"master must lie in the {n_r} x {n_c} tile grid, got {master!r}")
        index = mr * n_c + mc
    return Tiling((rows, cols), int(tile), origins, (n_r, n_c), index, float(scale))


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
        :data:`RATIO_SIGMA` and :data:`RATIO_PERCENTILES`). A flash at the camera makes a bright spot: fall-off alone
        gives about 0.7 at a 28 mm field of view, a highlight more; a photo
        without flash light stays near 0.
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


# --- Scale-aware tiling: how large the pattern is, which tile to fit -------------------------------------------

@dataclasses.dataclass(frozen=True)
class TileChoice:
    """The tile side :func:`choose_tile` picked.

    Attributes
    ----------
    tile : int
        Tile side, pixels (a multiple of 8).
    needed : int
        The side the texture asked for (``periods`` repeats, ``correlations``
        correlation lengths, at least the default), pixels, rounded up to 8.
    reason : str
        One sentence saying why this side.
    warning : Issue or None
        ``pattern_too_large`` (severity warning) when ``needed`` does not fit
        the frame ``min_tiles`` times.
    """

    tile: int
    needed: int
    reason: str
    warning: Issue | None = None

    def as_dict(self):
        """JSON-ready description (the warning as a dict or None)."""
        return {"tile_px": self.tile, "needed_px": self.needed, "reason": self.reason,
                "warning": None if self.warning is None else self.warning.as_dict()}


def _largest_tile(shape, min_tiles, max_fraction):
    """Largest multiple of 8 (>= 16, <= max_fraction of the short side) of which min_tiles fit a grid; None if none."""
    rows, cols = shape
    sides = np.arange(16, int(max_fraction * min(rows, cols)) + 1, 8)
    fits = sides[(rows // sides) * (cols // sides) >= min_tiles] if len(sides) else sides
    return int(fits.max()) if len(fits) else None


def choose_tile(shape, scale, *, default_tile=DEFAULT_TILE, min_tiles=MIN_TILES, periods=TILE_REPEATS, correlations=TILE_CORRELATIONS,
                max_fraction=0.5):
    """Tile side for the texture: a few repeats of it, yet enough tiles in the frame.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the working image.
    scale : TextureScale or None
        The texture's size (:func:`texture_scale` of the working image); None
        gives the default tile.
    default_tile : int
        Smallest tile side, pixels (>= 16); the answer is never smaller
        unless the frame cannot hold ``min_tiles`` of it.
    min_tiles : int
        Tiles (observations) that must fit the frame on a grid (>= 1).
    periods : float
        Repeats of the pattern a tile must hold along each axis (> 0).
    correlations : float
        Correlation lengths a tile must hold (>= 0).
    max_fraction : float
        Largest tile side as a fraction of the frame's short side, in (0, 1].

    Returns
    -------
    TileChoice
        ``tile`` a multiple of 8. When the texture needs more than fits
        ``min_tiles`` times, the largest side that does, with a
        ``pattern_too_large`` warning; it never raises for that.

    Raises
    ------
    ValueError
        For an argument outside the ranges above.

    Examples
    --------
    >>> fine = TextureScale(None, None, None, correlation_px=3.0, strength=0.0)
    >>> choose_tile((768, 1024), fine).tile
    192
    >>> coarse = TextureScale(120.0, 110.0, 120.0, correlation_px=30.0, strength=0.6)
    >>> choose_tile((768, 1024), coarse).tile
    240
    """
    if isinstance(default_tile, bool) or not isinstance(default_tile, (int, np.integer)) or default_tile < 16:
        raise ValueError(f"default_tile must be an integer of at least 16 pixels, got {default_tile!r}")
    if isinstance(min_tiles, bool) or not isinstance(min_tiles, (int, np.integer)) or min_tiles < 1:
        raise ValueError(f"min_tiles must be a positive integer, got {min_tiles!r}")
    if not periods > 0:
        raise ValueError(f"periods must be positive, got {periods!r}")
    if not correlations >= 0:
        raise ValueError(f"correlations must be non-negative, got {correlations!r}")
    if not 0 < max_fraction <= 1:
        raise ValueError(f"max_fraction must be in (0, 1], got {max_fraction!r}")
    lengths = [] if scale is None else [periods * p for p in (scale.period_rows_px, scale.period_cols_px)
                                        if p is not None] + [correlations * scale.correlation_px]
    needed = int(8 * np.ceil(max([float(default_tile), *lengths]) / 8.0))
    largest = _largest_tile(tuple(int(v) for v in shape), int(min_tiles), float(max_fraction))
    if largest is not None and needed <= largest:
        reason = ("the default tile holds the texture" if needed <= 8 * np.ceil(default_tile / 8.0) else
                  f"enlarged to hold {periods:g} repeats and {correlations:g} correlation lengths of the texture")
        return TileChoice(needed, needed, reason)
    tile = 16 if largest is None else largest
    if needed <= 8 * np.ceil(default_tile / 8.0):
        return TileChoice(tile, needed, f"the frame holds fewer than {min_tiles} tiles of {default_tile} px")
    issue = Issue("pattern_too_large", "warning", PATTERN_TOO_LARGE, float(needed), float(tile), "pair")
    return TileChoice(tile, needed, f"the texture needs {needed} px tiles but only {tile} px tiles fit "
                      f"{min_tiles} times", issue)


def _quantise(values, bins, keep):
    """Bin index (0 .. bins - 1) of each value over the 0.5 .. 99.5 percentile range of ``values[keep]``."""
    low, high = np.percentile(values[keep], [0.5, 99.5])
    if high - low < 1e-3:
        low, high = low - 0.05, high + 0.05
    return np.clip(((values - low) / (high - low) * bins).astype(np.int64), 0, bins - 1)


def _tile_labels(tiling):
    """(H, W) tile index of each pixel of the working image, -1 outside the grid."""
    (n_r, n_c), tile = tiling.grid, tiling.tile
    r0, c0 = tiling.origins[0]
    ri = (np.arange(tiling.shape[0]) - r0) // tile
    ci = (np.arange(tiling.shape[1]) - c0) // tile
    labels = ri[:, None] * n_c + ci[None, :]
    inside = ((ri >= 0) & (ri < n_r))[:, None] & ((ci >= 0) & (ci < n_c))[None, :]
    return np.where(inside, labels, -1)


def master_distances(guide, structure, tiling, valid=None, *, chroma_bins=8, bins=16):
    """How far each tile's appearance is from the whole guide's: Hellinger distances in [0, 1].

    Three histograms of the guide's pixels are compared, tile against whole
    image: the 2-D log chromaticity ``(log R/G, log B/G)`` (``chroma_bins``
    squared bins), the log luminance and the structure magnitude ``|s|``
    (``bins`` bins each), every range the 0.5 .. 99.5 percentiles over the
    valid pixels. The distance is the mean of the three Hellinger distances
    :math:`\\sqrt{1 - \\sum_k \\sqrt{p_k q_k}}`.

    Parameters
    ----------
    guide : (H, W, 3) ndarray
        Linear no-flash photo at the working resolution.
    structure : (H, W) ndarray
        Its structure image (:func:`server.capture.structure_image`).
    tiling : Tiling
    valid : (H, W) ndarray of bool, optional
        Pixels with data (the others are left out).
    chroma_bins, bins : int
        Bins per chromaticity axis, and for luminance and structure.

    Returns
    -------
    distance : (T,) ndarray
        Per tile, 0 for a tile distributed exactly like the image.
    invalid : (T,) ndarray
        Fraction of each tile's pixels that are not valid.
    """
    guide = np.asarray(guide, np.float64) + 1e-4
    keep = np.ones(tiling.shape, bool) if valid is None else np.asarray(valid, bool)
    features = [(_quantise(np.log(guide[..., 0] / guide[..., 1]), chroma_bins, keep) * chroma_bins
                 + _quantise(np.log(guide[..., 2] / guide[..., 1]), chroma_bins, keep), chroma_bins ** 2),
                (_quantise(np.log(luminance(guide)), bins, keep), bins),
                (_quantise(np.abs(np.asarray(structure, np.float64)), bins, keep), bins)]
    labels = _tile_labels(tiling)
    n = tiling.n_tiles
    inside = labels >= 0
    invalid = np.bincount(labels[inside & ~keep], minlength=n) / float(tiling.tile ** 2)
    used = inside & keep
    distance = np.zeros(n)
    for index, n_bins in features:
        whole = np.bincount(index[keep], minlength=n_bins) / max(int(keep.sum()), 1)
        per_tile = np.bincount(labels[used] * n_bins + index[used], minlength=n * n_bins).reshape(n, n_bins)
        per_tile = per_tile / np.maximum(per_tile.sum(axis=1, keepdims=True), 1)
        distance += np.sqrt(np.clip(1.0 - np.sqrt(per_tile * whole).sum(axis=1), 0.0, 1.0))
    return distance / len(features), invalid


def choose_master(guide, structure, tiling, valid=None, *, max_invalid=0.1, tolerance=0.02):
    """The grid (row, col) of the tile whose content best covers the whole guide's.

    Parameters
    ----------
    guide : (H, W, 3) ndarray
        Linear no-flash photo at the working resolution.
    structure : (H, W) ndarray
        Its structure image.
    tiling : Tiling
        The grid (its own master is ignored).
    valid : (H, W) ndarray of bool, optional
        Pixels with data.
    max_invalid : float
        Tiles with a larger fraction of invalid pixels are not candidates
        (unless no tile qualifies: then the tiles with the fewest).
    tolerance : float
        Tiles within this much of the smallest distance (Hellinger units,
        see :func:`master_distances`) count as tied; the tie goes to the tile
        nearest the image centre.

    Returns
    -------
    (int, int)
        Grid (row, col), as :func:`plan_tiles` takes it as ``master``.

    Notes
    -----
    A tile holding a colour found nowhere else, or missing a material found
    everywhere else, has a histogram unlike the image's and loses to one that
    samples the whole distribution.
    """
    distance, invalid = master_distances(guide, structure, tiling, valid)
    candidates = invalid <= max_invalid
    if not candidates.any():
        candidates = invalid <= invalid.min()
    best = distance[candidates].min()
    tied = candidates & (distance <= best + tolerance)
    centres = tiling.origins + (tiling.tile - 1) / 2.0
    off_centre = np.hypot(centres[:, 0] - (tiling.shape[0] - 1) / 2.0, centres[:, 1] - (tiling.shape[1] - 1) / 2.0)
    index = int(np.argmin(np.where(tied, off_centre, np.inf)))
    return divmod(index, tiling.grid[1])


def working_side_for(photo_shape, scale, *, working_side=1024, min_px=4.0, noise_px=1.0):
    """A working side large enough to resolve the texture: at least ``min_px`` pixels per repeat.

    Parameters
    ----------
    photo_shape : (int, int)
        (rows, cols) of the photo.
    scale : TextureScale
        Measured on the working image of side ``working_side`` (long side
        ``min(working_side, max(photo_shape))``), in its pixels.
    working_side : int
        The working side the scale was measured at.
    min_px : float
        Finest repeat or correlation length (pixels) worth fitting.
    noise_px : float
        Lengths below this (pixels) are taken for pixel noise, not texture,
        and ignored.

    Returns
    -------
    int
        ``working_side`` when the texture's finest length (the repeats, else
        the correlation length) is at least ``min_px``; else the side that
        brings it to ``min_px``, at most the photo's long side.

    Examples
    --------
    >>> working_side_for((3000, 4000), TextureScale(2.0, 2.0, 2.0, 1.5, 0.5))
    2048
    """
    long_side = max(int(v) for v in photo_shape)
    measured_at = min(int(working_side), long_side)
    periods = [p for p in (scale.period_rows_px, scale.period_cols_px) if p is not None]
    lengths = [v for v in (periods or [scale.correlation_px]) if v >= noise_px]
    if not lengths or min(lengths) >= min_px:
        return int(working_side)
    return int(min(long_side, max(int(working_side), np.ceil(measured_at * min_px / min(lengths)))))
