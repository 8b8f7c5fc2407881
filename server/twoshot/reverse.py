"""Step 5: reverse reflectance transport: the master tile's maps copied to every pixel, seamlessly.

Every pixel x of the working image is matched into the master tile
(:func:`server.twoshot.transport.match_windows`, the same descriptors as the
forward transport). The transport map is the offset field ``o(x) = m(x) - x``
(m the match, in master-tile coordinates); regions copied from one place of
the master tile have a constant offset and ragged borders, so a cost-aware
mode filter (:func:`coherence_filter`: every pixel takes the most common
offset of its 3 x 3 neighbourhood that still matches it nearly as well, a few
passes) grows the regions and smooths their borders first. Before copying,
the tile's content coarser than a quarter tile is removed
(:func:`stationarise`), since a stationary material has none.

Each map channel is copied with its gradients: ``v(x) = T(m)``,
``g_col(x) = T(m + (0, 1)) - T(m)``, ``g_row(x) = T(m + (1, 0)) - T(m)``
(one-sided at the tile's far edge). Inside a copied region the gradients
agree with the values; across a seam the copied gradient is the master's
smooth one instead of the jump. The screened Poisson problem

.. math:: \\min_u\\; \\lambda \\lVert u - v \\rVert^2 + \\lVert D u - g \\rVert^2

(D the forward differences, Neumann borders) reconciles them (Bhat et al.
2008); its normal equations ``(lambda + D^T D) u = lambda v + D^T g`` are
diagonal in the DCT-II basis (:func:`screened_poisson`), so a 1-megapixel
map takes a few FFTs. Small ``lambda`` (``screen``) hides seams over about
``1 / sqrt(lambda)`` pixels.

Channels: diffuse and specular RGB (linear), roughness, the normal's slopes
``(p, q)`` (normal ``~ (p, q, 1)``) and, for anisotropic tiles, the
anisotropy vector ``w = s**2 (cos 2 phi, sin 2 phi)``, which is continuous
where the rotation angle wraps.

References
----------
.. [1] P. Bhat, B. Curless, M. Cohen, C. L. Zitnick, "Fourier analysis of the
   2D screened Poisson equation for gradient domain problems", ECCV 2008.
"""

from __future__ import annotations

import typing

import cv2
import numpy as np
import scipy.fft

from server.material import SVBRDF

from .transport import match_windows

__all__ = ["ReverseTransport", "tile_channels", "channels_to_svbrdf", "stationarise", "coherence_filter",
           "screened_poisson", "reverse_transport", "colour_consistency"]

CHANCE_BITS = 128.0
"""Hamming distance of unrelated 256-bit descriptors."""


class ReverseTransport(typing.NamedTuple):
    """Result of :func:`reverse_transport`.

    Attributes
    ----------
    svbrdf : SVBRDF
        Maps of the working image.
    rows, cols : (H, W) ndarray of int
        Master-tile pixel each pixel copied from (after the coherence filter).
    cost : (H, W) ndarray of uint16
        Match distance (bits) of those pixels.
    match_confidence : (H, W) ndarray of float32
        1 for matches as good as the median, falling to 0 at chance.
    """

    svbrdf: SVBRDF
    rows: np.ndarray
    cols: np.ndarray
    cost: np.ndarray
    match_confidence: np.ndarray


def tile_channels(svbrdf):
    """The transported channels (h, w, C) of a tile (see the module docstring)."""
    n = svbrdf.normal.astype(np.float64)
    nz = np.maximum(n[..., 2], 1e-3)
    parts = [svbrdf.diffuse, svbrdf.specular, svbrdf.roughness[..., None], (n[..., 0] / nz)[..., None],
             (n[..., 1] / nz)[..., None]]
    if svbrdf.is_anisotropic:
        s2 = svbrdf.anisotropy.astype(np.float64) ** 2
        phi = svbrdf.anisotropy_rotation.astype(np.float64)
        parts += [(s2 * np.cos(2 * phi))[..., None], (s2 * np.sin(2 * phi))[..., None]]
    return np.concatenate([np.asarray(p, np.float64) for p in parts], axis=-1)


