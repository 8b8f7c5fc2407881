"""Periodic resampling of a tileable SVBRDF to another texel count over the same surface.

A tile fitted at a working resolution (one-shot) is compared with, or laid
over, a full-resolution photo texel for texel after :func:`resample_tile`.
"""

from __future__ import annotations

import numpy as np

from .microfacet import MIN_ROUGHNESS

__all__ = ["resample_tile"]


def resample_tile(tile, shape):
    """A tileable SVBRDF resampled to ``shape`` by periodic (Fourier) interpolation.

    The tile covers the same surface area at the new texel count, so a
    one-shot tile fitted at the working resolution can be compared with, or
    laid over, the full-resolution photo texel for texel. Albedos are
    resampled in log space (they stay positive), roughness is clipped to
    ``[MIN_ROUGHNESS, 1]``, and normals go through their slopes ``-n_xy / n_z``
    (physical slopes do not change with the texel size) and are
    re-normalised.

    Parameters
    ----------
    tile : SVBRDF
        Periodic maps (e.g. ``metadata["tileable"]``), isotropic.
    shape : (int, int)
        (rows, cols) of the result.

    Returns
    -------
    SVBRDF
        Same model and metadata, maps of ``shape``.
    """
    from scipy.signal import resample

    rows, cols = (int(v) for v in shape)
    if rows < 1 or cols < 1:
        raise ValueError(f"shape must be positive (rows, cols), got {shape!r}")
    if tile.is_anisotropic:
        raise ValueError("resample_tile takes isotropic tiles (anisotropy directions do not resample linearly)")
    if (rows, cols) == tile.shape:
        return tile.copy()

    def periodic(a):
        return resample(resample(np.asarray(a, np.float64), rows, axis=0), cols, axis=1)

    normal = np.asarray(tile.normal, np.float64)
    slopes = periodic(-normal[..., :2] / np.maximum(normal[..., 2:], 1e-6))
    raw = np.concatenate([-slopes, np.ones((rows, cols, 1))], axis=-1)
    return tile.replace(
        diffuse=np.exp(periodic(np.log(np.maximum(tile.diffuse, 1e-6)))).astype(np.float32),
        specular=np.exp(periodic(np.log(np.maximum(tile.specular, 1e-6)))).astype(np.float32),
        roughness=np.clip(periodic(tile.roughness), MIN_ROUGHNESS, 1.0).astype(np.float32),
        normal=(raw / np.linalg.norm(raw, axis=-1, keepdims=True)).astype(np.float32))
