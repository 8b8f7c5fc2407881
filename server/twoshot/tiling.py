"""Step 1a: the working resolution and the tile grid.

Conventions: pixel coordinates are ``(row, col)`` of the *working image*, the
flash photo resized by ``Tiling.scale`` (at most ``working_side`` pixels on
the long side, :func:`working_scale`). Tiles are squares of ``tile`` pixels
on a regular grid, centred in the image (the left-over margin split evenly),
numbered row by row; ``origins[t]`` is the top-left pixel of tile t.
:func:`plan_tiles` lays the grid out for a tile side and a master tile chosen
from the texture (:mod:`~server.twoshot._tile_size`,
:mod:`~server.twoshot._master`), and raises :class:`TooFewTiles` when fewer
than :data:`MIN_TILES` fit.

Examples
--------
>>> t = plan_tiles((768, 1024), tile=192)
>>> t.grid, t.n_tiles, t.master, t.master_origin
((4, 5), 20, 7, (192, 416))
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.capture import CaptureError

__all__ = ["Tiling", "TooFewTiles", "plan_tiles", "working_scale", "MIN_TILES", "DEFAULT_TILE"]

MIN_TILES = 4
"""Fewest tiles (observations per master-tile pixel) the fit accepts."""

DEFAULT_TILE = 192
"""Smallest automatic tile side at the working resolution (px)."""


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
