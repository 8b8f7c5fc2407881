"""The photo tiles the fit matches: their size, from the texture's scale, and their places around the highlight.

Size: the texture's repeat and correlation length are measured on a 512-px
copy of the photo (:func:`server.oneshot._texture_scale.measure_texture_scale`),
and :func:`choose_scale` sizes the tile to hold two repeats and four
correlation lengths, 64 to 128 px at the 256-px working size, shrinking the
working image for larger patterns and warning ``pattern_too_large`` where
even that cannot hold two repeats. A tile that holds one repeat gets filled
with smaller copies of the pattern.

Places (the thesis, 6.3.2: "15 tiles scattered around the specular
highlight"): :func:`place_tiles` takes candidate centres on a fine grid in
order of distance from the highlight and keeps each one that lies at least
``spacing * tile`` pixels from every tile kept so far, until ``n_tiles`` are
placed. Every tile keeps its own window of surface points
(``camera.surface_points(rows, cols)``), so each one sees the near-field
directions and ``1 / r**2`` fall-off of its place in the photo.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.capture import PATTERN_TOO_LARGE, TILE_CORRELATIONS, TILE_REPEATS, square_tile, supercell
from server.oneshot._checks import MIN_TILES, _warning
from server.oneshot._working import WORKING_SIDE

MIN_TILE = 64
"""Smallest automatic tile (px at the working size): VGG's deeper layers need that much context."""
MAX_TILE = 128
"""Largest automatic tile (px at the working size): the descriptor's cost grows with its area."""
REPEATS = TILE_REPEATS
"""An automatic tile holds this many repeats of a periodic texture, and ``TILE_CORRELATIONS`` correlation lengths."""
MAX_TILE_FRACTION = 0.75
"""An automatic tile is at most this fraction of the working image's short side."""
MAX_UPSCALE = 1.25
"""A lattice tile's working size is at most this many times the default one (:data:`WORKING_SIDE`)."""
CELL_MISMATCH = 0.03
"""A lattice tile's side matches whole supercells along both axes to this (relative)."""
LATTICE_TILE_FRACTION = 0.5
"""A lattice tile is at most this fraction of the working image's short side (the tile is not made smaller
afterwards to fit more tiles, which would cut its cells)."""


@dataclasses.dataclass(frozen=True)
class ScaleChoice:
    """Tile and working size chosen from the texture's scale (:func:`choose_scale`).

    Attributes
    ----------
    tile : int
        Tile side at the working resolution (px).
    working_side : int
        Long side of the working image (px).
    period_px, correlation_px : float or None
        The texture's repeat (None when aperiodic) and correlation length, in
        pixels of the input photo (:func:`server.capture.texture_scale`);
        None when not measured (tile and working side both given).
    repeats : float or None
        Repeats of the pattern one tile holds.
    cells : (int, int) or None
        For a periodic texture with a 2-D lattice: the supercells the tile
        holds along its columns and rows (:func:`server.capture.supercell`);
        the tile is then exactly that many whole cells, to :data:`CELL_MISMATCH`.
    reason : str
        One sentence for the manifest.
    warning : dict or None
        ``pattern_too_large`` (an :class:`server.capture.Issue` dict) when a
        tile that fits the frame cannot hold :data:`REPEATS` repeats.
    """

    tile: int
    working_side: int
    period_px: float | None
    correlation_px: float | None
    repeats: float | None
    reason: str
    warning: dict | None = None
    cells: tuple | None = None

    def as_dict(self):
        """JSON-ready description."""
        return dataclasses.asdict(self)


def _too_large(tile, period):
    """The ``pattern_too_large`` warning for a ``tile`` and a ``period`` (px at the working size; None: aperiodic).

    None when the tile holds :data:`REPEATS` repeats (to 5 %); the warning's value is the side needed, its
    threshold the tile's.
    """
    if period is None or tile >= 0.95 * REPEATS * period:
        return None
    return _warning("pattern_too_large", PATTERN_TOO_LARGE + f" (a tile holds {tile / period:.1f} repeats; "
                    f"{REPEATS:.0f} are needed to learn the pattern)", REPEATS * period, tile)


