"""Priors of the multi-flash fit: material clusters, their specular and roughness, and the guide's colour.

Clusters
--------
Texels are grouped into materials by ``cv2.kmeans`` on features of the
coarse diffuse albedo (:func:`diffuse_features`): its mean log (brightness)
and its log-chromaticity (:data:`~server.multiflash._fit_model.CHROMA_BASIS`,
weighted by :data:`CHROMA_WEIGHT`), of ``rho_d +`` :data:`DIFFUSE_FLOOR` so
that a black texel's noisy colour does not count. The number of clusters is
the smallest K from 1 up to :data:`MAX_CLUSTERS` after which one more
cluster no longer lowers the within-cluster spread below
:data:`CLUSTER_GAIN` of it, or whose spread is already below
:data:`CLUSTER_SPREAD` (one material). The start labels are deterministic
(quantiles along the features' principal axis), so the result is too.

A cluster is a metal when its F0 (largest channel, the median over its
texels weighted by their precision, the inverse of their Laplace variance)
exceeds its diffuse albedo (median); only a metal keeps a specular colour
(the median colour of its F0, largest channel 1, with ``specular="rgb"``,
unless nearly grey), every other cluster's F0 is grey: the colour is the
material's, not each texel's noise. Each cluster's specular level and
roughness start as the same weighted medians and are then fitted to all its
texels' observations at once (:func:`~server.multiflash._fit_shared.cluster_step`):
one texel's roughness is poorly known (a handful of photos sample its lobe,
and one sample near the peak only says ``F0 / alpha**2``); a cluster's, whose
texels sample the lobe at every half-vector angle, is not.

Pointwise priors
----------------
Every prior is on one unknown of :class:`~server.multiflash._fit_model.Layout`,
``(x_k - mu_k) / sigma_k``, every ``1 / sigma_k**2`` times ``priors``:

- the start (no clusters yet): log F0 toward log 0.04 and the roughness
  logit toward 0 with :data:`START_SIGMA`, a free specular colour toward grey
  with :data:`SPECULAR_CHROMA_SIGMA`;
- with clusters: log F0 and the roughness logit toward the cluster's with
  :data:`CLUSTER_SIGMA` divided by ``sqrt(g(n))``,
  ``g(n) = 1 + (ONE_PHOTO_GAIN - 1) exp(-(n - 1))`` for n usable (seen,
  unclipped) observations: one photo and the cluster decides, many photos
  and the data does;
- slopes toward 0 (:data:`SLOPE_SIGMA`), weak;
- the anisotropy vector ``w`` toward the start's (the lobe search's, which
  the texels around each one chose; 0 without one) with
  ``ANISOTROPY_SIGMA (1 + |w_start| / 2)``: the vector's length grows as
  ``s**2 / alpha``, so a strong, narrow lobe has ``|w|`` near 10 and a prior
  toward 0 with a fixed sigma would undo it;
- with a guide, the diffuse chromaticity toward the guide's
  (:func:`guide_chroma`, :data:`GUIDE_SIGMA`, weighted by ``guide_seen``).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from server.material.ambient import ambient_field

from ._fit_model import CHROMA_BASIS

__all__ = ["Clusters", "diffuse_features", "find_clusters", "assign", "cluster_statistics", "prior_arrays",
           "guide_chroma"]

MAX_CLUSTERS = 5
"""Most material clusters."""
CLUSTER_GAIN = 0.35
"""One more cluster is kept while it leaves less than this share of the within-cluster spread."""
CLUSTER_SPREAD = 0.05
"""RMS feature distance (log units) below which texels are one material."""
CHROMA_WEIGHT = 2.0
"""Weight of the log-chromaticity features beside the log brightness."""
DIFFUSE_FLOOR = 0.01
"""Added to the diffuse albedo before the logarithm of the features."""
START_SIGMA = {"specular": 1.0, "roughness": 1.0}
"""Sigmas of log F0 (toward log 0.04) and the roughness logit (toward 0) before the clusters."""
SPECULAR_CHROMA_SIGMA = 0.2
"""Sigma of a free specular log-chromaticity toward grey."""
CLUSTER_SIGMA = {"specular": 0.5, "roughness": 0.6}
"""Sigmas of log F0 and the roughness logit toward the cluster's, for many observations."""
ONE_PHOTO_GAIN = 100.0
"""Precision factor of the cluster prior for a texel with one usable observation."""
SLOPE_SIGMA = 0.5
"""Sigma of the slopes toward 0."""
ANISOTROPY_SIGMA = 0.5
"""Sigma of the anisotropy vector toward 0."""
GUIDE_SIGMA = 0.1
"""Sigma of the diffuse log-chromaticity toward the guide's."""
_SAMPLE = 60_000
_METAL_SATURATION = 0.9