def channels_to_svbrdf(channels, *, model="ggx", metadata=None):
    """Maps from transported channels (H, W, 9 or 11), clipped to valid ranges."""
    c = np.asarray(channels, np.float64)
    normal = np.concatenate([c[..., 7:9], np.ones(c.shape[:2] + (1,))], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    aniso = rotation = None
    if c.shape[-1] == 11:
        mag = np.clip(np.hypot(c[..., 9], c[..., 10]), 0.0, 1.0)
        aniso = np.sqrt(mag)
        rotation = 0.5 * np.arctan2(c[..., 10], c[..., 9])
    return SVBRDF(diffuse=np.maximum(c[..., 0:3], 0.0), specular=np.clip(c[..., 3:6], 0.0, 1.0),
                  roughness=np.clip(c[..., 6], 0.0, 1.0), normal=normal, anisotropy=aniso,
                  anisotropy_rotation=rotation, model=model, metadata=dict(metadata or {}))


def stationarise(channels, sigma):
    """Remove a tile's content coarser than ``sigma`` pixels, keeping each channel's mean.

    A stationary material has no structure at the tile's scale, so what the fit
    left there (a tilt, a roughness blob, left-over fall-off in the albedo) is
    an artefact; copied across the photo it would show the master tile's
    outline. Albedos (channels 0-5) are divided by their Gaussian local mean
    over the tile mean, the other channels have it subtracted.

    Parameters
    ----------
    channels : (h, w, C) ndarray
        :func:`tile_channels` output.
    sigma : float
        Gaussian sigma (pixels) of the removed local mean.

    Returns
    -------
    (h, w, C) ndarray of float64
    """
    c = np.asarray(channels, np.float64)
    local = cv2.GaussianBlur(c, (0, 0), float(sigma), borderType=cv2.BORDER_REFLECT).reshape(c.shape)
    mean = c.mean(axis=(0, 1))
    out = c - local + mean
    out[..., 0:6] = c[..., 0:6] * mean[0:6] / np.maximum(local[..., 0:6], 1e-6)
    return out


def coherence_filter(rows, cols, cost, query, target, origin, window, *, slack=8, passes=3):
    """Smooth a transport map: every pixel takes the most common match offset of its 3 x 3 neighbourhood
    whose descriptor distance at this pixel is within ``slack`` bits of its own.

    A mode filter that never trades a good match for a bad one: copied
    regions grow and their ragged borders straighten, while pixels whose
    neighbours' offsets would not fit them keep their own match.

    Parameters
    ----------
    rows, cols : (H, W) ndarray of int
        Matches (window coordinates) of the query grid.
    cost : (H, W) ndarray
        Their Hamming distances.
    query : (H, W, 4) ndarray of uint64
        Query descriptors.
    target : (H', W', 4) ndarray of uint64
        Target descriptor image.
    origin : (int, int)
        Top-left of the target window.
    window : (int, int)
        Its (rows, cols).
    slack : int
        Bits a neighbour's offset may cost more than the pixel's own match.
    passes : int
        Repetitions.

    Returns
    -------
    rows, cols : (H, W) ndarray of int64
    cost : (H, W) ndarray of uint16
    """
    if isinstance(slack, bool) or not isinstance(slack, (int, np.integer)) or slack < 0:
        raise ValueError(f"slack must be a non-negative integer number of bits, got {slack!r}")
    height, width = np.shape(rows)
    th, tw = window
    grid_r, grid_c = np.mgrid[0:height, 0:width]
    off_r, off_c = np.asarray(rows, np.int64) - grid_r, np.asarray(cols, np.int64) - grid_c
    cost = np.asarray(cost, np.int64)
    flat = target.reshape(-1, target.shape[-1])
    base = origin[0] * target.shape[1] + origin[1]
    shifts = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)]
    centre = shifts.index((0, 0))
    for _ in range(int(passes)):
        pr, pc = np.pad(off_r, 1, mode="edge"), np.pad(off_c, 1, mode="edge")
        cand_r = np.stack([pr[1 + dr:1 + dr + height, 1 + dc:1 + dc + width] for dr, dc in shifts])
        cand_c = np.stack([pc[1 + dr:1 + dr + height, 1 + dc:1 + dc + width] for dr, dc in shifts])
        same = (cand_r[:, None] == cand_r[None, :]) & (cand_c[:, None] == cand_c[None, :])
        votes = same.sum(axis=1).astype(np.float32)
        votes[centre] += 0.5
        mr = np.clip(grid_r + cand_r, 0, th - 1)
        mc = np.clip(grid_c + cand_c, 0, tw - 1)
        cand_cost = np.stack([np.bitwise_count(flat[base + r * target.shape[1] + c] ^ query).sum(axis=-1, dtype=np.int64)
                              for r, c in zip(mr, mc)])
        votes[cand_cost > cost + slack] = -1.0
        pick = np.argmax(votes, axis=0)[None]
        off_r = np.take_along_axis(mr, pick, axis=0)[0] - grid_r
        off_c = np.take_along_axis(mc, pick, axis=0)[0] - grid_c
        cost = np.take_along_axis(cand_cost, pick, axis=0)[0]
    return grid_r + off_r, grid_c + off_c, cost.astype(np.uint16)