def _smaller_tile(choice, tile, scale):
    """``choice`` with a smaller ``tile`` (so that enough tiles fit the frame), its repeats and warning updated."""
    period = None if choice.period_px is None else choice.period_px * scale
    repeats = None if period is None else tile / period
    return dataclasses.replace(choice, tile=int(tile), repeats=repeats, warning=_too_large(tile, period),
                               reason=choice.reason + f"; made {tile} px so that {MIN_TILES} tiles fit the frame")


def lattice_scale(shape, lattice, *, step=32):
    """Tile side and working size for a 2-D lattice: a tile of whole supercells, the cell as large as fits.

    The lattice's smallest rectangular supercell W x H (:func:`server.capture.supercell`)
    and the smallest square of whole supercells, S = m W = n H to
    :data:`CELL_MISMATCH` (:func:`server.capture.square_tile`), are measured
    in photo pixels; the tile is then k such squares at the working scale that
    makes it a multiple of ``step`` between :data:`MIN_TILE` and :data:`MAX_TILE`
    (at most :data:`LATTICE_TILE_FRACTION` of the short side), choosing the
    largest scale up to :data:`MAX_UPSCALE` times the default working size's:
    the cell keeps as much of its detail as the tile allows.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the input photo.
    lattice : server.capture.Lattice
        In pixels of the input photo.
    step : int
        Tiles are multiples of this.

    Returns
    -------
    ScaleChoice or None
        None when no square of whole supercells fits the frame at a working size that keeps a tile.
    """
    rows, cols = (int(v) for v in shape)
    long_side, short_side = max(rows, cols), min(rows, cols)
    cell = supercell(lattice, max_side=short_side / 2.0)
    square = None if cell is None else square_tile(cell, min(cell.width_px, cell.height_px), short_side / 2.0,
                                                   tolerance=CELL_MISMATCH)
    if square is None or square.mismatch > CELL_MISMATCH:
        return None
    best = None
    top = min(1.0, MAX_UPSCALE * WORKING_SIDE / long_side)
    for k in range(1, 9):
        for tile in range(max(MIN_TILE, step), MAX_TILE + 1, step):
            scale = tile / (k * square.side_px)
            if scale > top or tile > LATTICE_TILE_FRACTION * short_side * scale:
                continue
            if best is None or scale > best[0] + 1e-9:
                best = (scale, tile, k)
    if best is None:
        return None
    scale, tile, k = best
    side = int(round(long_side * scale))
    m, n = (k * c for c in square.counts)
    basis = np.round(np.asarray(lattice.basis_px), 1).tolist()
    reason = (f"a lattice of basis {basis} px of the photo repeats in a {cell.width_px:.0f} x {cell.height_px:.0f} "
              f"px supercell: a {tile} px tile at the {side} px working size holds {m} x {n} whole supercells "
              f"(columns x rows, to {square.mismatch:.1%})")
    return ScaleChoice(int(tile), side, float(max(cell.width_px, cell.height_px)), None,
                       float(min(m, n)), reason, None, (int(m), int(n)))


