"""The one-shot method's own input checks, each with a message the user can act on.

=====================  =========  ==========================================================
finding                severity   measure
=====================  =========  ==========================================================
no highlight           error      log(peak / median) of the blurred luminance < 0.05
weak highlight         warning    the same < 0.25
clipped highlight      error      > 30% of the tile at the highlight saturated (>= 0.98)
clipped highlight      warning    > 2% of the tiles' pixels saturated
too small              error      fewer than ``MIN_TILES`` tiles fit, or the photo is
                                  smaller than one tile
few tiles              warning    fewer than ``n_tiles`` fit at the spacing (spacing halved)
highlight off centre   warning    mirror point farther than 35% of the half-diagonal
not stationary         warning    :func:`server.capture.stationarity_map` of the photo over
                                  the homogeneous fit's shading: more than 20% of it in tiles
                                  unlike the rest (the measure every method warns with)
=====================  =========  ==========================================================

The highlight, the clipped pixels and the off-centre distance are found as in
every method (:func:`server.capture.find_highlight`,
:func:`server.capture.clipped_mask`, :func:`server.capture.off_centre_distance`).
Each ``check_*`` function raises the finding's error (a
:class:`server.capture.CaptureError`) and returns its warnings as
:class:`server.capture.Issue` dicts.
"""

from __future__ import annotations

import numpy as np

from server.capture import (CLIP_LEVEL, HIGHLIGHT_SIGMA, CaptureError, ImageTooSmall, Issue, OverExposed, clipped_mask,
                            find_highlight, luminance, off_centre_distance)

MIN_TILES = 4
"""Fewest tiles a fit runs with."""
NO_HIGHLIGHT_CONTRAST = 0.05
"""Below this :func:`highlight_contrast` the photo shows no flash highlight (:class:`NoHighlight`)."""
WEAK_HIGHLIGHT_CONTRAST = 0.25
"""Below this :func:`highlight_contrast` the highlight is faint (``weak_highlight``)."""
CLIPPED_TILE_ERROR = 0.30
"""Largest clipped fraction of the tile nearest the highlight (else :class:`server.capture.OverExposed`)."""
CLIPPED_WARNING = 0.02
"""Clipped fraction of the tiles' pixels above which ``clipped_highlight`` warns."""
OFF_CENTRE_WARNING = 0.35
"""Distance of the mirror point from the centre (half-diagonals) above which ``highlight_off_centre`` warns."""


class NoHighlight(CaptureError):
    """The flash photo shows no flash highlight: it looks evenly lit."""

    code = "no_highlight"


def _warning(code, message, value=None, threshold=None):
    return Issue(code, "warning", message, None if value is None else float(value),
                 None if threshold is None else float(threshold), "flash").as_dict()


def highlight_contrast(photo):
    """log(peak / median) of the luminance blurred by 5% of the long side: 0 for an evenly lit photo.

    :func:`server.capture.find_highlight` with its default sigma, :data:`server.capture.HIGHLIGHT_SIGMA`.
    """
    return find_highlight(luminance(photo), sigma=HIGHLIGHT_SIGMA).contrast


def check_highlight(contrast):
    """``no_highlight`` (raised) and ``weak_highlight`` for a :func:`highlight_contrast` of ``contrast``."""
    if contrast < NO_HIGHLIGHT_CONTRAST:
        raise NoHighlight(
            "The flash photo shows no flash highlight: it looks evenly lit, so the method cannot tell how "
            "shiny the surface is. Turn the phone's flash on, hold the phone parallel to the surface about "
            "20 cm above it, and take the photo again.")
    if contrast < WEAK_HIGHLIGHT_CONTRAST:
        return [_warning(
            "weak_highlight", "The flash highlight is faint, so the shininess (specular and roughness) is "
            "poorly determined. A closer photo with the flash, or a darker room, helps.",
            contrast, WEAK_HIGHLIGHT_CONTRAST)]
    return []


def check_off_centre(centre, camera):
    """``highlight_off_centre`` when the (row, col) mirror point ``centre`` is far from ``camera``'s image centre."""
    distance = off_centre_distance(centre, (camera.height, camera.width))
    if distance > OFF_CENTRE_WARNING:
        return [_warning(
            "highlight_off_centre", "The flash highlight is far from the photo's centre, so the camera was "
            "tilted; the lighting model is less accurate. Hold the phone parallel to the surface.",
            distance, OFF_CENTRE_WARNING)]
    return []


def _too_small(shape, tile):
    """The :class:`ImageTooSmall` error for a working image of ``shape`` and a tile of ``tile`` px."""
    rows, cols = shape[:2]
    return ImageTooSmall(
        f"The photo is {cols} x {rows} pixels at the working resolution, smaller than one {tile}-pixel tile. "
        "Use a smaller tile size or a larger photo (or a larger working size).")


def check_tile_count(origins, n_tiles, tile, shape, *, enlarged):
    """``too_small`` (raised) under :data:`MIN_TILES` placed tiles, and ``few_tiles`` under ``n_tiles``.

    Parameters
    ----------
    origins : (K, 2) int ndarray
        The placed tiles.
    n_tiles : int
        Tiles asked for.
    tile : int
        Tile side, px.
    shape : (int, int)
        (rows, cols) of the working image.
    enlarged : bool
        The tile was made larger than the smallest automatic one for the texture: fewer tiles are
        expected then, and not warned about.
    """
    rows, cols = shape
    if len(origins) < MIN_TILES:
        raise ImageTooSmall(
            f"Only {len(origins)} tiles of {tile} pixels fit in the {cols} x {rows} working image; the fit needs "
            f"at least {MIN_TILES}. Use a smaller tile size or a larger photo.")
    if len(origins) < n_tiles and not enlarged:
        return [_warning(
            "few_tiles", f"Only {len(origins)} of the {n_tiles} tiles asked for fit in the photo (overlapping); "
            "a larger photo or smaller tiles give the fit more views.", len(origins), n_tiles)]
    return []


def check_clipped(image, origins, tile):
    """``clipped_highlight``: raised for the tile nearest the highlight (``origins[0]``), a warning for all tiles.

    A pixel is clipped when any channel is at or above :data:`server.capture.CLIP_LEVEL`.
    """
    clipped = clipped_mask(image, CLIP_LEVEL, axis=-1)
    first = clipped[origins[0][0]:origins[0][0] + tile, origins[0][1]:origins[0][1] + tile].mean()
    if first > CLIPPED_TILE_ERROR:
        raise OverExposed(
            f"{first:.0%} of the flash highlight is overexposed (pure white), so the surface's shine cannot be "
            "measured. Hold the phone a little farther away, or lower the exposure, and take it again.")
    in_tiles = np.mean([clipped[r:r + tile, c:c + tile].mean() for r, c in origins])
    if in_tiles > CLIPPED_WARNING:
        return [_warning(
            "clipped_highlight", f"{in_tiles:.0%} of the fitted tiles is overexposed; the fit treats those pixels "
            "as 'at least white', so the highlight's strength is uncertain.", in_tiles, CLIPPED_WARNING)]
    return []
