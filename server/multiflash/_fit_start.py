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
3. **Specular, roughness and the diffuse level: a lobe search.** For every
   lobe ``(r, F0)`` of :data:`ROUGHNESS_GRID` x :data:`SPECULAR_GRID` (and,
   for an anisotropic fit, every strength of :data:`ANISOTROPY_GRID` and
   tangent of :data:`ROTATION_GRID` too), with ``S_i(r)`` the rendering of a
   flat texel with F0 = 1 (Fresnel 1) and that lobe, every texel's diffuse level ``rho`` is the weighted least
   squares answer of ``o_i / eps_i - F0 S_i(r) = rho G_i`` (brightness,
   unclipped observations; its colour stays that of step 2), and its cost
   the robust (Cauchy) sum of the normalised residuals, a clipped
   observation's counting only where the lobe renders it darker than the
   clipped value (a lower bound: a metal's highlight is mostly clipped). The costs are smoothed over the grid
   (Gaussian, :data:`SEARCH_SIGMA` of its long side) and every texel takes
   the lobe of least smoothed cost. One texel's own cost cannot tell a
   narrow lobe on a slightly tilted facet from a wide one (both light it
   in the one photo whose highlight falls on it), and a per-texel choice
   with the diffuse held falls for the wide one wherever the diffuse start
   is a little low; the texels around it, whose highlights sit at other
   half-vector angles, sample the lobe's shape. The per-texel fit then
   refines every texel's own.
"""

from __future__ import annotations

import cv2
import numpy as np

from server.material import SVBRDF, PointLight, render
from server.material.microfacet import COS_EPS

__all__ = ["HIGHLIGHT_DEG", "DIFFUSE_QUANTILE", "ROUGHNESS_GRID", "SPECULAR_GRID", "ANISOTROPY_GRID", "ROTATION_GRID",
           "SEARCH_SIGMA", "flat_geometry",
           "start_exposures", "start_diffuse", "start_specular"]

HIGHLIGHT_DEG = 15.0
"""Half-vector angle (degrees from the normal) below which a photo sees a texel's highlight."""
DIFFUSE_QUANTILE = 0.25
"""Quantile of the per-photo diffuse estimates taken as the start."""
ROUGHNESS_GRID = (0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.65, 0.8)
"""Roughness values of the lobe search."""
SPECULAR_GRID = tuple(float(v) for v in np.minimum(0.0025 * np.sqrt(2.0) ** np.arange(19), 1.0))
"""F0 values of the lobe search, 0.0025 to 1 in steps of sqrt(2): the albedo scale is the exposures' (relative),
so the grid spans dielectrics and metals under any of them."""
ANISOTROPY_GRID = (0.7,)
"""Anisotropy strength of the lobe search's anisotropic lobes (anisotropic and automatic fits only)."""
ROTATION_GRID = tuple(float(v) for v in np.radians(np.arange(0.0, 180.0, 15.0)))
"""Tangent rotations (radians) of the lobe search (anisotropic fits only; an axis has period pi)."""
SEARCH_SIGMA = 1.0 / 24.0
"""Gaussian sigma of the lobe search's cost smoothing, as a fraction of the grid's long side."""
_MIN_COMMON = 20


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


def _lobes(anisotropic):
    """The search's lobe shapes: ``(roughness, anisotropy, rotation)``, isotropic ones first."""
    shapes = [(r, 0.0, 0.0) for r in ROUGHNESS_GRID]
    if anisotropic:
        shapes += [(r, a, phi) for r in ROUGHNESS_GRID for a in ANISOTROPY_GRID for phi in ROTATION_GRID]
    return shapes


def start_specular(images, usable, seen, points, eyes, lights, exposures, diffuse, gain, noise, shape, *,
                   anisotropic=False):
    """Diffuse, F0, roughness and anisotropy from the lobe search (module docstring, 3).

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
        From :func:`start_diffuse`: its colour is kept, its level searched (kept where no photo saw the
        texel unclipped).
    noise : server.material.uncertainty.Noise
        Its ``cauchy`` scale (1 if None) is the search's.
    shape : (int, int)
        (rows, cols) of the texel grid, ``rows * cols == n``.
    anisotropic : bool
        Also search anisotropic lobes (:data:`ANISOTROPY_GRID` x :data:`ROTATION_GRID`).

    Returns
    -------
    diffuse : (n, 3) ndarray
    specular, roughness, anisotropy, rotation : (n,) ndarray
        F0, roughness, anisotropy strength and tangent rotation (radians; both 0 for an isotropic lobe).
    anisotropic_gain : (n,) ndarray
        How much lower the best lobe's smoothed cost is than the best isotropic one's, relative
        (``1 - best / isotropic``; 0 without ``anisotropic``).
    """
    n = points.shape[0]
    value = images.mean(axis=-1)
    sigma = noise.sigma0 + noise.kappa * np.maximum(value, 0.0)
    weight = np.where(usable, seen, 0.0) / (sigma / exposures[:, None]) ** 2
    bound = np.where(usable, 0.0, seen) / (sigma / exposures[:, None]) ** 2     # clipped: at least this bright
    value = value / exposures[:, None]
    scale = 1.0 if noise.cauchy is None else float(noise.cauchy)
    gg = np.sum(weight * gain * gain, axis=0)
    known = gg > 0
    gg = np.where(known, gg, 1.0)
    spread = max(1.0, SEARCH_SIGMA * max(shape))
    best = np.full(n, np.inf)
    level0 = np.maximum(diffuse.mean(axis=-1), 1e-4)          # kept where no photo saw the texel unclipped
    level = level0.copy()
    choice = np.zeros((n, 4))                                 # F0, roughness, anisotropy, rotation
    isotropic = None
    for r, a, phi in _lobes(anisotropic):
        if a > 0 and isotropic is None:
            isotropic = best.copy()
        lobe = SVBRDF.constant((n, 1), diffuse=0.0, specular=1.0, roughness=r,
                               anisotropy=a if anisotropic else None, anisotropy_rotation=phi)
        basis = np.stack([render(lobe, points[:, None], eye, PointLight(light), dtype=np.float64)[:, 0].mean(axis=-1)
                          for eye, light in zip(eyes, lights)])
        for f0 in SPECULAR_GRID:
            rest = value - f0 * basis
            rho = np.where(known, np.maximum(np.sum(weight * gain * rest, axis=0) / gg, 1e-4), level0)
            excess = rest - rho * gain
            cost = np.sum(np.log1p((weight * excess ** 2 + bound * np.minimum(-excess, 0.0) ** 2) / scale ** 2),
                          axis=0)
            smooth = cv2.GaussianBlur(cost.reshape(shape).astype(np.float32), (0, 0), spread,
                                      borderType=cv2.BORDER_REFLECT).ravel()
            better = smooth < best
            best = np.where(better, smooth, best)
            level = np.where(better, rho, level)
            choice[better] = (f0, r, a, phi)
    colour = diffuse / np.maximum(diffuse.mean(axis=-1, keepdims=True), 1e-6)
    gain = np.zeros(n) if isotropic is None else 1.0 - best / np.maximum(isotropic, 1e-300)
    return (colour * level[:, None],) + tuple(choice.T) + (gain,)