@dataclasses.dataclass
class Clusters:
    """The material clusters (module docstring), K of them.

    Attributes
    ----------
    centres : (K, 3) ndarray of float32
        Feature centres (:func:`diffuse_features`).
    share : (K,) ndarray
        Fraction of the seen texels in each cluster.
    specular : (K,) ndarray
        log of F0's largest channel (F0 = exp(specular) colour).
    roughness : (K,) ndarray
        Roughness logit.
    colour : (K, 3) ndarray
        Specular colour, largest channel 1 (grey for a dielectric).
    metal : (K,) ndarray of bool
    diffuse : (K, 3) ndarray
        Median diffuse albedo.
    """

    centres: np.ndarray
    share: np.ndarray
    specular: np.ndarray
    roughness: np.ndarray
    colour: np.ndarray
    metal: np.ndarray
    diffuse: np.ndarray

    def as_dict(self, roughness_of, albedo_scale=1.0):
        """JSON-ready list of the clusters; ``roughness_of`` maps a logit to a roughness, albedos are multiplied by
        ``albedo_scale`` (the maps' units over the fit's)."""
        return [{"share": round(float(s), 4), "diffuse": [round(float(albedo_scale * v), 4) for v in d],
                 "specular": round(float(albedo_scale * np.exp(f)), 4),
                 "specular_colour": [round(float(v), 4) for v in c],
                 "roughness": round(float(roughness_of(r)), 4), "metal": bool(m)}
                for s, d, f, c, r, m in zip(self.share, self.diffuse, self.specular, self.colour, self.roughness,
                                            self.metal)]


def diffuse_features(diffuse):
    """Cluster features (n, 3) float32 of diffuse albedos (n, 3): log brightness and weighted log-chromaticity."""
    log = np.log(np.maximum(diffuse, 0.0) + DIFFUSE_FLOOR)
    return np.column_stack([log.mean(axis=1), CHROMA_WEIGHT * (log @ CHROMA_BASIS)]).astype(np.float32)


