"""Step 1b: reflectance transport: BRIEF descriptors of the guide, fast matching, the observation stack.

The no-flash guide photo is lit evenly, so pixels whose neighbourhoods look
alike in it are taken to share their reflectance (Publication II). Every
pixel of the working image gets a 256-bit BRIEF descriptor (Calonder et al.
2010, :class:`skimage.feature.BRIEF`) of the guide's *structure image* (log
luminance minus its local mean, which cancels the smooth room-light
gradient and vignetting), packed into four ``uint64`` words; descriptors are
compared by Hamming distance (``np.bitwise_count`` of the XOR).

Matching is the hot loop: docs/twoshot.md measures brute force at about
6 minutes for a 2 MP photo. :func:`match_windows` is a vectorised
PatchMatch (Barnes et al. 2009): every query keeps its best match so far in
its target window; each iteration proposes, for all queries at once, the
matches of neighbours at distances 8, 4, 2, 1 shifted by the offset to them
(jump-flood propagation), then random candidates in shrinking radii around
the current match. Cost: about 25 candidate evaluations per query and
iteration instead of one per window pixel. :func:`brute_force_match` is the
exact reference (numpy, chunked) used to measure match quality
(:func:`match_quality`).

Conventions: matches are (row, col) *inside* a target window, ``(B, h, w)``
int32 arrays, with the Hamming cost in bits (0..256, uint16). A window is
given by its top-left pixel in the descriptor image and its (rows, cols).

The **forward transport** (:func:`forward_transport`) matches every pixel of
the master tile into every tile and permutes the flash tiles into the
master's structure: observation t of master pixel m is the flash value at
m's best match in tile t, with the light and view directions of *that*
source pixel (its world position on the sample plane).

References
----------
.. [1] M. Calonder, V. Lepetit, C. Strecha, P. Fua, "BRIEF: Binary robust
   independent elementary features", ECCV 2010.
.. [2] C. Barnes, E. Shechtman, A. Finkelstein, D. B. Goldman, "PatchMatch:
   a randomized correspondence algorithm for structural image editing",
   SIGGRAPH 2009.
"""

from __future__ import annotations

import dataclasses
import typing

import numpy as np
from skimage.feature import BRIEF

from server.capture import CLIP_LEVEL, clipped_mask

__all__ = ["DESCRIPTOR_BITS", "Matches", "Stack", "brief_descriptors", "match_windows",
           "brute_force_match", "match_quality", "forward_transport", "default_patch_size"]

DESCRIPTOR_BITS = 256
_WORDS = DESCRIPTOR_BITS // 64
_PROPAGATION_STEPS = (8, 4, 2, 1)
_BAND_ROWS = 96


class Matches(typing.NamedTuple):
    """Best matches of a grid of queries in their target windows.

    Attributes
    ----------
    rows, cols : (B, h, w) ndarray of int32
        Position of the match inside the query's target window.
    cost : (B, h, w) ndarray of uint16
        Hamming distance in bits.
    """

    rows: np.ndarray
    cols: np.ndarray
    cost: np.ndarray


@dataclasses.dataclass
class Stack:
    """Observations of the master tile: one (permuted) flash tile per grid tile.

    Attributes
    ----------
    values : (T, h, w, 3) ndarray of float32
        Linear flash radiance observed for master pixel (row, col) in tile t.
    points : (T, h, w, 3) ndarray of float32
        World position of the pixel the observation came from (the light and
        view directions follow from it, the flash and the eye).
    weights : (T, h, w) ndarray of float32
        0 for unusable observations (clipped, outside the guide), else 1.
    cost : (T, h, w) ndarray of uint16, optional
        Match distances (forward transport only).
    """

    values: np.ndarray
    points: np.ndarray
    weights: np.ndarray
    cost: np.ndarray | None = None

    @property
    def n_tiles(self):
        return self.values.shape[0]

    @property
    def shape(self):
        """(h, w) of the master tile."""
        return self.values.shape[1:3]

    def binned(self, factor):
        """The stack at 1 / ``factor`` of the tile size: means over factor x factor blocks.

        A block's observation is unusable if any of its pixels is.
        """
        factor = int(factor)
        if factor < 1:
            raise ValueError(f"factor must be a positive integer, got {factor!r}")
        if factor == 1:
            return self
        n, h, w = self.weights.shape
        hb, wb = h // factor, w // factor

        def blocks(a):
            a = a[:, :hb * factor, :wb * factor]
            return a.reshape((n, hb, factor, wb, factor) + a.shape[3:])

        return Stack(values=blocks(self.values).mean(axis=(2, 4)).astype(np.float32),
                     points=blocks(self.points).mean(axis=(2, 4)).astype(np.float32),
                     weights=blocks(self.weights).min(axis=(2, 4)).astype(np.float32),
                     cost=None if self.cost is None else blocks(self.cost).mean(axis=(2, 4)).astype(np.uint16))


