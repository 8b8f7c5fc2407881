"""Step 1a, scale-aware: the tile side and working resolution the texture asks for.

:func:`server.capture.texture_scale` measures the guide's repeat along rows
and cols and its correlation length (pixels) from the autocorrelation of
:func:`server.capture.scale_structure`; :func:`choose_tile` turns that into a
tile side holding two repeats (a ``pattern_too_large`` warning when
:data:`~server.twoshot.tiling.MIN_TILES` of those do not fit). Where the guide
has a 2-D lattice (:func:`server.capture.measure_lattice`), the tile holds
whole cells instead: a square side of ``m`` widths and ``n`` heights of the
lattice's rectangular supercell (:func:`server.capture.supercell`,
:func:`server.capture.square_tile`), so every tile is a shifted copy of the
master, however the lattice is staggered. :func:`working_side_for` suggests a
larger working side for textures finer than 4 pixels.
:func:`server.twoshot.tiling.plan_tiles` lays out the grid of the chosen
tile. Lengths are pixels of the working image.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from server.capture import (PATTERN_TOO_LARGE, TILE_CORRELATIONS, TILE_REPEATS, Issue, clear_of_highlight,
                            measure_lattice, scale_structure, square_tile, supercell)

from .tiling import DEFAULT_TILE, MIN_TILES

__all__ = ["LATTICE_SIDE", "TileChoice", "choose_tile", "guide_lattice", "whole_cell_tile", "working_side_for"]

LATTICE_SIDE = 512
"""Long side (px) the guide's lattice is measured at: the size of :func:`server.capture.measure_lattice`'s
benchmark (``tools/bench/lattice.py``, 384 x 512), at which its thresholds are set; a larger guide is
area-averaged down to it."""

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
    cells : dict or None
        For a tile of whole lattice cells: ``supercell_px`` (W, H), the
        ``counts`` (m, n) of supercell widths and heights the side holds, and
        the ``mismatch`` ``max(|m W - S|, |n H - S|) / S`` of the integer side S.
    """

    tile: int
    needed: int
    reason: str
    warning: Issue | None = None
    cells: dict | None = None

    def as_dict(self):
        """JSON-ready description (the warning as a dict or None; ``cells`` for a tile of whole lattice cells)."""
        return {"tile_px": self.tile, "needed_px": self.needed, "reason": self.reason,
                "warning": None if self.warning is None else self.warning.as_dict(), "cells": self.cells}


