"""The closed-form start of the multi-flash fit: exposures, diffuse, specular and roughness.

Everything here treats the sample as flat (normal +z), with each photo's
exact near point light. For photo i and texel t, ``G_it = cos_i / (pi r^2)``
is the radiance of a unit white Lambertian texel under a flash of intensity
1 (``cos_i`` the light's cosine, r its distance), and ``theta_h`` the angle
of the half vector from the normal: photos with ``theta_h`` below
:data:`HIGHLIGHT_DEG` see a highlight there.

1. **Exposures.** Photo i against the first: the median over the texels
   both see, unclipped and away from both highlights, of
   ``(o_i / G_i) / (o_0 / G_0)`` (means over RGB); where fewer than 20
   texels are, with half the highlight angle, then with none.
2. **Diffuse.** Per texel, over the photos that see it unclipped and away
   from the highlight (all that see it unclipped where none is away), the
   :data:`DIFFUSE_QUANTILE` quantile by brightness of
   ``o_i / (eps_i G_i)``: the specular lobe only adds light, so a low
   quantile is the least contaminated estimate, and not the minimum, which
   is the noisiest.
3. **Specular and roughness.** The highlight excess
   ``y_i = o_i / eps_i - rho_d G_i`` (brightness) is fitted by
   ``F0 S_i(r)``, with ``S_i(r)`` the rendering of a flat texel with F0 = 1
   (Fresnel 1) and roughness r, in closed form (weighted least squares) for
   every r of :data:`ROUGHNESS_GRID`; each texel takes the r of least
   residual. Texels whose best lobe is below twice the noise anywhere (no
   highlight seen) take the medians of the others.
"""

from __future__ import annotations

import numpy as np

from server.material import SVBRDF, PointLight, render
from server.material.microfacet import COS_EPS

__all__ = ["HIGHLIGHT_DEG", "DIFFUSE_QUANTILE", "ROUGHNESS_GRID", "flat_geometry", "start_exposures",
           "start_diffuse", "start_specular"]

HIGHLIGHT_DEG = 15.0
"""Half-vector angle (degrees from the normal) below which a photo sees a texel's highlight."""
DIFFUSE_QUANTILE = 0.25
"""Quantile of the per-photo diffuse estimates taken as the start."""
ROUGHNESS_GRID = (0.12, 0.2, 0.3, 0.45, 0.65, 0.9)
"""Roughness values the start chooses from."""
_MIN_COMMON = 20
_FALLBACK = {"specular": 0.04, "roughness": 0.5}


def flat_geometry(points, eyes, lights):
    """``G`` (N, n) and the half-vector angle ``theta_h`` (N, n, degrees) of a flat sample (module docstring).

    Parameters
    ----------
    points : (n, 3) ndarray
        Texel positions (z = 0).
    eyes, lights : (N, 3) ndarray
        Camera and flash positions.

    Returns
    -------
    gain : (N, n) ndarray
        ``cos_i / (pi r^2)``, zero where the light or the eye is below the plane's horizon.
    half_angle : (N, n) ndarray
    """
    to_light = lights[:, None, :] - points[None]
    to_eye = eyes[:, None, :] - points[None]
    r = np.linalg.norm(to_light, axis=-1)
    wi = to_light / r[..., None]
    wo = to_eye / np.linalg.norm(to_eye, axis=-1, keepdims=True)
    h = wi + wo
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    front = (wi[..., 2] > COS_EPS) & (wo[..., 2] > COS_EPS)
    gain = np.where(front, wi[..., 2] / (np.pi * r * r), 0.0)
    return gain, np.degrees(np.arccos(np.clip(h[..., 2], -1.0, 1.0)))