def screened_poisson(values, grad_rows, grad_cols, *, screen=0.05):
    """Solve ``(screen + D^T D) u = screen v + D^T g`` with Neumann borders, per channel (DCT-II).

    Parameters
    ----------
    values : (H, W, C) ndarray
        The primal target v.
    grad_rows, grad_cols : (H, W, C) ndarray
        Target forward differences ``u[r + 1, c] - u[r, c]`` and
        ``u[r, c + 1] - u[r, c]``; the last row / column is ignored.
    screen : float
        lambda > 0.

    Returns
    -------
    (H, W, C) ndarray of float64

    Examples
    --------
    Consistent values and gradients are reproduced:

    >>> u = np.add.outer(np.arange(4.0), 2 * np.arange(5.0))[..., None]
    >>> gr, gc = np.diff(u, axis=0, append=0), np.diff(u, axis=1, append=0)
    >>> bool(np.allclose(screened_poisson(u, gr, gc, screen=0.1), u))
    True
    """
    if not screen > 0:
        raise ValueError(f"screen must be positive, got {screen!r}")
    v = np.asarray(values, np.float64)
    gr = np.array(grad_rows, np.float64)
    gc = np.array(grad_cols, np.float64)
    if v.ndim != 3 or gr.shape != v.shape or gc.shape != v.shape:
        raise ValueError(f"values and gradients must be (H, W, C) arrays of one shape, got {v.shape}, "
                         f"{gr.shape}, {gc.shape}")
    rows, cols = v.shape[:2]
    gr[-1] = 0.0
    gc[:, -1] = 0.0
    dtg = -gr - gc                                  # D^T g: -g(x) + g(x - 1) along each axis
    dtg[1:] += gr[:-1]
    dtg[:, 1:] += gc[:, :-1]
    rhs = scipy.fft.dctn(screen * v + dtg, type=2, norm="ortho", axes=(0, 1))
    eig = (4 * np.sin(np.pi * np.arange(rows) / (2 * rows)) ** 2)[:, None] + \
          (4 * np.sin(np.pi * np.arange(cols) / (2 * cols)) ** 2)[None, :]
    return scipy.fft.idctn(rhs / (screen + eig)[..., None], type=2, norm="ortho", axes=(0, 1))


