"""Figures of one answer on the truth grid: relighting under the held-out shots and the maps themselves.

Every figure is over the truth texels the answer covers (``covered``), with
the answer's texels outside them taken from the truth so that nothing
uncovered adds to an error. Renders are texture-space
(:func:`server.material.render` at the truth's texel points) under the
capture's held-out (eye, light) shots (:func:`server.synth.handheld_heldout`),
none of which any photo had. Albedos are relative (exposures and flash power
are unknown), so a least-squares global radiance scale s of the answer's
renders, one for all shots (:func:`server.metrics.radiance_errors`), comes
first, and the map figures follow the albedo scale of
:func:`server.metrics.map_errors`.

- ``relit_rel_rmse``: RMSE of ``s R_e - R_t`` over the mean true radiance,
  mean over the shots (``relative_rmse_scaled``);
- ``relit_lowpass_rel_rmse``: the same after a Gaussian low pass of
  :data:`~server.metrics.LOWPASS_FRACTION`-th of the long side, by
  normalised convolution over the covered texels
  (:math:`G * (m R) / G * m`), pooled over shots as
  :func:`server.metrics.lowpass_relighting_errors` pools them;
- ``lpips``: :func:`tools.bench.perceptual.lpips_renders` of the renders
  (exposed on the truth's mean over the covered texels, sRGB-encoded,
  area-averaged); mean over the shots;
- ``normal_error_deg``: mean angle between the normals;
- ``diffuse_rmse_scaled``, ``specular_rmse_scaled``: albedo RMSEs after the
  albedo scale; ``roughness_mae``;
- ``covered_fraction``: the share of the truth texels covered.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from server import metrics
from server.material import SVBRDF, render
from server.synth import texel_points

from tools.bench.perceptual import lpips_renders

FIGURES = ("lpips", "relit_rel_rmse", "relit_lowpass_rel_rmse", "normal_error_deg", "diffuse_rmse_scaled",
           "specular_rmse_scaled", "roughness_mae")
"""The error figures of :func:`score`, lower is better."""


def _with_truth_outside(estimate, truth, covered):
    """``estimate`` with the truth's maps on the texels it does not cover (anisotropy 0 where a side has none)."""
    anisotropic = estimate.is_anisotropic or truth.is_anisotropic

    def maps_of(svbrdf):
        maps = {name: getattr(svbrdf, name) for name in ("diffuse", "specular", "roughness", "normal")}
        if anisotropic:
            zero = np.zeros(svbrdf.shape, np.float32)
            maps["anisotropy"] = zero if svbrdf.anisotropy is None else svbrdf.anisotropy
            maps["anisotropy_rotation"] = zero if svbrdf.anisotropy is None else svbrdf.anisotropy_rotation
        return maps

    ours, theirs = maps_of(estimate), maps_of(truth)
    return SVBRDF(**{name: np.where(covered if value.ndim == 2 else covered[..., None], value, theirs[name])
                     for name, value in ours.items()}, model=estimate.model)


def _lowpass(images, covered, sigma):
    """Normalised-convolution Gaussian low pass of (L, H, W, 3) images over the covered texels."""
    weight = cv2.GaussianBlur(covered.astype(np.float32), (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    out = np.empty(images.shape, np.float64)
    for k, image in enumerate(images):
        blurred = cv2.GaussianBlur((image * covered[..., None]).astype(np.float32), (0, 0), sigma,
                                   borderType=cv2.BORDER_REFLECT)
        out[k] = blurred / np.maximum(weight, 1e-6)[..., None]
    return out[:, covered]


def score(estimate, covered, capture, *, lpips=True):
    """The figures of an answer on the truth grid (module notes).

    Parameters
    ----------
    estimate : SVBRDF
        GGX maps of the truth's shape (:func:`tools.bench.multiflash.mapping.onto_truth`).
    covered : (H, W) bool ndarray
        The truth texels the answer covers.
    capture : HandheldCapture
        The truth, with its held-out shots.
    lpips : bool
        Compute the LPIPS figure (the slowest).

    Returns
    -------
    dict
        The :data:`FIGURES` (``lpips`` None without it, every figure None when nothing is covered),
        ``covered_fraction``, ``radiance_scale`` and ``albedo_scale``.
    """
    truth = capture.material
    figures = dict.fromkeys(FIGURES)
    figures.update(covered_fraction=float(covered.mean()), radiance_scale=None, albedo_scale=None)
    if not covered.any():
        return figures
    estimate = _with_truth_outside(estimate, truth, covered)
    points = texel_points(truth.shape, capture.texel_size)
    shots = capture.heldout
    rendered = np.stack([render(estimate, points, np.asarray(s.eye, np.float32), s.light) for s in shots])
    true = np.stack([s.image for s in shots])
    relit = metrics.radiance_errors(rendered, true, mask=covered)
    scale = relit["radiance_scale"]
    sigma = max(truth.shape) / metrics.LOWPASS_FRACTION
    low_e, low_t = _lowpass(scale * rendered, covered, sigma), _lowpass(true, covered, sigma)
    energy = float(np.sum(low_t**2))
    maps = metrics.map_errors(estimate, truth, mask=covered)
    figures.update(
        relit_rel_rmse=relit["relative_rmse_scaled"],
        relit_lowpass_rel_rmse=math.sqrt(float(np.sum((low_e - low_t) ** 2)) / energy) if energy > 0 else None,
        normal_error_deg=maps["normal_angle_mean_deg"], diffuse_rmse_scaled=maps["diffuse_rmse_scaled"],
        specular_rmse_scaled=maps["specular_rmse_scaled"], roughness_mae=maps["roughness_mae"],
        radiance_scale=scale, albedo_scale=maps["albedo_scale"])
    if lpips:
        scaled = np.where(covered[None, ..., None], scale * rendered, true)
        figures["lpips"] = lpips_renders(scaled, true, covered)
    return figures
