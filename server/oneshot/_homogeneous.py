"""The homogeneous fit: one constant material and the flash's mirror point, fitted to a small copy of the photo.

A hand-held phone is never exactly head-on, and the flash sits beside the
lens, so the highlight (the mirror point of the co-located flash and eye) is
seldom at the photo's centre. :func:`homogeneous_fit` fits one *homogeneous*
material under the flash to a 32-pixel copy of the photo (constant diffuse
RGB, grey or RGB specular, roughness, and the world offset ``(ox, oy)`` of
the mirror point, within 40% of the half-width and half-height; residuals of
the tone-mapped radiance of :mod:`server.oneshot._data`, robust loss, clipped
pixels only penalised where the model is darker). Where the fitted highlight
is weaker than a quarter of the diffuse level it cannot locate the mirror
point, and the camera's foot is used.

The fit is then lit from ``eye = light = (ox, oy, d)`` (:func:`flash_lighting`):
the head-on model moved over the highlight, with the flash's intensity chosen
so that the brightest albedo is :data:`ALBEDO_TARGET`. It starts the tile
fit, and its renderings (:func:`_shading`) correct the photo's shading for
the texture-scale measure, the specular-colour decision and the
stationarity check.
"""

from __future__ import annotations

import numpy as np

from server.capture import CLIP_LEVEL, clipped_mask
from server.material import SVBRDF, PointLight, render
from server.material.microfacet import roughness_from_logit, roughness_logit
from server.oneshot._data import tone
from server.oneshot._working import working_photo

INITIAL_FIT_SIDE = 32
"""Long side (px) of the copy of the photo the homogeneous fit and the highlight colour are measured on."""
PULL = 0.05
"""Weak pull of the homogeneous fit's log specular toward log 0.04 and roughness toward 0.4 (per residual)."""
MIN_LOBE_RATIO = 0.25
"""A fitted highlight weaker than this times the diffuse level does not locate the mirror point: use the centre."""
OFFSET_BOUND = 0.4
"""The fitted mirror point stays within this fraction of the half-width and half-height of the photo."""
ALBEDO_TARGET = 0.5
"""The light intensity is chosen so that the brightest albedo of the homogeneous fit is this."""


