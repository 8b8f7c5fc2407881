"""Per-map errors of a pixel-aligned SVBRDF estimate against ground truth.

Definitions (over the N pixels selected by ``mask``, all pixels by default;
colour errors pool the three channels):

- ``diffuse_rmse``, ``specular_rmse``: :math:`\\sqrt{\\frac{1}{3N}\\sum (e - t)^2}`
  of the linear albedos.
- ``roughness_mae``: :math:`\\frac{1}{N}\\sum |r_e - r_t|` of perceptual roughness.
- ``normal_angle_mean_deg``, ``normal_angle_p95_deg``: mean and 95th percentile
  (linear interpolation, ``numpy.percentile``) of the angle between the
  normals, :math:`\\operatorname{atan2}(|n_e \\times n_t|, n_e \\cdot n_t)` in
  degrees, after normalising both (the atan2 form is exact for small angles).
- ``albedo_scale``: phone albedos are relative (unknown flash power and
  exposure scale the diffuse and the specular albedo together), so the single
  scalar :math:`s = \\sum e\\,t / \\sum e^2` over both colour maps is the
  least-squares global scale of the estimate; ``diffuse_rmse_scaled`` and
  ``specular_rmse_scaled`` are the RMSEs of :math:`s\\,e`. Both raw and scaled
  figures are always reported.
- ``anisotropy_mae`` (when either map set is anisotropic; a missing anisotropy
  map counts as strength 0): mean absolute strength difference.
- ``anisotropy_direction_mean_deg`` (when both are anisotropic and the truth has
  non-zero strength somewhere): the tangent direction is an axis, so the
  difference of rotations is taken modulo 180 degrees into [0, 90]; its mean is
  weighted by the true strength, since direction is meaningless where the
  material is isotropic.

Examples
--------
>>> from server.material import SVBRDF
>>> truth = SVBRDF.constant((4, 4), diffuse=0.5, specular=0.04, roughness=0.3)
>>> estimate = SVBRDF.constant((4, 4), diffuse=0.25, specular=0.02, roughness=0.4)
>>> errors = map_errors(estimate, truth)
>>> round(errors["diffuse_rmse"], 6), round(errors["roughness_mae"], 6)
(0.25, 0.1)
>>> round(errors["albedo_scale"], 6), round(errors["diffuse_rmse_scaled"], 6)
(2.0, 0.0)
"""

from __future__ import annotations

import cv2
import numpy as np

from server.material import SVBRDF, render
from server.metrics._common import (check_aligned, check_geometries, check_mask, check_points,
                                    least_squares_scale, rmse, select)


def fit_albedo_scale(estimate: SVBRDF, truth: SVBRDF, *, mask=None) -> float:
    """Least-squares global albedo scale of an estimate.

    Parameters
    ----------
    estimate, truth : SVBRDF
        Pixel-aligned maps of one shape (H, W).
    mask : (H, W) bool ndarray, optional
        Pixels to use; all by default.

    Returns
    -------
    scale : float
        The scalar s minimising
        :math:`\\sum (s\\,\\rho_{d,e} - \\rho_{d,t})^2 + \\sum (s\\,F_{0,e} - F_{0,t})^2`
        over the selected pixels and channels of the diffuse and specular maps;
        1.0 when the estimate's albedos are all zero.

    Notes
    -----
    One scale for both colour maps, because an unknown flash power or exposure
    multiplies the diffuse and the specular lobe together.
    """
    check_aligned(estimate, truth)
    mask = check_mask(mask, truth.shape)
    e = np.concatenate([select(estimate.diffuse, mask), select(estimate.specular, mask)], axis=1)
    t = np.concatenate([select(truth.diffuse, mask), select(truth.specular, mask)], axis=1)
    return least_squares_scale(e, t)


