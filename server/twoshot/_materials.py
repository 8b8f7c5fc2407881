"""Step 4a (beyond the paper): the master tile's materials, metalness decided per material, not per texel.

The tile fit (steps 2-4) decides each texel's split between diffuse and
specular under smoothness priors that let a gold foil's F0 spread into the
teal card beside it; on a mosaic most texels can come out with F0 above
their diffuse. Here the split is decided once per material:

1. **materials**: the colour clusters of the guide's master tile over its
   vignetting (:func:`server.capture.colour_clusters`; the room sees a
   metal's F0 and a dielectric's albedo, so the guide tells the materials
   apart);
2. **the flash's split**: the observations of the forward stack are affine
   in the albedos for the fitted roughness, normals and anisotropy,
   ``o = rho_d D + F0 S + C`` (renderings of unit diffuse, unit specular and
   the Fresnel offset), so one F0 per cluster (per channel, shared by its
   texels) and one diffuse per texel are a linear least-squares fit
   (:func:`cluster_fit`), the data weighted as in step 2; a cluster's
   diffuse is its texels' median;
3. **the guide's total**: under the room's light a material reflects its
   total albedo ``rho_d + F0`` (:mod:`server.twoshot.photometric`), which
   the flash misses for a metal whose highlight is clipped or off the tile's
   observations (it then reads as a dark diffuse). The guide's units are the
   flash fit's times ``c``, the largest ratio of a cluster's flash total to
   its guide colour (luminance; a dielectric's, whose flash sees all of
   it), and a cluster's F0 is the larger of the flash's and the guide's
   total less the diffuse, ``c t - rho_d``. A tile of one material has no
   dielectric to set ``c`` by: its diffuse and F0 are the fit's medians;
4. **metalness**: a cluster is a metal when :func:`server.capture.is_metal`
   says so of its diffuse and F0, both brought to a plausible scale (the
   fit's albedos are relative, docs/conventions.md: the largest channel of
   the brightest cluster's ``rho_d + F0`` is taken to
   :data:`PLAUSIBLE_ALBEDO`);
5. **texels** (:func:`material_texels`): a texel of a dielectric cluster
   whose F0 is above :data:`DIELECTRIC_F0_MAX` (at that scale) or a metal's
   gets its cluster's F0, grey and within the dielectric range; a texel of
   a metal cluster that is no metal gets its cluster's F0. Either then gets the diffuse that
   explains its observations best for that F0 (an unobserved texel keeps
   the fit's). The other texels keep the fit's answer.

Step 6 (:mod:`server.twoshot.photometric`) lets only the pixels of a metal
cluster (:meth:`TileMaterials.metal_pixels`) be, or become, metals.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.capture import ColourClusters, colour_clusters, is_metal, luminance
from server.material.uncertainty import Noise

from .initial_fit import render_stack

__all__ = ["PLAUSIBLE_ALBEDO", "DIELECTRIC_F0_MIN", "DIELECTRIC_F0_MAX", "TileMaterials", "cluster_fit",
           "material_texels", "tile_materials"]

PLAUSIBLE_ALBEDO = 0.5
"""The largest channel of the brightest cluster's total albedo ``rho_d + F0`` at the scale metalness is judged at."""
DIELECTRIC_F0_MIN = 0.02
"""Least F0 (channel mean, at the plausible scale) a dielectric texel is given ..."""
DIELECTRIC_F0_MAX = 0.08
"""... and the most: above it (or as a metal) a dielectric cluster's texel gets its cluster's grey F0."""