def start_exposures(images, usable, gain, half_angle, fallback):
    """Exposures (N,) relative to the first photo (module docstring, 1).

    Parameters
    ----------
    images : (N, n, 3) ndarray
    usable : (N, n) ndarray of bool
        Seen and not clipped.
    gain, half_angle : (N, n) ndarray
        From :func:`flat_geometry`.
    fallback : (N,) ndarray
        Used (relative to the first) for a photo sharing fewer than 20 usable texels with the first.

    Returns
    -------
    (N,) ndarray
        ``exposures[0] == 1``.
    """
    level = images.mean(axis=-1) / np.maximum(gain, 1e-12)
    out = np.asarray(fallback, np.float64) / float(fallback[0])
    for i in range(1, len(images)):
        for limit in (HIGHLIGHT_DEG, HIGHLIGHT_DEG / 2, 0.0):
            common = usable[0] & usable[i] & (gain[0] > 0) & (gain[i] > 0) & (level[0] > 0)
            common &= (half_angle[0] > limit) & (half_angle[i] > limit)
            if np.count_nonzero(common) >= _MIN_COMMON:
                out[i] = float(np.median(level[i][common] / level[0][common]))
                break
    out[0] = 1.0
    return out


def start_diffuse(images, usable, gain, half_angle, exposures):
    """Diffuse albedo (n, 3) and whether each texel had an estimate (n,) (module docstring, 2)."""
    estimate = images / (exposures[:, None, None] * np.maximum(gain, 1e-12)[..., None])
    valid = usable & (gain > 0)
    away = valid & (half_angle > HIGHLIGHT_DEG)
    pool = np.where(np.any(away, axis=0)[None], away, valid)
    count = pool.sum(axis=0)
    brightness = np.where(pool, estimate.mean(axis=-1), np.inf)
    order = np.argsort(brightness, axis=0)
    pick = np.floor(DIFFUSE_QUANTILE * np.maximum(count - 1, 0)).astype(int)
    chosen = np.take_along_axis(order, pick[None], axis=0)[0]
    diffuse = estimate[chosen, np.arange(estimate.shape[1])]
    known = count > 0
    fill = np.median(diffuse[known], axis=0) if np.any(known) else np.full(3, 0.5)
    return np.where(known[:, None], np.maximum(diffuse, 1e-4), fill), known


def start_specular(images, usable, seen, points, eyes, lights, exposures, diffuse, gain, noise):
    """F0 (n,) and roughness (n,) from the highlight excess (module docstring, 3).

    Parameters
    ----------
    images, usable, gain
        As for :func:`start_exposures`.
    seen : (N, n) ndarray
        Observation weights.
    points, eyes, lights
        As for :func:`flat_geometry`.
    exposures : (N,) ndarray
    diffuse : (n, 3) ndarray
    noise : server.material.uncertainty.Noise

    Returns
    -------
    specular, roughness : (n,) ndarray
    """
    n = points.shape[0]
    value = images.mean(axis=-1)
    excess = value / exposures[:, None] - diffuse.mean(axis=-1)[None] * gain
    sigma = (noise.sigma0 + noise.kappa * np.maximum(value, 0.0)) / exposures[:, None]
    weight = np.where(usable, seen, 0.0) / sigma ** 2
    best = np.full(n, np.inf)
    specular = np.full(n, _FALLBACK["specular"])
    roughness = np.full(n, _FALLBACK["roughness"])
    signal = np.zeros(n)
    for r in ROUGHNESS_GRID:
        lobe = SVBRDF.constant((n, 1), diffuse=0.0, specular=1.0, roughness=r)
        basis = np.stack([render(lobe, points[:, None], eye, PointLight(light), dtype=np.float64)[:, 0].mean(axis=-1)
                          for eye, light in zip(eyes, lights)])
        f0 = np.clip(np.sum(weight * basis * excess, axis=0) / np.maximum(np.sum(weight * basis ** 2, axis=0), 1e-30),
                     1e-3, 1.0)
        cost = np.sum(weight * (excess - f0 * basis) ** 2, axis=0)
        better = cost < best
        best = np.where(better, cost, best)
        specular = np.where(better, f0, specular)
        roughness = np.where(better, r, roughness)
        signal = np.where(better, np.max(np.where(usable, f0 * basis / sigma, 0.0), axis=0), signal)
    seen_lobe = signal > 2.0
    if np.any(seen_lobe):
        specular = np.where(seen_lobe, specular, np.median(specular[seen_lobe]))
        roughness = np.where(seen_lobe, roughness, np.median(roughness[seen_lobe]))
    else:
        specular[:] = _FALLBACK["specular"]
        roughness[:] = _FALLBACK["roughness"]
    return specular, roughness
