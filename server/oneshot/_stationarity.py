"""Whether the photo shows one stationary material: how much its tiles' texture statistics differ.

The one-shot fit finds one tile whose renderings match the statistics of
every photo tile, which only works when the tiles share them.
:func:`stationarity_measure` is the part of the tiles' Gram matrices that no
single tile can match; above :data:`STATIONARITY_WARNING` the set-up warns
``not_stationary`` (:mod:`server.oneshot._checks`).

The stationarity warning level is calibrated on synthetic 256 x 256 flash
photos (45 degree field of view, the default 15 tiles of 64 pixels), not on
real ones. Stationary: 36 captures of 12 of the 14 benchmark materials of
:mod:`server.synth` (each clean, degraded, and degraded with another seed
and an offset flash; the two metals aside, see below). The measure stays at
or below 0.195 (median 0.085; fabrics 0.01-0.02; the bumpiest materials,
black leather, paint and plastic, 0.16-0.195, partly because their bumps are
lit from a different side in every tile). Non-stationary: two materials side
by side, a large printed disk, triangle or ring, a carved (grooved and
darkened) star, ring or disk on each material, and the rig's printed label,
tape, foil and mix: 32 of 46 are above 0.22 (median 0.27; the misses are
shapes and halves on the fabrics, ceramic tiles and wood grain, regular
textures whose tiles stay alike once the per-tile mean and contrast are
normalised away). The level is 13% above the stationary maximum, about four
times the spread of that maximum over the three captures of one material.
Brushed aluminium (0.27-0.34) is left out of the stationary set and warns:
its highlight is a streak that the isotropic fit can neither correct nor
reproduce, so its tiles do differ (polished gold is rejected as
overexposed).
"""

from __future__ import annotations

import numpy as np

from server.oneshot._data import TileTransform

STATIONARITY_WARNING = 0.22
"""Warning level of :func:`stationarity_measure`, calibrated on synthetic photos (module docstring)."""


def stationarity_measure(tiles, *, model_dir=None, threads=None, provider="auto"):
    """How much the texture statistics the fit matches differ between tiles of an albedo-like image.

    The tiles go through the fit's transform (:class:`server.oneshot._data.TileTransform`: tone
    curve, per-tile mean and contrast) and the descriptor's Gram matrices
    (:func:`server.descriptor.gram_matrices`, zero padding, every layer of the exported models).
    Per layer l, the Gram loss the tiles' mean Gram matrix would leave, relative to the tiles' own
    Gram energy (the normalisation of the fit's data term), averaged over the layers:

    .. math::

        m = \\frac{1}{L} \\sum_l \\frac{\\sum_k \\lVert G^l_k - \\bar G^l \\rVert_F^2}
                                       {\\sum_k \\lVert G^l_k \\rVert_F^2}

    It is the part of the photo's statistics that no single stationary tile can match. The
    per-tile mean and contrast are normalised away, so a flash beam, lens shading or exposure drift
    does not count, and neither do regions that differ only in brightness or colour (their borders
    do).

    Parameters
    ----------
    tiles : (K, S, S, 3) float ndarray
        K >= 2 linear tiles, S a multiple of 16 (the descriptor's poolings).
    model_dir, threads, provider
        Passed to :func:`server.descriptor.gram_matrices`.

    Returns
    -------
    float
        In [0, 1): 0 when every tile has the same statistics. See the module docstring for the
        values of stationary and non-stationary photos.
    """
    from server.descriptor import gram_matrices

    tiles = np.asarray(tiles, np.float64)
    if tiles.ndim != 4 or tiles.shape[0] < 2 or tiles.shape[3] != 3 or tiles.shape[1] != tiles.shape[2]:
        raise ValueError(f"tiles must be (K, S, S, 3) with K >= 2 (got shape {tiles.shape})")
    grams = gram_matrices(TileTransform(tiles)(tiles).astype(np.float32), padding="zero", model_dir=model_dir,
                          threads=threads, provider=provider)
    spreads = []
    for gram in grams.values():
        gram = gram.astype(np.float64)
        energy = np.sum(gram ** 2)
        spreads.append(np.sum((gram - gram.mean(axis=0)) ** 2) / max(energy, 1e-300))
    return float(np.mean(spreads))