def map_errors(estimate: SVBRDF, truth: SVBRDF, *, mask=None) -> dict:
    """Errors of each parameter map of a pixel-aligned estimate.

    Parameters
    ----------
    estimate, truth : SVBRDF
        Maps of one shape (H, W) and of the same BRDF ``model`` (map values
        mean different things under different models; convert first).
    mask : (H, W) bool ndarray, optional
        Pixels to evaluate (True); all by default.

    Returns
    -------
    errors : dict of str to float
        ``diffuse_rmse``, ``specular_rmse`` (linear albedo units, [0, 1]),
        ``roughness_mae`` (perceptual roughness units), ``normal_angle_mean_deg``,
        ``normal_angle_p95_deg`` (degrees), ``albedo_scale`` with
        ``diffuse_rmse_scaled`` and ``specular_rmse_scaled``, and where present
        ``anisotropy_mae`` and ``anisotropy_direction_mean_deg``. Definitions are
        in the module docstring.

    Raises
    ------
    ValueError
        If the shapes or the models differ, or the mask is malformed or empty.
    """
    check_aligned(estimate, truth)
    if estimate.model != truth.model:
        raise ValueError(f"estimate model {estimate.model!r} differs from truth model {truth.model!r}")
    mask = check_mask(mask, truth.shape)
    de, dt = select(estimate.diffuse, mask), select(truth.diffuse, mask)
    se, st = select(estimate.specular, mask), select(truth.specular, mask)
    scale = least_squares_scale(np.concatenate([de, se], axis=1), np.concatenate([dt, st], axis=1))
    angles = _normal_angles_deg(select(estimate.normal, mask), select(truth.normal, mask))
    errors = {
        "diffuse_rmse": rmse(de, dt),
        "specular_rmse": rmse(se, st),
        "roughness_mae": float(np.mean(np.abs(select(estimate.roughness, mask) - select(truth.roughness, mask)))),
        "normal_angle_mean_deg": float(np.mean(angles)),
        "normal_angle_p95_deg": float(np.percentile(angles, 95)),
        "albedo_scale": scale,
        "diffuse_rmse_scaled": rmse(scale * de, dt),
        "specular_rmse_scaled": rmse(scale * se, st),
    }
    if estimate.is_anisotropic or truth.is_anisotropic:
        errors["anisotropy_mae"] = float(np.mean(np.abs(
            select(_strength(estimate), mask) - select(_strength(truth), mask))))
    if estimate.is_anisotropic and truth.is_anisotropic:
        weight = select(truth.anisotropy, mask)[:, 0]
        if weight.sum() > 0:
            diff = _axis_difference_deg(select(estimate.anisotropy_rotation, mask)[:, 0],
                                        select(truth.anisotropy_rotation, mask)[:, 0])
            errors["anisotropy_direction_mean_deg"] = float(np.sum(weight * diff) / weight.sum())
    return errors