def homogeneous_fit(photo, camera, *, model, fit_offset=True, specular="grey"):
    """Fit one constant material and the mirror-point offset under the flash to a small copy of the photo.

    Parameters
    ----------
    photo : (H, W, 3) ndarray
        Linear flash photo.
    camera : Camera
        Its camera.
    model : str
        BRDF model name.
    fit_offset : bool
        Fit the world offset of the mirror point (else it stays at the camera's foot).
    specular : {"grey", "rgb"}
        One specular albedo for all channels, or one per channel (a coloured metal).

    Returns
    -------
    material : SVBRDF
        1 x 1 maps at unit light intensity.
    offset : (float, float)
        World (x, y) of the mirror point.
    cost : float
        The fit's robust cost (comparable between ``specular`` settings: same
        residuals, same prior on the mean log specular).
    """
    from scipy.optimize import least_squares

    small, cam, _ = working_photo(photo, camera, INITIAL_FIT_SIDE)
    points = cam.surface_points()
    target = tone(small.astype(np.float64))
    clipped = clipped_mask(small, CLIP_LEVEL)
    half = np.array([(cam.width - 1) / 2.0, (cam.height - 1) / 2.0]) / cam.focal_px
    bound = OFFSET_BOUND * half if fit_offset else np.full(2, 1e-9)
    shape = small.shape[:2]
    n_spec = 3 if specular == "rgb" else 1

    def material(p):
        spec = np.exp(p[3:3 + n_spec])
        return SVBRDF.constant(shape, diffuse=np.exp(p[:3]), specular=spec if n_spec == 3 else float(spec[0]),
                               roughness=float(roughness_from_logit(p[3 + n_spec])), model=model)

    def radiance(p):
        eye = np.array([p[-2], p[-1], cam.distance])
        return render(material(p), points, eye, PointLight(tuple(eye)), dtype=np.float64)

    def residual(p):
        r = tone(radiance(p)) - target
        r = np.where(clipped, np.minimum(r, 0.0), r).ravel()
        pulled = np.array([p[3:3 + n_spec].mean(), p[3 + n_spec]])
        return np.concatenate([r, PULL * np.sqrt(r.size) * (pulled - p_prior)])

    level = np.median(small.reshape(-1, 3), axis=0) * np.pi
    p_prior = np.array([np.log(0.04), roughness_logit(0.4)])
    best = None
    for roughness in (0.15, 0.45):
        p0 = np.concatenate([np.log(np.clip(level, 2e-3, 1e3)), np.full(n_spec, np.log(0.04)),
                             [roughness_logit(roughness)], [0.0, 0.0]])
        lower = np.concatenate([np.full(3 + n_spec, np.log(1e-3)), [roughness_logit(0.06)], -bound])
        upper = np.concatenate([np.full(3 + n_spec, np.log(1e3)), [roughness_logit(0.7)], bound])
        fit = least_squares(residual, p0, bounds=(lower, upper), loss="soft_l1", f_scale=0.05,
                            diff_step=1e-4, max_nfev=30 + 10 * n_spec, tr_solver="lsmr",
                            x_scale=np.r_[np.ones(4 + n_spec), 0.05, 0.05])
        if best is None or fit.cost < best.cost:
            best = fit
    p = best.x
    fitted = material(p).crop(slice(0, 1), slice(0, 1))
    if fit_offset:
        eye = np.array([p[-2], p[-1], cam.distance])
        here = np.array([[[p[-2], p[-1], 0.0]]])
        lobe = render(fitted.replace(diffuse=np.zeros_like(fitted.diffuse)), here, eye, PointLight(tuple(eye)))
        diffuse = render(fitted.replace(specular=np.zeros_like(fitted.specular)), here, eye, PointLight(tuple(eye)))
        if float(lobe.mean()) < MIN_LOBE_RATIO * float(diffuse.mean()):
            return homogeneous_fit(photo, camera, model=model, fit_offset=False, specular=specular)
    return fitted, (float(p[-2]), float(p[-1])), float(best.cost)


def flash_lighting(material, offset, distance):
    """The homogeneous fit lit over its mirror point, the flash bright enough for an albedo of :data:`ALBEDO_TARGET`.

    Parameters
    ----------
    material : SVBRDF
        The 1 x 1 homogeneous fit at unit light intensity.
    offset : (float, float)
        World (x, y) of the mirror point.
    distance : float
        The camera's height over the sample plane.

    Returns
    -------
    material : SVBRDF
        ``material`` scaled so that its brightest albedo is :data:`ALBEDO_TARGET`.
    eye : (3,) float32 ndarray
        The viewer over the mirror point.
    light : PointLight
        The flash at ``eye``, with the intensity that keeps the renderings of the photo.
    """
    top = max(float(material.diffuse.max()), float(material.specular.max()), 1e-6)
    factor = ALBEDO_TARGET / top
    material = material.replace(diffuse=material.diffuse * factor, specular=material.specular * factor)
    eye = np.array([offset[0], offset[1], distance], np.float32)
    light = PointLight(tuple(float(v) for v in eye), 1.0 / factor)
    return material, eye, light


def _spread(material, shape):
    """The 1 x 1 ``material`` repeated to (rows, cols) ``shape``."""
    return material.replace(**{k: np.broadcast_to(v, tuple(shape) + v.shape[2:]).copy()
                               for k, v in material.maps().items()})


def _shading(material, camera, offset, shape):
    """(lobe, diffuse): the homogeneous fit's specular and diffuse renderings at ``camera``'s pixels, float64."""
    eye = np.array([offset[0], offset[1], camera.distance])
    full = _spread(material, shape)
    light = PointLight(tuple(eye))
    points = camera.surface_points()
    lobe = render(full.replace(diffuse=np.zeros_like(full.diffuse)), points, eye, light, dtype=np.float64)
    diffuse = render(full.replace(specular=np.zeros_like(full.specular)), points, eye, light, dtype=np.float64)
    return lobe, diffuse