@dataclasses.dataclass(frozen=True)
class TileMaterials:
    """The master tile's materials and their metalness (:func:`tile_materials`).

    Attributes
    ----------
    clusters : ColourClusters
        Colour clusters of the guide's master tile over its vignetting (linear RGB of the guide).
    metal : (K,) ndarray of bool
        Whether each cluster is a metal.
    diffuse, specular : (K, 3) ndarray
        Each cluster's diffuse and F0 (module docstring, 2-3), in the fit's units.
    albedo_scale : float
        The factor that brings the fit's albedos to the plausible scale of :func:`server.capture.is_metal`.
    labels : (h, w) ndarray of int
        The cluster of each master-tile texel.
    photo_shares : (K,) ndarray
        Each cluster's share of the guide's covered pixels.
    metal_fraction : float
        Share of the master tile's texels that are metals (:func:`server.capture.is_metal` of the final tile's
        maps, at the plausible scale).
    refit : int
        Texels given their cluster's F0 (:func:`material_texels`).
    """

    clusters: ColourClusters
    metal: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    albedo_scale: float
    labels: np.ndarray
    photo_shares: np.ndarray
    metal_fraction: float = 0.0
    refit: int = 0

    @property
    def tile_shares(self):
        """(K,) share of the master tile's texels in each cluster."""
        return np.bincount(self.labels.ravel(), minlength=len(self.metal)) / self.labels.size

    def metal_pixels(self, albedo):
        """(H, W) bool: the pixels of an albedo-like image (the guide over its vignetting) in a metal cluster."""
        return self.metal[self.clusters.assign(albedo)]

    def as_dict(self):
        """JSON-ready: per cluster its guide colour, photo and tile shares, metalness, diffuse and F0 (fit units)."""
        rows = []
        for k, entry in enumerate(self.clusters.as_dict()):
            rows.append({"rgb": entry["rgb"], "photo_share": round(float(self.photo_shares[k]), 4),
                         "metal": bool(self.metal[k]), "tile_share": round(float(self.tile_shares[k]), 4),
                         "diffuse_rgb": [round(float(v), 5) for v in self.diffuse[k]],
                         "f0_rgb": [round(float(v), 5) for v in self.specular[k]]})
        return {"clusters": rows, "metal_fraction": round(float(self.metal_fraction), 4),
                "albedo_scale": round(float(self.albedo_scale), 5), "texels_refit": int(self.refit),
                "plausible_albedo": PLAUSIBLE_ALBEDO}


def _affine_parts(svbrdf, points, eye, light):
    """Renderings (T, h, w, 3) of the tile's geometry on unit diffuse (D), unit specular (S) and the Fresnel offset (C)."""
    zeros = np.zeros(svbrdf.shape + (3,), np.float32)
    ones = np.ones(svbrdf.shape + (3,), np.float32)
    offset = render_stack(svbrdf.replace(diffuse=zeros, specular=zeros), points, eye, light).astype(np.float64)
    diffuse = render_stack(svbrdf.replace(diffuse=ones, specular=zeros), points, eye, light) - offset
    specular = render_stack(svbrdf.replace(diffuse=zeros, specular=ones), points, eye, light) - offset
    return diffuse, specular, offset


def _texel_terms(stack, svbrdf, eye, light, noise):
    """Per texel and channel the diffuse ``a - F0 b`` that fits its observations for an F0, and the F0 sums.

    Returns ``a``, ``b`` (h, w, 3; NaN where a texel has no usable
    observation) and the numerator and denominator (h, w, 3, 0 there) of the
    F0 of least squares over the texel's observations.
    """
    values = np.asarray(stack.values, np.float64)
    weights = np.asarray(stack.weights, np.float64)[..., None] / (noise.sigma0 + noise.kappa * np.maximum(values, 0))**2
    d, s, c = _affine_parts(svbrdf, stack.points, eye, light)
    dd = np.sum(weights * d * d, axis=0)
    seen = dd > 1e-12 * max(float(dd.max()), 1e-300)
    dd = np.where(seen, dd, 1.0)
    a = np.sum(weights * d * (values - c), axis=0) / dd
    b = np.sum(weights * d * s, axis=0) / dd
    u, v = values - c - a * d, s - b * d
    numerator = np.where(seen, np.sum(weights * u * v, axis=0), 0.0)
    denominator = np.where(seen, np.sum(weights * v * v, axis=0), 0.0)
    return np.where(seen, a, np.nan), np.where(seen, b, np.nan), numerator, denominator


def cluster_fit(stack, svbrdf, labels, count, *, eye, light, noise=None):
    """One F0 per cluster and one diffuse per texel, by linear least squares on the stack (module docstring, 2).

    Parameters
    ----------
    stack : Stack
        The observations the tile was fitted to (T, h, w).
    svbrdf : SVBRDF
        The fitted tile (its roughness, normals and anisotropy are kept).
    labels : (h, w) ndarray of int
        Cluster of each texel, in ``0 .. count - 1``.
    count : int
        Number of clusters.
    eye, light
        The fit's viewer and flash.
    noise : server.material.uncertainty.Noise, optional
        Weights of the data, as in step 2.

    Returns
    -------
    specular : (count, 3) ndarray
        Each cluster's F0 (>= 0; 0 for a cluster without observations).
    a, b : (h, w, 3) ndarray
        A texel's diffuse of least squares for an F0 is ``max(a - F0 b, 0)``
        (NaN for a texel without a usable observation).
    """
    noise = Noise() if noise is None else noise
    a, b, numerator, denominator = _texel_terms(stack, svbrdf, eye, light, noise)
    flat = np.asarray(labels).ravel()
    sums = [np.stack([np.bincount(flat, weights=m[..., k].ravel(), minlength=count) for k in range(3)], axis=1)
            for m in (numerator, denominator)]
    specular = np.where(sums[1] > 0, sums[0] / np.maximum(sums[1], 1e-300), 0.0)
    return np.maximum(specular, 0.0), a, b


