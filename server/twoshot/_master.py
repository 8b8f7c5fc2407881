"""Step 1a, scale-aware: the master tile, the one whose content best covers the whole guide's.

:func:`choose_master` picks the tile whose colour, luminance and structure
histograms are closest (:func:`master_distances`, Hellinger) to the whole
guide's, ties going to the tile nearest the centre; pass it to
:func:`server.twoshot.tiling.plan_tiles` as ``master``.
"""

from __future__ import annotations

import numpy as np

from server.capture import luminance

__all__ = ["master_distances", "choose_master"]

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
        Grid (row, col), as :func:`~server.twoshot.tiling.plan_tiles` takes it as ``master``.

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
