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

Examples
--------
>>> import numpy as np
>>> truth = np.full((2, 4, 4, 3), 0.5, np.float32)
>>> errors = radiance_errors(truth + 0.05, truth)
>>> round(errors["rmse"], 6), round(errors["relative_rmse"], 6)
(0.05, 0.1)
"""

from __future__ import annotations

import numpy as np

from server.material import SVBRDF, render
from server.metrics._common import (check_aligned, check_geometries, check_mask, check_points,
                                    least_squares_scale, rmse)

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