def tile_materials(guide_tile, stack, svbrdf, *, eye, light, photo=None, photo_valid=None, noise=None):
    """The master tile's materials and which are metals (module docstring, 1-4).

    Parameters
    ----------
    guide_tile : (h, w, 3) ndarray
        The guide's master tile over its vignetting (linear).
    stack, svbrdf, eye, light, noise
        As :func:`cluster_fit`.
    photo : (H, W, 3) ndarray, optional
        The whole guide over its vignetting, for the clusters' photo shares (default the tile's).
    photo_valid : (H, W) ndarray of bool, optional
        Its covered pixels.

    Returns
    -------
    materials : TileMaterials
        ``metal_fraction`` and ``refit`` still 0 (:func:`material_texels` fills them in).
    a, b : (h, w, 3) ndarray
        As :func:`cluster_fit`.
    """
    clusters = colour_clusters(guide_tile)
    labels = clusters.assign(guide_tile)
    count = len(clusters.shares)
    flash_f0, a, b = cluster_fit(stack, svbrdf, labels, count, eye=eye, light=light, noise=noise)
    texel_diffuse = np.maximum(a - flash_f0[labels] * b, 0.0)            # NaN where unseen: left out
    seen = np.isfinite(texel_diffuse).all(axis=-1)
    diffuse = np.stack([np.median(texel_diffuse[seen & (labels == k)], axis=0) if np.any(seen & (labels == k))
                        else np.zeros(3) for k in range(count)])
    if count == 1:           # one material: no dielectric to bring the guide to the fit's units; the fit's medians
        diffuse = np.median(np.asarray(svbrdf.diffuse, np.float64).reshape(-1, 3), axis=0)[None]
        specular = np.median(np.asarray(svbrdf.specular, np.float64).reshape(-1, 3), axis=0)[None]
    else:
        guide_total = np.asarray(clusters.centres, np.float64)
        units = float(np.max(luminance(diffuse + flash_f0) / np.maximum(luminance(guide_total), 1e-12)))
        specular = np.maximum(flash_f0, units * guide_total - diffuse)
    scale = PLAUSIBLE_ALBEDO / max(float((diffuse + specular).max()), 1e-12)
    metal = is_metal(scale * diffuse, scale * specular)
    photo_shares = (clusters.shares if photo is None else clusters.shares_of(photo, photo_valid))
    return TileMaterials(clusters, metal, diffuse, specular, scale, labels, photo_shares), a, b


def material_texels(svbrdf, materials, a, b):
    """The tile's texels made to agree with their material (module docstring, 5), and the materials completed.

    Parameters
    ----------
    svbrdf : SVBRDF
        The fitted tile.
    materials : TileMaterials
        From :func:`tile_materials`.
    a, b : (h, w, 3) ndarray
        From :func:`tile_materials`.

    Returns
    -------
    svbrdf : SVBRDF
        The tile: no metal texel in a dielectric cluster, a metal cluster's
        non-metal texels with its F0.
    materials : TileMaterials
        With ``metal_fraction`` (of the returned tile) and ``refit``.
    """
    scale = materials.albedo_scale
    diffuse = np.asarray(svbrdf.diffuse, np.float64)
    specular = np.asarray(svbrdf.specular, np.float64)
    metal = materials.metal[materials.labels]
    texel_metal = is_metal(scale * diffuse, scale * specular)
    offending = ~metal & ((scale * specular.mean(axis=-1) > DIELECTRIC_F0_MAX) | texel_metal)
    grey = np.clip(materials.specular.mean(axis=1), DIELECTRIC_F0_MIN / scale, DIELECTRIC_F0_MAX / scale)
    own = np.where(materials.metal[:, None], materials.specular, grey[:, None])[materials.labels]
    changed = offending | (metal & ~texel_metal)
    specular = np.where(changed[..., None], own, specular)
    refitted = np.maximum(a - own * b, 0.0)
    diffuse = np.where(changed[..., None] & np.isfinite(refitted), refitted, diffuse)
    fixed = svbrdf.replace(diffuse=diffuse.astype(np.float32), specular=specular.astype(np.float32))
    fraction = float(np.mean(is_metal(scale * diffuse, scale * specular)))
    return fixed, dataclasses.replace(materials, metal_fraction=fraction, refit=int(changed.sum()))