def default_patch_size(tile):
    """BRIEF patch side for a tile side: about a quarter tile, odd, 9 to 49 pixels."""
    return int(np.clip(tile // 4, 9, 49)) | 1


def brief_descriptors(image, *, patch_size=49, sigma=1.0, rng=0):
    """Dense BRIEF descriptors: one 256-bit descriptor for every pixel.

    Parameters
    ----------
    image : (H, W) ndarray
        Grey image (e.g. :func:`server.capture.structure_image`); reflected at the borders.
    patch_size : int
        Side of the square the test pairs are drawn from (odd, >= 5).
    sigma : float
        Gaussian pre-smoothing of BRIEF (pixels).
    rng : int
        Seed of the test-pair pattern; equal seeds give comparable descriptors.

    Returns
    -------
    (H, W, 4) ndarray of uint64
        The packed bits.
    """
    image = np.asarray(image, np.float64)
    if image.ndim != 2:
        raise ValueError(f"image must be a 2-D grey image, got shape {image.shape}")
    if isinstance(patch_size, bool) or not isinstance(patch_size, (int, np.integer)) or patch_size < 5:
        raise ValueError(f"patch_size must be an integer >= 5, got {patch_size!r}")
    if isinstance(rng, bool) or not isinstance(rng, (int, np.integer)):
        raise ValueError(f"rng must be an integer seed (one pattern for every band), got {rng!r}")
    rows, cols = image.shape
    pad = patch_size // 2 + 2
    padded = np.pad(image, pad, mode="reflect")
    extractor = BRIEF(descriptor_size=DESCRIPTOR_BITS, patch_size=int(patch_size), mode="normal",
                      sigma=float(sigma), rng=int(rng))
    out = np.empty((rows, cols, _WORDS), np.uint64)
    cc = np.arange(cols)
    for r0 in range(0, rows, _BAND_ROWS):
        r1 = min(rows, r0 + _BAND_ROWS)
        band = padded[r0:r1 + 2 * pad]
        rr = np.arange(r1 - r0)
        kp = np.stack(np.meshgrid(rr + pad, cc + pad, indexing="ij"), axis=-1).reshape(-1, 2)
        extractor.extract(band, kp)
        bits = np.packbits(extractor.descriptors, axis=1)           # (N, 32) uint8
        out[r0:r1] = np.ascontiguousarray(bits).view(np.uint64).reshape(r1 - r0, cols, _WORDS)
    return out


def _check_windows(query, target, origins, window):
    query = np.asarray(query)
    if query.dtype != np.uint64 or query.shape[-1] != _WORDS or query.ndim not in (3, 4):
        raise ValueError(f"query must be (h, w, {_WORDS}) or (B, h, w, {_WORDS}) uint64 descriptors, "
                         f"got {query.dtype} {query.shape}")
    target = np.asarray(target)
    if target.dtype != np.uint64 or target.ndim != 3 or target.shape[-1] != _WORDS:
        raise ValueError(f"target must be (H, W, {_WORDS}) uint64 descriptors, got {target.dtype} {target.shape}")
    origins = np.asarray(origins, np.int64).reshape(-1, 2)
    th, tw = (int(v) for v in window)
    if th < 1 or tw < 1:
        raise ValueError(f"window must be positive (rows, cols), got {window!r}")
    if (origins < 0).any() or (origins[:, 0] + th > target.shape[0]).any() or (origins[:, 1] + tw > target.shape[1]).any():
        raise ValueError("target windows must lie inside the target descriptor image")
    if query.ndim == 4 and query.shape[0] not in (1, len(origins)):
        raise ValueError(f"query has {query.shape[0]} grids for {len(origins)} windows")
    if query.ndim == 3:
        query = query[None]
    return query, target, origins, (th, tw)


def _hamming(a, b):
    return np.bitwise_count(a ^ b).sum(axis=-1, dtype=np.uint16)


def match_windows(query, target, origins, window, *, iterations=4, rng=None):
    """Approximate nearest-neighbour matches of query descriptors in target windows (PatchMatch).

    Parameters
    ----------
    query : (h, w, 4) or (B, h, w, 4) ndarray of uint64
        A grid of query descriptors (one grid shared by all windows, or one
        per window).
    target : (H, W, 4) ndarray of uint64
        The descriptor image the windows lie in.
    origins : (B, 2) array_like of int
        Top-left (row, col) of each target window.
    window : (int, int)
        (rows, cols) of every window.
    iterations : int
        PatchMatch iterations (propagation + random search).
    rng : Generator or int, optional
        Random initialisation and search.

    Returns
    -------
    Matches
        (B, h, w) arrays.
    """
    query, target, origins, (th, tw) = _check_windows(query, target, origins, window)
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 0:
        raise ValueError(f"iterations must be a non-negative integer, got {iterations!r}")
    rng = np.random.default_rng(rng)
    n_b, h, w = len(origins), query.shape[1], query.shape[2]
    shape = (n_b, h, w)
    flat = target.reshape(-1, _WORDS)
    width = target.shape[1]
    base = (origins[:, 0] * width + origins[:, 1])[:, None, None]

    def cost_of(r, c):
        return _hamming(flat[base + r * width + c], query)

    rows = rng.integers(0, th, shape, dtype=np.int32)
    cols = rng.integers(0, tw, shape, dtype=np.int32)
    cost = cost_of(rows, cols)

    def consider(r, c):
        np.clip(r, 0, th - 1, out=r)
        np.clip(c, 0, tw - 1, out=c)
        new = cost_of(r, c)
        better = new < cost
        rows[better], cols[better], cost[better] = r[better], c[better], new[better]

    radii = []
    radius = max(th, tw) // 2
    while radius >= 1:
        radii.append(radius)
        radius //= 2
    for _ in range(int(iterations)):
        for step in _PROPAGATION_STEPS:
            for axis, size in ((1, h), (2, w)):
                if step >= size:
                    continue
                for sign in (1, -1):
                    # the neighbour at -sign*step along axis matched (r, c): propose (r, c) + sign*step
                    r = np.roll(rows, sign * step, axis=axis)
                    c = np.roll(cols, sign * step, axis=axis)
                    if axis == 1:
                        r = r + sign * step
                    else:
                        c = c + sign * step
                    consider(r, c)
        for radius in radii:
            consider(rows + rng.integers(-radius, radius + 1, shape, dtype=np.int32),
                     cols + rng.integers(-radius, radius + 1, shape, dtype=np.int32))
    return Matches(rows, cols, cost)


def brute_force_match(query, target, origins, window, *, sample=None, chunk=64):
    """Exact nearest-neighbour matches (the reference for :func:`match_windows`).

    Parameters
    ----------
    query, target, origins, window
        As for :func:`match_windows`.
    sample : (S, 3) array_like of int, optional
        Only these queries, as (b, row, col); default all.
    chunk : int
        Queries compared at once (memory: chunk x window pixels x 32 bytes).

    Returns
    -------
    Matches
        (B, h, w) arrays, or (S,) arrays for ``sample``. Ties go to the first
        window pixel in row-major order.
    """
    query, target, origins, (th, tw) = _check_windows(query, target, origins, window)
    n_b, h, w = len(origins), query.shape[1], query.shape[2]
    if sample is None:
        b, r, c = (a.ravel() for a in np.meshgrid(np.arange(n_b), np.arange(h), np.arange(w), indexing="ij"))
    else:
        sample = np.asarray(sample, np.int64).reshape(-1, 3)
        b, r, c = sample.T
    q = query[np.minimum(b, query.shape[0] - 1), r, c]              # (S, 4)
    best = np.empty(len(b), np.int64)
    cost = np.empty(len(b), np.uint16)
    for window_index in np.unique(b):
        sel = np.flatnonzero(b == window_index)
        r0, c0 = origins[window_index]
        cand = target[r0:r0 + th, c0:c0 + tw].reshape(-1, _WORDS)
        for start in range(0, len(sel), chunk):
            part = sel[start:start + chunk]
            d = _hamming(q[part, None, :], cand[None])
            best[part] = np.argmin(d, axis=1)
            cost[part] = d[np.arange(len(part)), best[part]]
    rows, cols = (best // tw).astype(np.int32), (best % tw).astype(np.int32)
    if sample is None:
        return Matches(rows.reshape(n_b, h, w), cols.reshape(n_b, h, w), cost.reshape(n_b, h, w))
    return Matches(rows, cols, cost)


def match_quality(approx, query, target, origins, window, *, n_sample=2000, rng=None):
    """How close approximate matches come to the exact ones, on a random sample of queries.

    Parameters
    ----------
    approx : Matches
        From :func:`match_windows` for these inputs.
    query, target, origins, window
        As for :func:`match_windows`.
    n_sample : int
        Queries compared with brute force.
    rng : Generator or int, optional

    Returns
    -------
    dict
        ``exact_fraction`` (share of queries whose approximate distance equals
        the exact nearest distance), ``mean_excess_bits`` (mean distance above
        the exact one), ``mean_cost_approx`` / ``mean_cost_exact`` (bits) and
        ``n_sample``.
    """
    rng = np.random.default_rng(rng)
    shape = approx.cost.shape
    pick = rng.integers(0, np.prod(shape), int(n_sample))
    sample = np.stack(np.unravel_index(pick, shape), axis=1)
    exact = brute_force_match(query, target, origins, window, sample=sample)
    got = approx.cost[tuple(sample.T)].astype(np.float64)
    ref = exact.cost.astype(np.float64)
    return {"exact_fraction": float(np.mean(got <= ref)), "mean_excess_bits": float(np.mean(got - ref)),
            "mean_cost_approx": float(got.mean()), "mean_cost_exact": float(ref.mean()), "n_sample": int(n_sample)}


def forward_transport(flash, descriptors, tiling, points, *, valid=None, clip_level=CLIP_LEVEL, iterations=4,
                      rng=None):
    """Permute every flash tile into the master tile's structure.

    Parameters
    ----------
    flash : (H, W, 3) ndarray
        Linear flash photo at the working resolution.
    descriptors : (H, W, 4) ndarray of uint64
        :func:`brief_descriptors` of the guide at the working resolution.
    tiling : Tiling
        The tile grid (:func:`server.twoshot.tiling.plan_tiles`).
    points : (H, W, 3) ndarray
        World positions of the working image's pixels (``camera.surface_points()``).
    valid : (H, W) ndarray of bool, optional
        Pixels the guide covers; default all.
    clip_level : float
        Flash values at or above this (any channel) are unusable.
    iterations : int
        PatchMatch iterations.
    rng : Generator or int, optional

    Returns
    -------
    stack : Stack
        (T, h, w) observations of the master tile, h = w = ``tiling.tile``.
    matches : Matches
        The (T, h, w) matches inside each tile.
    """
    flash = np.asarray(flash, np.float32)
    if flash.shape[:2] != tuple(tiling.shape) or descriptors.shape[:2] != tuple(tiling.shape):
        raise ValueError(f"flash {flash.shape[:2]} and descriptors {descriptors.shape[:2]} must have the "
                         f"working shape {tuple(tiling.shape)}")
    window = (tiling.tile, tiling.tile)
    mr, mc = tiling.window(tiling.master)
    matches = match_windows(descriptors[mr, mc], descriptors, tiling.origins, window,
                            iterations=iterations, rng=rng)
    src_r = tiling.origins[:, 0, None, None] + matches.rows
    src_c = tiling.origins[:, 1, None, None] + matches.cols
    values = flash[src_r, src_c]
    usable = ~clipped_mask(values, clip_level, axis=-1)
    if valid is not None:
        usable &= np.asarray(valid, bool)[src_r, src_c]
    stack = Stack(values=values, points=np.asarray(points, np.float32)[src_r, src_c],
                  weights=usable.astype(np.float32), cost=matches.cost)
    return stack, matches
