"""Where the flash was: its offset from the lens, fitted to the pair's highlight and fall-off.

A phone's flash sits beside the lens (on the towel pair of the test data, a
fifth of the camera's height above it), and the highlight and the ``1/r**2``
fall-off are centred on the flash's foot, not the image centre. With the
camera head-on at ``(0, 0, d)`` (:mod:`server.material.geometry`), the flash
is the point light at ``(o_x, o_y, d)``. Its offset is fitted on small copies
of the photos, 64 px on the long side, to the model

.. math::

    I_k(x) \\approx \\frac{\\cos_i}{r^2}\\Big(s_k\\, \\frac{g_k(x)}{\\pi} + F_0\\, K(x)\\Big)

with the guide g standing in for the albedo (up to the per-channel scale
s_k; it divides out the texture) and one homogeneous GGX lobe (F0, roughness)
for the highlight; residuals relative to ``0.01 + 0.1 I``, a robust
(soft-L1) loss, clipped pixels only penalised when the model is darker. A
Gaussian prior (:data:`OFFSET_SIGMA`) keeps the offset near the lens where
the photo says little (a rough material under a distant flash). The offset
is bounded by :data:`OFFSET_BOUND` camera heights.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from server.capture import CLIP_LEVEL, clipped_mask
from server.material import SVBRDF, PointLight, render
from server.material.microfacet import roughness_from_logit, roughness_logit

__all__ = ["FlashFit", "fit_flash", "OFFSET_BOUND", "OFFSET_SIGMA"]

OFFSET_BOUND = 0.6
"""Largest flash offset from the lens on either axis (camera heights)."""
OFFSET_SIGMA = 0.3
"""Prior standard deviation of the flash offset (camera heights)."""
FIT_SIDE = 64
"""Long side of the copies the offset is fitted on (px)."""


@dataclasses.dataclass(frozen=True)
class FlashFit:
    """The fitted flash.

    Attributes
    ----------
    light : PointLight
        The flash at its fitted place, intensity 1.
    offset : (float, float)
        World (x, y) offset from the lens (camera heights; x along columns, y up the image).
    specular, roughness : float
        The homogeneous lobe fitted with it.
    cost_ratio : float
        Cost of the fit over that of the flash at the lens (< 1: the offset explains more).
    """

    light: PointLight
    offset: tuple
    specular: float
    roughness: float
    cost_ratio: float

    def as_dict(self):
        return {"light_position": list(self.light.position), "offset": [float(v) for v in self.offset],
                "specular": self.specular, "roughness": self.roughness, "cost_ratio": self.cost_ratio}


def fit_flash(flash, guide, camera, usable, *, clip_level=CLIP_LEVEL, fit_offset=True):
    """Fit the flash offset of a flash / guide pair (module docstring).

    Parameters
    ----------
    flash, guide : (H, W, 3) ndarray
        Linear photos of the camera's size, the guide aligned to the flash.
    camera : Camera
        The flash photo's camera.
    usable : (H, W) bool ndarray
        Pixels covered by both photos.
    clip_level : float
        Flash values at or above this count as clipped (:func:`server.capture.clipped_mask`).
    fit_offset : bool
        False keeps the flash at the lens (only the lobe is fitted).

    Returns
    -------
    FlashFit
    """
    from scipy.optimize import least_squares

    factor = min(1.0, FIT_SIDE / max(camera.width, camera.height))
    cam = camera.scaled(factor)
    size = (cam.width, cam.height)
    small = lambda a: cv2.resize(np.asarray(a, np.float32), size, interpolation=cv2.INTER_AREA).astype(np.float64)
    image, albedo = small(flash), np.maximum(small(guide), 0.0)
    valid = small(usable.astype(np.float32)) > 0.999
    clipped = clipped_mask(image, clip_level)
    scale = 1.0 / (0.01 + 0.1 * image)
    points = cam.surface_points()
    eye = cam.position.astype(np.float64)
    weight = valid[..., None].astype(np.float64)
    n = float(valid.sum()) * 3.0

    def radiance(p):
        material = SVBRDF(diffuse=albedo * np.exp(p[0:3]), specular=np.full(albedo.shape, np.exp(p[3])),
                          roughness=np.full(albedo.shape[:2], roughness_from_logit(p[4])))
        return render(material, points, eye, PointLight((p[5], p[6], cam.distance)), dtype=np.float64)

    def residual(p):
        r = (radiance(p) - image) * scale
        r = np.where(clipped, np.minimum(r, 0.0), r) * weight
        return np.concatenate([r.ravel(), np.sqrt(n) * 0.05 * p[5:7] / OFFSET_SIGMA])

    level = np.pi * np.median(image[valid] / np.maximum(albedo[valid], 1e-6), axis=0) if valid.any() else np.ones(3)
    bound = OFFSET_BOUND if fit_offset else 1e-9
    lower = np.array([-12.0] * 3 + [np.log(1e-3), roughness_logit(0.05), -bound, -bound])
    upper = np.array([12.0] * 3 + [0.0, roughness_logit(0.9), bound, bound])

    def solve(p0, lo, hi):
        return least_squares(residual, np.clip(p0, lo + 1e-9, hi - 1e-9), bounds=(lo, hi), loss="soft_l1",
                             f_scale=2.0, diff_step=1e-4, max_nfev=40, x_scale=np.array([1, 1, 1, 1, 1, .05, .05]))

    starts = [np.concatenate([np.log(np.clip(level, 1e-4, 1e4)), [np.log(0.04), roughness_logit(r), 0.0, 0.0]])
              for r in (0.15, 0.45)]
    at_lens = min((solve(p0, np.r_[lower[:5], -1e-9, -1e-9], np.r_[upper[:5], 1e-9, 1e-9]) for p0 in starts),
                  key=lambda f: f.cost)
    best = at_lens
    if fit_offset:
        moved = min((solve(p0, lower, upper) for p0 in [at_lens.x] + starts), key=lambda f: f.cost)
        if moved.cost < at_lens.cost:
            best = moved
    p = best.x
    light = PointLight((float(p[5]), float(p[6]), float(camera.distance)))
    return FlashFit(light=light, offset=(float(p[5]), float(p[6])), specular=float(np.exp(p[3])),
                    roughness=float(roughness_from_logit(p[4])),
                    cost_ratio=float(best.cost / max(at_lens.cost, 1e-300)))