def reverse_transport(tile, descriptors, tiling, *, iterations=4, rng=None, screen=0.05, passes=3, slack=8,
                      flatten_sigma=None, margin=4):
    """Copy the master tile's maps to the whole working image (step 5).

    Parameters
    ----------
    tile : SVBRDF
        The fitted master tile (tile x tile).
    descriptors : (H, W, 4) ndarray of uint64
        Guide descriptors of the working image.
    tiling : Tiling
    iterations : int
        PatchMatch iterations.
    rng : Generator or int, optional
    screen : float
        Screened Poisson weight (:func:`screened_poisson`).
    passes, slack
        Of :func:`coherence_filter` on the transport map.
    flatten_sigma : float, optional
        :func:`stationarise` the tile's channels at this scale first; None
        copies them as they are.
    margin : int
        Pixels along the master tile's border that are never copied: the fit
        is least sure there (fewer neighbours share their data), and the
        master tile's own pixels would show its outline.

    Returns
    -------
    ReverseTransport
    """
    if tuple(tile.shape) != (tiling.tile, tiling.tile):
        raise ValueError(f"tile maps are {tile.shape}, the tiling's tile is {tiling.tile}")
    r0, c0 = tiling.master_origin
    side = tiling.tile
    if isinstance(margin, bool) or not isinstance(margin, (int, np.integer)) or not 0 <= margin < side // 4:
        raise ValueError(f"margin must be an integer in [0, {side // 4}), got {margin!r}")
    inner = (r0 + margin, c0 + margin)
    window = (side - 2 * margin,) * 2
    matches = match_windows(descriptors, descriptors, [inner], window, iterations=iterations, rng=rng)
    mr, mc, cost = coherence_filter(matches.rows[0], matches.cols[0], matches.cost[0], descriptors, descriptors,
                                    inner, window, slack=slack, passes=passes)
    mr, mc = mr + margin, mc + margin
    channels = tile_channels(tile)
    if flatten_sigma is not None:
        channels = stationarise(channels, flatten_sigma)
    step_r = np.where(mr + 1 < side, 1, -1)
    step_c = np.where(mc + 1 < side, 1, -1)
    values = channels[mr, mc]
    grad_r = (channels[mr + step_r, mc] - values) * step_r[..., None]
    grad_c = (channels[mr, mc + step_c] - values) * step_c[..., None]
    fused = screened_poisson(values, grad_r, grad_c, screen=screen)
    svbrdf = channels_to_svbrdf(fused, model=tile.model, metadata=tile.metadata)
    typical = min(float(np.median(cost)), CHANCE_BITS - 1.0)
    match_conf = np.clip((CHANCE_BITS - cost) / (CHANCE_BITS - typical), 0.0, 1.0).astype(np.float32)
    return ReverseTransport(svbrdf, mr, mc, cost, match_conf)


def colour_consistency(guide, rows, cols, tiling, *, sigma=8.0, tolerance=0.2):
    """How well each pixel's local colour is found where it was copied from, in [0, 1].

    The guide's local chromaticity ``(log R/G, log B/G)`` (Gaussian mean of
    ``sigma`` pixels; unaffected by the brightness of the light, so fall-off
    and vignetting cancel) at each pixel is compared with that of the master
    tile at its match: ``exp(-(d / tolerance)**2)`` for the distance d. A
    region of another colour than anything in the master tile (a stain, a
    label, another material) gets a low value, however good its texture
    matches look.

    Parameters
    ----------
    guide : (H, W, 3) ndarray
        The aligned no-flash photo at the working resolution.
    rows, cols : (H, W) ndarray of int
        Master-tile pixel each pixel copied from (``ReverseTransport.rows`` / ``cols``).
    tiling : Tiling
    sigma : float
        Scale of the local colour (pixels).
    tolerance : float
        Chromaticity distance at which the value is 1/e.

    Returns
    -------
    (H, W) ndarray of float32
    """
    g = np.log(np.maximum(np.asarray(guide, np.float32), 1e-4))
    chroma = np.stack([g[..., 0] - g[..., 1], g[..., 2] - g[..., 1]], axis=-1)
    local = cv2.GaussianBlur(chroma, (0, 0), float(sigma), borderType=cv2.BORDER_REFLECT)
    r0, c0 = tiling.master_origin
    source = local[r0 + np.asarray(rows), c0 + np.asarray(cols)]
    distance = np.linalg.norm(local - source, axis=-1)
    return np.exp(-((distance / tolerance) ** 2)).astype(np.float32)

