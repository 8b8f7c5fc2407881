"""Step 3: refinement: restore the flash tiles' crispness on the relit master tile (Heeger-Bergen).

The initial fit is smooth and low in contrast. Rendering it under each tile's
flash light gives a stack with the master tile's structure but washed-out
detail; the original flash tiles have the detail but not the structure.
Heeger and Bergen's texture synthesis, *seeded with the relit tile instead of
noise* and with the original flash tile as the exemplar, combines the two
(the thesis, 6.2.1, Figure 6.6): the histograms of every band of a steerable
pyramid of the seed, and of the image itself, are matched to the exemplar's,
repeatedly; the seed's spatial structure survives, the exemplar's band
statistics (contrast, sharpness, highlight levels) are imposed.

Colour follows Heeger and Bergen: the channels are decorrelated by the
principal axes of the exemplar's colours, synthesised separately and mixed
back. The pyramid is :class:`pyrtools.pyramids.SteerablePyramidFreq`
(Simoncelli and Freeman 1995, built in the Fourier domain), ``order`` + 1
orientations.

The refined tiles are rendered, and later fitted, at the *tile's own*
position: pixel (r, c) of refined tile t lies at tile t's pixel (r, c), so its
light is the light of the exemplar it borrowed detail from.

References
----------
.. [1] D. J. Heeger, J. R. Bergen, "Pyramid-based texture analysis/synthesis",
   SIGGRAPH 1995.
.. [2] E. P. Simoncelli, W. T. Freeman, "The steerable pyramid: a flexible
   architecture for multi-scale derivative computation", ICIP 1995.
"""

from __future__ import annotations

import numpy as np

from server.capture import CLIP_LEVEL, clipped_mask

from .transport import Stack

__all__ = ["match_histogram", "heeger_bergen", "refine_stack", "layout_points", "refined_stack"]


def match_histogram(image, reference):
    """``image`` remapped monotonically so its value histogram is ``reference``'s.

    Parameters
    ----------
    image, reference : ndarray
        Any shapes; for equal sizes the result is exactly a permutation of
        ``reference``'s values, otherwise its quantiles are interpolated.

    Returns
    -------
    ndarray
        Shaped like ``image``.
    """
    flat = np.asarray(image, np.float64).ravel()
    ref = np.sort(np.asarray(reference, np.float64).ravel())
    order = np.argsort(flat, kind="stable")
    out = np.empty_like(flat)
    if ref.size == flat.size:
        out[order] = ref
    else:
        out[order] = np.interp(np.linspace(0, 1, flat.size), np.linspace(0, 1, ref.size), ref)
    return out.reshape(np.shape(image))


def _pyramid(image, height, order):
    from pyrtools.pyramids import SteerablePyramidFreq

    return SteerablePyramidFreq(image, height=height, order=order, is_complex=False)


def heeger_bergen(seed, exemplar, *, iterations=4, height=None, order=3):
    """Heeger-Bergen synthesis of one grey image, seeded: ``seed`` gets ``exemplar``'s band statistics.

    Parameters
    ----------
    seed, exemplar : (h, w) ndarray
        Same shape.
    iterations : int
        Rounds of band and image histogram matching.
    height : int, optional
        Pyramid levels; default ``log2(min(h, w)) - 3`` (coarsest band about
        8 pixels), at least 1.
    order : int
        Steerable filter order; order + 1 orientations.

    Returns
    -------
    (h, w) ndarray of float64
    """
    seed = np.asarray(seed, np.float64)
    exemplar = np.asarray(exemplar, np.float64)
    if seed.shape != exemplar.shape or seed.ndim != 2:
        raise ValueError(f"seed and exemplar must be 2-D images of one shape, got {seed.shape} and {exemplar.shape}")
    if height is None:
        height = max(1, int(np.log2(min(seed.shape))) - 3)
    target = _pyramid(exemplar, height, order).pyr_coeffs
    image = match_histogram(seed, exemplar)
    for _ in range(int(iterations)):
        pyr = _pyramid(image, height, order)
        for key, band in pyr.pyr_coeffs.items():
            pyr.pyr_coeffs[key] = match_histogram(band, target[key])
        image = match_histogram(pyr.recon_pyr(), exemplar)
    return image


def _colour_basis(exemplar):
    """Mean (3,) and orthonormal principal axes (3, 3) of the exemplar's colours."""
    pixels = exemplar.reshape(-1, 3)
    mean = pixels.mean(axis=0)
    _, vectors = np.linalg.eigh(np.cov((pixels - mean).T) + 1e-12 * np.eye(3))
    return mean, vectors


def refine_stack(relit, exemplars, *, iterations=4, height=None, order=3):
    """Refine every relit tile with detail from its exemplar tile.

    Parameters
    ----------
    relit : (T, h, w, 3) ndarray
        The fitted master tile rendered at each tile's place.
    exemplars : (T, h, w, 3) ndarray
        The flash photo's tiles.
    iterations, height, order
        As for :func:`heeger_bergen`.

    Returns
    -------
    (T, h, w, 3) ndarray of float32
    """
    relit = np.asarray(relit, np.float64)
    exemplars = np.asarray(exemplars, np.float64)
    if relit.shape != exemplars.shape or relit.ndim != 4 or relit.shape[-1] != 3:
        raise ValueError(f"relit and exemplars must both be (T, h, w, 3), got {relit.shape} and {exemplars.shape}")
    out = np.empty(relit.shape, np.float32)
    for t in range(relit.shape[0]):
        mean, axes = _colour_basis(exemplars[t])
        seed = (relit[t] - mean) @ axes
        example = (exemplars[t] - mean) @ axes
        channels = [heeger_bergen(seed[..., k], example[..., k], iterations=iterations, height=height, order=order)
                    for k in range(3)]
        out[t] = np.stack(channels, axis=-1) @ axes.T + mean
    return out


def layout_points(points, tiling):
    """World positions (T, h, w, 3) of each tile's own pixels."""
    return np.stack([np.asarray(points, np.float32)[tiling.window(t)] for t in range(tiling.n_tiles)])


def refined_stack(refined, points, *, clip_level=CLIP_LEVEL):
    """The refined tiles as observations at their own tiles' positions.

    Parameters
    ----------
    refined : (T, h, w, 3) ndarray
        :func:`refine_stack` output.
    points : (T, h, w, 3) ndarray
        :func:`layout_points`.
    clip_level : float or (T,) array_like
        Refined values at or above this (per tile) are unusable (inherited clipping).

    Returns
    -------
    Stack
    """
    level = np.asarray(clip_level, np.float64).reshape(-1, 1, 1, 1) if np.ndim(clip_level) else clip_level
    weights = (~clipped_mask(refined, level, axis=-1)).astype(np.float32)
    return Stack(values=np.asarray(refined, np.float32), points=np.asarray(points, np.float32), weights=weights)
