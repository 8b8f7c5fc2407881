"""Relighting errors: renderings of estimate and truth under held-out geometries.

Both SVBRDFs are rendered with :func:`server.material.render` (each under its
own ``model``) at the same surface points, for each held-out (eye, light)
pair: the project's standard shots are :func:`server.synth.heldout_geometry`
(also stored in every ``SynthCapture.heldout``), none of which is the flash
geometry of the input photo. Renderings are in texture space, so they are
pixel-aligned whatever the eye (see :mod:`server.material.geometry`).

Definitions, per geometry l (pixels selected by ``mask``, channels pooled):

- ``rmse``: :math:`\\sqrt{\\operatorname{mean}(R_e - R_t)^2}` in radiance units;
- ``relative_rmse``: ``rmse`` divided by the mean true radiance
  :math:`\\bar R_t` of that geometry (NaN if the truth is black there);
- ``radiance_scale``: one least-squares scale s of all estimate renderings,
  :math:`s = \\sum R_e R_t / \\sum R_e^2` over every geometry (an unknown
  flash power scales a relative estimate's renderings by one factor); the
  ``*_scaled`` figures are those of :math:`s\\,R_e`.

The top-level figures are the means over geometries of the per-geometry ones;
the per-geometry figures are listed under ``per_light``.

:func:`lowpass_relighting_errors` compares renderings that need not be
aligned: a tile result (one-shot) is repeated over the truth's extent, and
both renderings are low-passed with a Gaussian of standard deviation
:math:`\\sigma` pixels (reflected at the borders) before the comparison,

.. math::

    \\mathrm{lowpass\\_rel\\_rmse} = \\sqrt{\\frac{\\sum (s\\,G_\\sigma * R_e - G_\\sigma * R_t)^2}
                                             {\\sum (G_\\sigma * R_t)^2}}

summed over every geometry, pixel and channel, with s = 1 (raw) or the
least-squares scale of the low-passed renderings (``*_scaled``). A tile's
phase (where its pattern starts) is arbitrary, so a pixel-wise comparison
means nothing for a tile; the low pass keeps what a material relights as at
a distance: the highlight's overall shape and fall-off and each region's mean
colour.

Examples
--------
>>> import numpy as np
>>> truth = np.full((2, 4, 4, 3), 0.5, np.float32)
>>> errors = radiance_errors(truth + 0.05, truth)
>>> round(errors["rmse"], 6), round(errors["relative_rmse"], 6)
(0.05, 0.1)
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from server.material import SVBRDF, render
from server.metrics._common import (check_aligned, check_geometries, check_mask, check_points, check_sigma,
                                    check_svbrdf, least_squares_scale, rmse)
from server.metrics._stats import tile_over

LOWPASS_FRACTION = 16
"""Default low-pass width of :func:`lowpass_relighting_errors`: sigma = long side / this."""

def radiance_errors(estimate, truth, *, mask=None) -> dict:
    """Errors between estimated and true radiance images.

    Parameters
    ----------
    estimate, truth : (H, W, C) or (L, H, W, C) ndarray
        Linear radiance images, one per geometry; equal shapes.
    mask : (H, W) bool ndarray, optional
        Pixels to evaluate; all by default.

    Returns
    -------
    errors : dict
        ``rmse``, ``relative_rmse``, ``rmse_scaled``, ``relative_rmse_scaled``
        (means over geometries), ``radiance_scale``, and ``per_light``: a list
        with, per geometry, ``rmse``, ``relative_rmse``, ``rmse_scaled``,
        ``relative_rmse_scaled`` and ``mean_radiance`` (of the truth).
        Definitions are in the module docstring.
    """
    estimate = np.asarray(estimate, np.float64)
    truth = np.asarray(truth, np.float64)
    if estimate.shape != truth.shape:
        raise ValueError(f"estimate images are {estimate.shape}, truth images are {truth.shape}")
    if truth.ndim not in (3, 4):
        raise ValueError(f"images must be (H, W, C) or (L, H, W, C), got shape {truth.shape}")
    if truth.ndim == 3:
        estimate, truth = estimate[None], truth[None]
    mask = check_mask(mask, truth.shape[1:3])
    if mask is not None:
        estimate, truth = estimate[:, mask], truth[:, mask]
    scale = least_squares_scale(estimate, truth)
    per_light = []
    for e, t in zip(estimate, truth):
        level = float(np.mean(t))
        raw, scaled = rmse(e, t), rmse(scale * e, t)
        per_light.append({
            "rmse": raw,
            "relative_rmse": raw / level if level > 0 else float("nan"),
            "rmse_scaled": scaled,
            "relative_rmse_scaled": scaled / level if level > 0 else float("nan"),
            "mean_radiance": level,
        })
    summary = {key: float(np.mean([row[key] for row in per_light]))
               for key in ("rmse", "relative_rmse", "rmse_scaled", "relative_rmse_scaled")}
    return {**summary, "radiance_scale": scale, "per_light": per_light}


def relighting_errors(estimate: SVBRDF, truth: SVBRDF, points, geometries, *, mask=None) -> dict:
    """Relighting errors of a pixel-aligned estimate under held-out geometries.

    Parameters
    ----------
    estimate, truth : SVBRDF
        Maps of one shape (H, W); each is rendered with its own model.
    points : (H, W, 3) ndarray
        World positions of the texels, ``camera.surface_points()``.
    geometries : sequence of (eye, PointLight)
        Eye positions (3,) and lights, e.g. ``server.synth.heldout_geometry(4)``.
    mask : (H, W) bool ndarray, optional
        Pixels to evaluate; all by default.

    Returns
    -------
    errors : dict
        As :func:`radiance_errors`, on the renderings.
    """
    check_aligned(estimate, truth)
    points = check_points(points, truth.shape)
    pairs = check_geometries(geometries)
    mask = check_mask(mask, truth.shape)
    rendered_estimate = np.stack([render(estimate, points, eye, light) for eye, light in pairs])
    rendered_truth = np.stack([render(truth, points, eye, light) for eye, light in pairs])
    return radiance_errors(rendered_estimate, rendered_truth, mask=mask)


def lowpass_relighting_errors(estimate: SVBRDF, truth: SVBRDF, points, geometries, *, sigma_px=None,
                              mask=None) -> dict:
    """Relative errors of low-passed renderings under held-out geometries, for tiles and aligned maps.

    A tile's phase (where its pattern starts) is arbitrary, so a pixel-wise
    comparison such as :func:`relighting_errors` is meaningless for tile
    methods. Low-passing both renderings keeps the highlight's overall shape
    and fall-off and each region's mean colour, which is what a material
    relights as at a distance, and drops the texture's phase.

    Parameters
    ----------
    estimate : SVBRDF
        Maps of the truth's shape (H, W), or a stationary, tileable tile of
        any size at the truth's texel size, shifted to its best phase and
        repeated over the truth's extent (:func:`~server.metrics.tile_over`).
        Rendered with its own model.
    truth : SVBRDF
        Ground-truth maps (H, W).
    points : (H, W, 3) ndarray
        World positions of the truth's texels, ``camera.surface_points()``.
    geometries : sequence of (eye, PointLight)
        Eye positions (3,) and lights, e.g. ``server.synth.heldout_geometry(4)``.
    sigma_px : float, optional
        Standard deviation of the Gaussian low pass, in texels (> 0); default
        ``max(H, W) / 16`` (:data:`LOWPASS_FRACTION`).
    mask : (H, W) bool ndarray, optional
        Pixels to evaluate after the low pass (the low pass itself uses every
        pixel); all by default.

    Returns
    -------
    errors : dict
        ``lowpass_rel_rmse`` and ``lowpass_rel_rmse_scaled`` (dimensionless,
        0 is perfect, 1 is as far off as a black estimate), ``radiance_scale``
        (the least-squares s, one for all geometries: albedos are relative),
        ``sigma_px``, ``tiled`` (whether ``estimate`` was repeated),
        ``tile_shift`` (the circular shift applied to it, rows and cols), and
        ``per_light``: per geometry, the two relative errors (with the same
        s) and ``mean_radiance``, the mean low-passed true radiance. A figure
        is NaN where the low-passed truth is black.

    Raises
    ------
    TypeError
        If ``estimate`` or ``truth`` is not an SVBRDF.
    ValueError
        For bad ``points``, ``geometries``, ``sigma_px`` or ``mask``.

    Notes
    -----
    With :math:`E_l = G_\\sigma * R_e` and :math:`T_l = G_\\sigma * R_t` the
    low-passed renderings under geometry l,

    .. math::

        s = \\frac{\\sum_l \\sum E_l T_l}{\\sum_l \\sum E_l^2}, \\qquad
        \\mathrm{lowpass\\_rel\\_rmse\\_scaled} =
        \\sqrt{\\frac{\\sum_l \\sum (s E_l - T_l)^2}{\\sum_l \\sum T_l^2}},

    sums over the masked pixels and the channels; ``lowpass_rel_rmse`` is the
    same with s = 1. The Gaussian is :func:`cv2.GaussianBlur` with reflected
    borders (``BORDER_REFLECT``, edge texels repeated) and a kernel of
    :math:`\\pm 4 \\sigma`.

    The low pass keeps a fraction :math:`\\exp(-2 \\pi^2 \\sigma^2 / P^2)` of
    a pattern of period P texels: 0.7% at :math:`P = 2 \\sigma`, but 29% at
    :math:`P = 4 \\sigma`, which with the default sigma is a tile a quarter of
    the long side. That is why a tile is first shifted to its best phase: a
    crop of the true maps two periods wide, repeated at another phase, scored
    0.27-0.67 on the benchmark's mosaics unaligned (more than one homogeneous
    material) and close to 0 aligned.

    Examples
    --------
    A uniform diffuse tile at half the true albedo gives half the radiance; the scale removes it.

    >>> from server.material import Camera, PointLight
    >>> camera = Camera.from_fov(32, 32, 60.0)
    >>> truth = SVBRDF.constant((32, 32), diffuse=0.6, specular=0.0)
    >>> tile = SVBRDF.constant((8, 8), diffuse=0.3, specular=0.0)
    >>> errors = lowpass_relighting_errors(tile, truth, camera.surface_points(),
    ...                                    [(camera.position, PointLight((0.3, 0.0, 1.0)))])
    >>> round(errors["lowpass_rel_rmse"], 4), round(errors["radiance_scale"], 4), errors["sigma_px"]
    (0.5, 2.0, 2.0)
    >>> errors["lowpass_rel_rmse_scaled"] < 1e-6
    True
    """
    check_svbrdf("estimate", estimate)
    check_svbrdf("truth", truth)
    points = check_points(points, truth.shape)
    pairs = check_geometries(geometries)
    mask = check_mask(mask, truth.shape)
    sigma = check_sigma(sigma_px, truth.shape, fraction=LOWPASS_FRACTION)
    tiled = estimate.shape != truth.shape
    shift = (0, 0)
    if tiled:
        estimate, shift = tile_over(estimate, truth)

    def lowpass(svbrdf, eye, light):
        image = np.asarray(render(svbrdf, points, eye, light), np.float32)
        blurred = cv2.GaussianBlur(image, (0, 0), sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
        blurred = blurred.reshape(image.shape)                  # cv2 drops a single channel's axis
        return np.asarray(blurred if mask is None else blurred[mask], np.float64)

    low_estimate = np.stack([lowpass(estimate, eye, light) for eye, light in pairs])
    low_truth = np.stack([lowpass(truth, eye, light) for eye, light in pairs])
    scale = least_squares_scale(low_estimate, low_truth)

    def relative(e, t, s):
        energy = float(np.sum(t * t))
        return math.sqrt(float(np.sum((s * e - t) ** 2)) / energy) if energy > 0 else float("nan")

    per_light = [{"lowpass_rel_rmse": relative(e, t, 1.0), "lowpass_rel_rmse_scaled": relative(e, t, scale),
                  "mean_radiance": float(np.mean(t))} for e, t in zip(low_estimate, low_truth)]
    return {"lowpass_rel_rmse": relative(low_estimate, low_truth, 1.0),
            "lowpass_rel_rmse_scaled": relative(low_estimate, low_truth, scale),
            "radiance_scale": scale, "sigma_px": sigma, "tiled": tiled, "tile_shift": list(shift),
            "per_light": per_light}