def error_maps(estimate: SVBRDF, truth: SVBRDF, *, points=None, geometries=None, albedo_scale=1.0,
               radiance_scale=1.0) -> dict:
    """Per-pixel error images of a pixel-aligned estimate, for reports.

    Parameters
    ----------
    estimate, truth : SVBRDF
        Maps of one shape (H, W).
    points : (H, W, 3) ndarray, optional
        Surface points (``Camera.surface_points()``); with ``geometries`` adds a
        relighting error image.
    geometries : sequence of (eye, PointLight), optional
        Held-out views and lights, e.g. ``server.synth.heldout_geometry(4)``.
    albedo_scale, radiance_scale : float
        Factors applied to the estimate's diffuse and specular albedos, and to
        its renderings, before differencing: pass the fitted ``albedo_scale``
        of :func:`map_errors` and ``radiance_scale`` of
        :func:`relighting_errors` to map the scaled errors. Default 1 (raw).

    Returns
    -------
    maps : dict of str to (H, W) float32 ndarray
        ``diffuse`` and ``specular``: RMS over the channels of the (scaled)
        albedo difference; ``roughness``: absolute difference; ``normal_angle_deg``:
        angle between the normals in degrees; ``anisotropy`` (when either is
        anisotropic): absolute strength difference; ``relighting`` (with
        ``points`` and ``geometries``): RMS over channels and geometries of the
        difference of the renderings, in radiance units.
    """
    check_aligned(estimate, truth)
    for name, value in (("albedo_scale", albedo_scale), ("radiance_scale", radiance_scale)):
        if not (np.isscalar(value) and np.isfinite(value)):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    maps = {
        "diffuse": np.sqrt(np.mean((albedo_scale * estimate.diffuse - truth.diffuse) ** 2, axis=-1)),
        "specular": np.sqrt(np.mean((albedo_scale * estimate.specular - truth.specular) ** 2, axis=-1)),
        "roughness": np.abs(estimate.roughness - truth.roughness),
        "normal_angle_deg": _normal_angles_deg(estimate.normal, truth.normal),
    }
    if estimate.is_anisotropic or truth.is_anisotropic:
        maps["anisotropy"] = np.abs(_strength(estimate) - _strength(truth))
    if (points is None) != (geometries is None):
        raise ValueError("points and geometries must be given together")
    if points is not None:
        points = check_points(points, truth.shape)
        square = np.zeros(truth.shape, np.float64)
        pairs = check_geometries(geometries)
        for eye, light in pairs:
            diff = radiance_scale * render(estimate, points, eye, light) - render(truth, points, eye, light)
            square += np.mean(diff.astype(np.float64) ** 2, axis=-1)
        maps["relighting"] = np.sqrt(square / len(pairs))
    return {name: value.astype(np.float32) for name, value in maps.items()}


def _strength(svbrdf):
    """Anisotropy strength map, zeros for an isotropic material."""
    if svbrdf.anisotropy is None:
        return np.zeros(svbrdf.shape, np.float32)
    return svbrdf.anisotropy


def _normal_angles_deg(estimate, truth):
    """Angle in degrees between two arrays of (..., 3) normals (need not be unit)."""
    estimate = np.asarray(estimate, np.float64)
    truth = np.asarray(truth, np.float64)
    estimate = estimate / np.maximum(np.linalg.norm(estimate, axis=-1, keepdims=True), 1e-12)
    truth = truth / np.maximum(np.linalg.norm(truth, axis=-1, keepdims=True), 1e-12)
    sine = np.linalg.norm(np.cross(estimate, truth), axis=-1)
    cosine = np.sum(estimate * truth, axis=-1)
    return np.degrees(np.arctan2(sine, cosine))


def _axis_difference_deg(estimate, truth):
    """Difference of two axis directions (radians, period pi) in degrees, in [0, 90]."""
    diff = np.mod(np.asarray(estimate, np.float64) - truth, np.pi)
    return np.degrees(np.minimum(diff, np.pi - diff))


def error_image(error, *, vmax=None) -> np.ndarray:
    """Colour-code an error map for a report.

    Parameters
    ----------
    error : (H, W) ndarray
        Non-negative errors (e.g. a value of :func:`error_maps`).
    vmax : float, optional
        Error shown at the top of the colour scale (values above it saturate);
        default the 99th percentile of ``error`` (1 if that is 0).

    Returns
    -------
    image : (H, W, 3) uint8 ndarray
        RGB, OpenCV's "inferno" colour map: black for 0, yellow-white for ``vmax``.
    """
    error = np.asarray(error, np.float64)
    if error.ndim != 2:
        raise ValueError(f"error must be an (H, W) array, got shape {error.shape}")
    if vmax is None:
        vmax = float(np.percentile(error, 99)) or 1.0
    if not vmax > 0:
        raise ValueError(f"vmax must be positive, got {vmax!r}")
    levels = np.round(np.clip(np.nan_to_num(error) / vmax, 0.0, 1.0) * 255).astype(np.uint8)
    return cv2.applyColorMap(levels, cv2.COLORMAP_INFERNO)[..., ::-1].copy()