def choose_scale(shape, texture, *, tile=None, working_side=None, step=32):
    """Tile side and working size that hold :data:`REPEATS` repeats of the texture.

    A tile (px at the working size) must hold :data:`REPEATS` periods and
    :data:`server.capture.TILE_CORRELATIONS` correlation lengths of the texture, be at least
    :data:`MIN_TILE` (the network's context) and at most :data:`MAX_TILE`
    (cost) and :data:`MAX_TILE_FRACTION` of the short side. When the texture
    asks for more than :data:`MAX_TILE` at the default :data:`~server.oneshot._working.WORKING_SIDE`,
    the working image is made smaller instead (the pattern then spans fewer
    pixels). For a periodic texture the working size is then adjusted (unless
    given) so that the tile holds a whole number of repeats, at least
    :data:`REPEATS`: a periodic tile holding 2.56 repeats must stretch the
    pattern to 2 or squeeze it to 3 (by 28% or 15%). When no working size
    gives a tile that holds the pattern, the largest that fits is used with
    the ``pattern_too_large`` warning (:data:`server.capture.PATTERN_TOO_LARGE`).

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the input photo.
    texture : server.capture.TextureScale or None
        Lengths in pixels of the input photo (:func:`~server.oneshot._texture_scale.measure_texture_scale`);
        None when not measured.
    tile, working_side : int, optional
        Given by the user: kept as they are.
    step : int
        Tiles are multiples of this (the descriptor's poolings at every level).

    Returns
    -------
    ScaleChoice
    """
    rows, cols = (int(v) for v in shape)
    long_side, short_side = max(rows, cols), min(rows, cols)
    side = working_side or WORKING_SIDE
    period = None if texture is None else texture.period_px
    correlation = None if texture is None else texture.correlation_px
    needed = max(REPEATS * (period or 0.0), TILE_CORRELATIONS * (correlation or 0.0))   # photo px

    def fraction(w):
        return min(1.0, w / long_side)

    if tile is None and working_side is None and needed * fraction(side) > MAX_TILE:
        side = max(16, int(np.floor(MAX_TILE * long_side / needed)))
    scale = fraction(side)
    largest = max(step, int(MAX_TILE_FRACTION * short_side * scale) // step * step)
    if tile is None:
        wanted = int(np.ceil(needed * scale / step)) * step
        tile = int(min(max(wanted, MIN_TILE, step), MAX_TILE, largest))
        if tile > short_side * scale:
            tile = max(step, int(short_side * scale) // step * step)
    if period is not None and working_side is None:
        whole = int(np.floor(tile / (period * scale) + 0.05))
        if whole >= REPEATS and tile * long_side / (whole * period) <= long_side:
            side = int(round(tile * long_side / (whole * period)))       # the tile holds whole repeats
            scale = fraction(side)
    repeats = None if period is None else tile / (period * scale)
    warning = None
    if texture is None:
        reason = "the texture's scale was not measured (tile and working size given, or a photo under 32 px)"
    elif period is None:
        reason = (f"no repeat found; the texture's correlation length is {correlation:.1f} px of the photo, "
                  f"{correlation * scale:.1f} px at the working size: a {tile} px tile")
    else:
        reason = (f"the pattern repeats every {period:.0f} px of the photo ({period * scale:.1f} px at the "
                  f"{side} px working size): a {tile} px tile holds {repeats:.1f} repeats")
        warning = _too_large(tile, period * scale)
    return ScaleChoice(int(tile), int(side), None if texture is None else period,
                       None if texture is None else correlation, repeats, reason, warning)


def place_tiles(shape, tile, centre, n_tiles, spacing):
    """Tile origins around ``centre``: (K, 2) int array, K <= n_tiles, nearest first.

    Candidate centres lie on a grid of step ``max(1, tile // 8)`` inside the
    image; they are visited by distance from ``centre`` and kept when at least
    ``spacing * tile`` from every kept one.
    """
    rows, cols = shape
    step = max(1, tile // 8)
    r0 = np.arange(0, rows - tile + 1, step)
    c0 = np.arange(0, cols - tile + 1, step)
    if r0.size == 0 or c0.size == 0:
        return np.zeros((0, 2), int)
    grid = np.stack(np.meshgrid(r0, c0, indexing="ij"), -1).reshape(-1, 2)
    centres = grid + (tile - 1) / 2.0
    distance = np.hypot(centres[:, 0] - centre[0], centres[:, 1] - centre[1])
    angle = np.arctan2(centres[:, 0] - centre[0], centres[:, 1] - centre[1])
    order = np.lexsort((angle, np.round(distance, 6)))
    kept = []
    min_distance = spacing * tile
    for index in order:
        c = centres[index]
        if all(np.hypot(*(c - centres[j])) >= min_distance - 1e-9 for j in kept):
            kept.append(index)
            if len(kept) == n_tiles:
                break
    return grid[kept].astype(int)