def _kmeans(sample, k):
    """Centres (k, 3) and the mean squared distance of ``sample`` to them, from deterministic start labels."""
    if k == 1:
        centre = sample.mean(axis=0, keepdims=True)
        return centre, float(np.mean(np.sum((sample - centre) ** 2, axis=1)))
    centred = sample - sample.mean(axis=0)
    axis = np.linalg.svd(centred[:: max(1, len(centred) // 5000)], full_matrices=False)[2][0]
    rank = np.argsort(np.argsort(centred @ axis))
    labels = (rank * k // len(sample)).astype(np.int32).reshape(-1, 1)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-4)
    compactness, _, centres = cv2.kmeans(sample, k, labels, criteria, 1, cv2.KMEANS_USE_INITIAL_LABELS)
    return centres, float(compactness) / len(sample)


def find_clusters(features, weight):
    """Cluster centres (K, 3) of the texels with ``weight`` > 0 (module docstring).

    Parameters
    ----------
    features : (n, 3) ndarray of float32
    weight : (n,) ndarray
        Texels with zero weight (unseen) are left out.

    Returns
    -------
    (K, 3) ndarray of float32
    """
    sample = np.ascontiguousarray(features[weight > 0], np.float32)
    if len(sample) == 0:
        return np.zeros((1, 3), np.float32)
    sample = sample[:: max(1, len(sample) // _SAMPLE)]
    centres, spread = _kmeans(sample, 1)
    for k in range(2, min(MAX_CLUSTERS, len(sample)) + 1):
        if spread < CLUSTER_SPREAD ** 2:
            break
        more, more_spread = _kmeans(sample, k)
        if more_spread > CLUSTER_GAIN * spread:
            break
        centres, spread = more, more_spread
    return np.asarray(centres, np.float32)


def assign(features, centres):
    """The nearest cluster (n,) of every texel's features (n, 3)."""
    distance = np.sum((features[:, None, :] - centres[None]) ** 2, axis=-1)
    return np.argmin(distance, axis=1)


def _weighted_median(values, weights):
    """The median of ``values`` (m,) under non-negative ``weights`` (m,), not all zero."""
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cumulative, 0.5 * cumulative[-1])])


def cluster_statistics(centres, labels, seen, diffuse, log_specular, roughness_logit, precision, *, coloured):
    """Each cluster's colour, metalness and starting specular and roughness (module docstring).

    Parameters
    ----------
    centres : (K, 3) ndarray
    labels : (n,) ndarray of int
    seen : (n,) ndarray of bool
        Texels some photo saw.
    diffuse : (n, 3) ndarray
        Coarse diffuse albedo.
    log_specular : (n, 3) ndarray
        Coarse log F0 per channel.
    roughness_logit : (n,) ndarray
    precision : (n,) ndarray
        Laplace precision of each texel's log F0 (its weight).
    coloured : bool
        Metals may keep a specular colour (``specular="rgb"``).

    Returns
    -------
    Clusters
        ``specular`` and ``roughness`` are weighted medians, the start of
        :func:`~server.multiflash._fit_shared.cluster_step`.
    """
    k = len(centres)
    colour = np.exp(log_specular - log_specular.max(axis=1, keepdims=True))
    out = {"share": np.zeros(k), "specular": np.zeros(k), "roughness": np.zeros(k), "colour": np.ones((k, 3)),
           "metal": np.zeros(k, bool), "diffuse": np.zeros((k, 3))}
    everyone = seen if np.any(seen) else np.ones_like(seen)
    weight = np.where(np.isfinite(precision), precision, 0.0) + 1e-12
    for c in range(k):
        member = (labels == c) & everyone
        out["share"][c] = np.count_nonzero(member) / max(np.count_nonzero(everyone), 1)
        member = member if np.any(member) else everyone
        out["diffuse"][c] = np.median(diffuse[member], axis=0)
        largest = _weighted_median(log_specular[member].max(axis=1), weight[member])
        out["metal"][c] = np.exp(largest) > out["diffuse"][c].mean()
        if out["metal"][c] and coloured:
            tint = np.array([_weighted_median(colour[member, j], weight[member]) for j in range(3)])
            tint /= tint.max()
            if tint.min() < _METAL_SATURATION:
                out["colour"][c] = tint
        # the level that, times the cluster's colour, fits the texels' F0 best (in logs)
        level = np.mean(log_specular[member] - np.log(out["colour"][c]), axis=1)
        out["specular"][c] = _weighted_median(level, weight[member])
        out["roughness"][c] = _weighted_median(roughness_logit[member], weight[member])
    return Clusters(np.asarray(centres, np.float32), **out)


def prior_arrays(layout, n, *, priors, clusters=None, labels=None, usable=None, guide=None, boost=True,
                 albedo_scale=1.0, anisotropy=None):
    """Pointwise prior weights (1 / sigma) and targets (n, P) (module docstring).

    Parameters
    ----------
    layout : Layout
    n : int
        Texels.
    priors : float
        Multiplies every prior's ``1 / sigma**2`` (the returned weights by its square root), >= 0.
    clusters : Clusters, optional
        With ``labels`` (n,) and ``usable`` (n,) (usable observations per
        texel): the cluster priors; else the start's.
    guide : tuple, optional
        ``(target, weight)``: the guide's diffuse log-chromaticity (n, 2) and its weight (n,).
    boost : bool
        Strengthen the cluster prior where few photos saw (``g(n)``); without,
        every texel's is that of a texel many photos saw (what a material says
        about any of its texels: the prior the confidence counts).
    albedo_scale : float
        The fit's albedo units per albedo (the start's F0 target is 0.04 times it).
    anisotropy : (n, 2) ndarray, optional
        The start's anisotropy vectors ``(w0, w1)``, the anisotropy prior's target; default 0.

    Returns
    -------
    weight, target : (n, P) ndarray
    """
    index = layout.index
    weight = np.zeros((n, layout.size))
    target = np.zeros((n, layout.size))
    if clusters is None:
        weight[:, index["s0"]] = 1.0 / START_SIGMA["specular"]
        target[:, index["s0"]] = np.log(0.04 * albedo_scale)
        weight[:, index["z"]] = 1.0 / START_SIGMA["roughness"]
    else:
        gain = 1.0 + (ONE_PHOTO_GAIN - 1.0) * np.exp(-(np.maximum(usable, 1.0) - 1.0)) if boost else 1.0
        weight[:, index["s0"]] = np.sqrt(gain) / CLUSTER_SIGMA["specular"]
        target[:, index["s0"]] = clusters.specular[labels]
        weight[:, index["z"]] = np.sqrt(gain) / CLUSTER_SIGMA["roughness"]
        target[:, index["z"]] = clusters.roughness[labels]
    if layout.free_colour:
        weight[:, [index["s1"], index["s2"]]] = 1.0 / SPECULAR_CHROMA_SIGMA
    weight[:, [index["p"], index["q"]]] = 1.0 / SLOPE_SIGMA
    if layout.anisotropic:
        start = np.zeros((n, 2)) if anisotropy is None else np.asarray(anisotropy, np.float64)
        columns = [index["w0"], index["w1"]]
        weight[:, columns] = (1.0 / (ANISOTROPY_SIGMA * (1.0 + 0.5 * np.linalg.norm(start, axis=1))))[:, None]
        target[:, columns] = start
    if guide is not None:
        chroma, trust = guide
        weight[:, [index["d1"], index["d2"]]] = np.sqrt(trust)[:, None] / GUIDE_SIGMA
        target[:, [index["d1"], index["d2"]]] = chroma
    return weight * np.sqrt(priors), target


def guide_chroma(guide, guide_seen, diffuse, specular, support=None):
    """The diffuse log-chromaticity (H, W, 2) the guide says, and its weight (H, W).

    The guide sees ``E (rho_d + F0)`` (:mod:`server.material.ambient`); with
    the room light ``E`` from :func:`~server.material.ambient.ambient_field`
    and the current maps, its diffuse is ``g / E - F0`` (at least a tenth of
    ``g / E``), whose log-chromaticity in
    :data:`~server.multiflash._fit_model.CHROMA_BASIS` is the target.

    Parameters
    ----------
    guide : (H, W, 3) ndarray
        The no-flash guide on the grid (linear).
    guide_seen : (H, W) ndarray or None
        Its weight (default ones).
    diffuse, specular : (H, W, 3) ndarray
        Current maps.
    support : (H, W) ndarray, optional
        Trust in the current maps (e.g. whether a photo saw the texel
        unclipped), default ones: the room light is estimated where they are
        known, the colour targeted everywhere.

    Returns
    -------
    target : (H, W, 2) ndarray
    weight : (H, W) ndarray
        ``guide_seen``, zero where a guide channel is black.
    """
    g = np.asarray(guide, np.float64)
    trust = np.ones(g.shape[:2]) if guide_seen is None else np.clip(np.asarray(guide_seen, np.float64), 0.0, 1.0)
    trust = trust * np.all(g > 1e-6, axis=-1)
    known = trust if support is None else trust * np.asarray(support, np.float64)
    log_light = ambient_field(g, np.log(np.maximum(diffuse + specular, 1e-4)), known)
    total = np.exp(np.log(np.maximum(g, 1e-6)) - log_light)
    target = np.log(np.maximum(total - specular, 0.1 * total)) @ CHROMA_BASIS
    return target, trust
