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
    re-normalised. Anisotropy goes through its doubled-angle vector
    ``s (cos 2 phi, sin 2 phi)`` (a tangent and its opposite are one value, and
    the angle does not wrap): its length, clipped to [0, 1], is the strength
    and half its angle, in [0, pi), the rotation.

    Parameters
    ----------
    tile : SVBRDF
        Periodic maps (e.g. ``metadata["tileable"]``).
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
    if (rows, cols) == tile.shape:
        return tile.copy()

    def periodic(a):
        return resample(resample(np.asarray(a, np.float64), rows, axis=0), cols, axis=1)

    normal = np.asarray(tile.normal, np.float64)
    slopes = periodic(-normal[..., :2] / np.maximum(normal[..., 2:], 1e-6))
    raw = np.concatenate([-slopes, np.ones((rows, cols, 1))], axis=-1)
    anisotropy = {}
    if tile.is_anisotropic:
        doubled = 2.0 * np.asarray(tile.anisotropy_rotation, np.float64)
        vector = periodic(np.asarray(tile.anisotropy, np.float64)[..., None]
                          * np.stack([np.cos(doubled), np.sin(doubled)], axis=-1))
        anisotropy = {"anisotropy": np.clip(np.hypot(vector[..., 0], vector[..., 1]), 0.0, 1.0).astype(np.float32),
                      "anisotropy_rotation": np.mod(0.5 * np.arctan2(vector[..., 1], vector[..., 0]),
                                                    np.pi).astype(np.float32)}
    return tile.replace(**anisotropy,
        diffuse=np.exp(periodic(np.log(np.maximum(tile.diffuse, 1e-6)))).astype(np.float32),
        specular=np.exp(periodic(np.log(np.maximum(tile.specular, 1e-6)))).astype(np.float32),
        roughness=np.clip(periodic(tile.roughness), MIN_ROUGHNESS, 1.0).astype(np.float32),
        normal=(raw / np.linalg.norm(raw, axis=-1, keepdims=True)).astype(np.float32))
