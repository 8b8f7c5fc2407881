"""The materials a texture holds: colour clusters of its albedo, their area shares, and which are metals.

A mosaic of teal cards, grey cards and gold foil is three materials; a tile
method must keep all three in their area shares, and decide metalness per
material, not for the whole tile (a gold foil stays a gold metal beside a
teal dielectric). :func:`colour_clusters` finds the materials as k-means
clusters of log albedo (so a dark material is as distinct as a bright one),
:meth:`ColourClusters.assign` labels any image by them, and
:func:`is_metal` is the one rule by which a material is a metal.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from ._colour import luminance

__all__ = ["MAX_CLUSTERS", "METAL_F0", "MIN_CLUSTER_SHARE", "SEPARATION", "ColourClusters", "colour_clusters", "is_metal"]

MAX_CLUSTERS = 5
"""Most materials one texture is split into."""
MIN_CLUSTER_SHARE = 0.03
"""A cluster covers at least this share of the pixels, or the split that made it is not kept."""
SEPARATION = 2.0
"""Clusters are distinct materials when every two centres lie this many times the sum of their radii apart (log
RGB; a radius is the median distance of the members to their centre, which the pixels mixing two materials at
their borders do not widen): one Gaussian colour split in two
lies about 0.5 apart, two materials of a mosaic 5 to 50."""
METAL_F0 = 0.2
"""Least F0 (channel mean) of a metal: above every dielectric's."""
_SAMPLES = 20000
"""Pixels the clusters are fitted on (an even subsample of the valid ones)."""


@dataclasses.dataclass(frozen=True)
class ColourClusters:
    """The colour clusters of an albedo image (:func:`colour_clusters`).

    Attributes
    ----------
    centres : (K, 3) ndarray
        Each cluster's median linear RGB, brightest share first.
    shares : (K,) ndarray
        The share of the valid pixels in each cluster (sums to 1).
    floor : float
        The floor added before the log (the feature space: ``log(rgb + floor)``).
    """

    centres: np.ndarray
    shares: np.ndarray
    floor: float

    def assign(self, image):
        """(H, W) label of each pixel of an albedo ``image`` (H, W, 3): its nearest centre in log RGB."""
        image = np.maximum(np.asarray(image, np.float64), 0.0)
        features = np.log(image + self.floor)
        centres = np.log(np.asarray(self.centres, np.float64) + self.floor)
        distance = ((features[..., None, :] - centres) ** 2).sum(axis=-1)
        return np.argmin(distance, axis=-1)

    def shares_of(self, image, valid=None):
        """(K,) share of the (valid) pixels of ``image`` nearest each centre."""
        labels = self.assign(image)
        labels = labels if valid is None else labels[np.asarray(valid, bool)]
        return np.bincount(labels.ravel(), minlength=len(self.shares)) / max(labels.size, 1)

    def as_dict(self):
        """JSON-ready description: per cluster its ``rgb`` and ``share``."""
        return [{"rgb": [round(float(v), 5) for v in c], "share": round(float(s), 4)}
                for c, s in zip(self.centres, self.shares)]


def _separation(features, labels, centres):
    """Least distance between two centres over the sum of their radii (median distance of members to centre)."""
    distance = np.linalg.norm(features - centres[labels], axis=1)
    radius = np.array([np.median(distance[labels == k]) for k in range(len(centres))])
    gap = np.linalg.norm(centres[:, None] - centres[None], axis=-1)
    ratio = gap / np.maximum(radius[:, None] + radius[None], 1e-6)
    return float(ratio[~np.eye(len(centres), dtype=bool)].min())


def colour_clusters(image, valid=None, *, max_clusters=MAX_CLUSTERS, min_share=MIN_CLUSTER_SHARE):
    """The materials of an albedo image as colour clusters: k-means in log RGB, as many as the colours need.

    Parameters
    ----------
    image : (H, W, 3) ndarray
        Linear albedo (a photo with its shading divided out).
    valid : (H, W) ndarray of bool, optional
        The pixels to cluster (default all).
    max_clusters : int
        Most clusters.
    min_share : float
        Least share of the pixels a kept cluster covers.

    Returns
    -------
    ColourClusters

    Raises
    ------
    ValueError
        For an image that is not (H, W, 3), a ``valid`` of another shape, or one with fewer than 16 pixels.

    Notes
    -----
    k-means (``cv2.kmeans``, k-means++ starts, seeded) runs for k = 2, 3, ...
    on up to 20000 evenly spread valid pixels, in ``log(rgb + floor)``; the
    largest k whose clusters are :data:`SEPARATION` apart, every one holding
    ``min_share`` of the pixels, is kept (k = 1 when none is). A uniform material stays one
    cluster; three distinct colours become three.

    Examples
    --------
    >>> image = np.zeros((20, 30, 3)); image[:, :10] = (0.05, 0.3, 0.28); image[:, 10:] = (0.6, 0.6, 0.58)
    >>> clusters = colour_clusters(image)
    >>> len(clusters.shares), [round(float(s), 2) for s in clusters.shares]
    (2, [0.67, 0.33])
    """
    image = np.asarray(image, np.float64)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3), got shape {image.shape}")
    keep = np.ones(image.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    if keep.shape != image.shape[:2]:
        raise ValueError(f"valid must have the image's shape {image.shape[:2]}, got {keep.shape}")
    pixels = image[keep]
    if len(pixels) < 16:
        raise ValueError(f"at least 16 valid pixels are needed to find colour clusters, got {len(pixels)}")
    pixels = pixels[:: max(1, len(pixels) // _SAMPLES)]
    floor = 0.01 * max(float(luminance(np.maximum(pixels, 0.0)[None]).mean()), 1e-6)
    features = np.log(np.maximum(pixels, 0.0) + floor).astype(np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    labels = np.zeros(len(features), np.int32)
    for k in range(2, max_clusters + 1):
        cv2.setRNGSeed(k)
        _, trial, centres = cv2.kmeans(features, k, None, criteria, 3, cv2.KMEANS_PP_CENTERS)
        trial = trial.ravel()
        shares = np.bincount(trial, minlength=k) / len(trial)
        if shares.min() >= min_share and _separation(features, trial, centres) >= SEPARATION:
            labels = trial
    count = int(labels.max()) + 1
    shares = np.bincount(labels, minlength=count) / len(labels)
    order = np.argsort(-shares, kind="stable")
    centres = np.stack([np.median(pixels[labels == k], axis=0) for k in order])
    return ColourClusters(centres=np.maximum(centres, 0.0), shares=shares[order], floor=floor)


def is_metal(diffuse, specular):
    """Whether materials are metals: their F0 exceeds their diffuse albedo and :data:`METAL_F0` (channel means).

    The one rule of metalness the methods share: a dielectric's F0 is
    0.02-0.08 (0.17 for diamond), below any but the darkest albedo; a metal
    has almost no diffuse and an F0 of 0.5-1. Albedos at a plausible scale
    (the brightest about 0.5-1) are assumed.

    Parameters
    ----------
    diffuse, specular : (..., 3) array_like
        Linear diffuse albedo and F0, in the same units.

    Returns
    -------
    ndarray of bool, shape (...)

    Examples
    --------
    >>> is_metal([[0.01, 0.007, 0.003], [0.05, 0.3, 0.28]], [[1.0, 0.71, 0.29], [0.04, 0.04, 0.04]]).tolist()
    [True, False]
    """
    f0 = np.mean(np.asarray(specular, np.float64), axis=-1)
    return (f0 > np.mean(np.asarray(diffuse, np.float64), axis=-1)) & (f0 >= METAL_F0)