def _largest_tile(shape, min_tiles, max_fraction):
    """Largest multiple of 8 (>= 16, <= max_fraction of the short side) of which min_tiles fit a grid; None if none."""
    rows, cols = shape
    sides = np.arange(16, int(max_fraction * min(rows, cols)) + 1, 8)
    fits = sides[(rows // sides) * (cols // sides) >= min_tiles] if len(sides) else sides
    return int(fits.max()) if len(fits) else None


def choose_tile(shape, scale, *, lattice=None, default_tile=DEFAULT_TILE, min_tiles=MIN_TILES,
                periods=TILE_REPEATS, correlations=TILE_CORRELATIONS, max_fraction=0.5):
    """Tile side for the texture: whole lattice cells, else a few repeats of it, yet enough tiles in the frame.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the working image.
    scale : TextureScale or None
        The texture's size (:func:`server.capture.texture_scale` of the working image); None
        gives the default tile.
    lattice : Lattice, optional
        The working guide's lattice (:func:`server.capture.measure_lattice`,
        working pixels). Given, the tile is the smallest side of at least
        ``default_tile`` holding whole supercells both ways
        (:func:`whole_cell_tile`), where one fits ``min_tiles`` times; else
        (or without one) the side ``scale`` asks for.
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
        ``tile`` a multiple of 8 (an even side of whole cells for a
        lattice). When the texture needs more than fits ``min_tiles`` times,
        the largest side that does, with a ``pattern_too_large`` warning; it
        never raises for that.

    Raises
    ------
    ValueError
        For an argument outside the ranges above.

    Examples
    --------
    >>> from server.capture import TextureScale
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
    largest = _largest_tile(tuple(int(v) for v in shape), int(min_tiles), float(max_fraction))
    cells = None if lattice is None or largest is None else whole_cell_tile(lattice, default_tile, largest)
    if cells is not None:
        return cells
    choice = _scale_tile(scale, largest, default_tile, min_tiles, periods, correlations)
    if lattice is None or largest is None:
        return choice
    return dataclasses.replace(choice, reason=f"no tile of {default_tile} to {largest} px holds whole cells of the "
                               f"lattice; {choice.reason}")


def _scale_tile(scale, largest, default_tile, min_tiles, periods, correlations):
    """The tile :func:`choose_tile` picks from the texture's scale alone (``largest``: the largest side that fits)."""
    lengths = [] if scale is None else [periods * p for p in (scale.period_rows_px, scale.period_cols_px)
                                        if p is not None] + [correlations * scale.correlation_px]
    needed = int(8 * np.ceil(max([float(default_tile), *lengths]) / 8.0))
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


def guide_lattice(guide, valid, clip_level):
    """The working guide's 2-D lattice, measured at :data:`LATTICE_SIDE`, in working pixels.

    Parameters
    ----------
    guide : (H, W, 3) ndarray
        The aligned guide at the working resolution, linear.
    valid : (H, W) ndarray of bool
        Its covered pixels.
    clip_level : float
        Guide values at or above this are clipped: a clipped spot (a lamp's
        reflection; the guide has no flash) and its halo are no texture
        (:func:`server.capture.clear_of_highlight`).

    Returns
    -------
    Lattice or None
        :func:`server.capture.measure_lattice` of
        :func:`server.capture.scale_structure` of the guide area-averaged to
        a long side of at most :data:`LATTICE_SIDE`, its basis scaled back to
        working pixels (x along the columns, y down the rows); None for a
        texture with no 2-D lattice.
    """
    rows, cols = guide.shape[:2]
    factor = min(1.0, LATTICE_SIDE / max(rows, cols))
    size = (max(16, int(round(cols * factor))), max(16, int(round(rows * factor))))
    small = cv2.resize(np.asarray(guide, np.float32), size, interpolation=cv2.INTER_AREA) if factor < 1 else guide
    kept = cv2.resize(np.asarray(valid, np.float32), size, interpolation=cv2.INTER_AREA) > 0.999
    lattice = measure_lattice(scale_structure(small), kept & clear_of_highlight(small, clip_level))
    return None if lattice is None else lattice.scaled(cols / size[0])


def whole_cell_tile(lattice, min_side, max_side, tolerance=0.03):
    """The smallest even square side in ``[min_side, max_side]`` holding whole supercells of ``lattice`` both ways.

    Parameters
    ----------
    lattice : Lattice
        Measured on the working image (pixels).
    min_side, max_side : float
        Range of the side, pixels.
    tolerance : float
        Largest relative departure of a supercell side from a lattice vector,
        and of ``m W`` from ``n H`` (:func:`server.capture.supercell`,
        :func:`server.capture.square_tile`).

    Returns
    -------
    TileChoice or None
        ``needed`` = ``tile``, ``cells`` filled in; None when no supercell
        fits ``max_side``, or no whole multiple of it both ways lies in the
        range, both within ``tolerance`` (the integer side's mismatch, the
        range widened by it: a measured cell is a little off).

    Examples
    --------
    >>> from server.capture import Lattice
    >>> scales = Lattice(((48.0, 0.0), (24.0, 40.0)), 0.6, 0.02)     # staggered rows, 40 px apart
    >>> choice = whole_cell_tile(scales, 192, 384)
    >>> choice.tile, choice.cells["supercell_px"], choice.cells["counts"]
    (240, [48.0, 80.0], [5, 3])
    """
    low, high = (1.0 - tolerance) * min_side, (1.0 + tolerance) * max_side     # a measured cell is a little off
    cell = supercell(lattice, max_side=high, tolerance=tolerance)
    square = None if cell is None else square_tile(cell, low, high, tolerance=tolerance)
    if square is None:
        return None
    tile = int(np.clip(2 * np.round(square.side_px / 2.0), 2 * np.ceil(min_side / 2.0), 2 * (max_side // 2)))
    m, n = square.counts
    mismatch = max(abs(m * cell.width_px - tile), abs(n * cell.height_px - tile)) / tile
    if mismatch > tolerance:
        return None
    reason = (f"whole lattice cells: {m} x {cell.width_px:.1f} px across and {n} x {cell.height_px:.1f} px down "
              f"(the lattice's rectangular supercell)")
    return TileChoice(tile, tile, reason, cells={
        "supercell_px": [round(cell.width_px, 2), round(cell.height_px, 2)], "counts": [int(m), int(n)],
        "mismatch": round(float(mismatch), 4)})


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
    >>> from server.capture import TextureScale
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
