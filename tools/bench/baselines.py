"""The baselines a real method must beat: the photos themselves as the diffuse albedo, and one homogeneous material.

Every baseline has the signature of a method's ``fit`` (:mod:`server.methods`):
it takes the :class:`server.capture.Capture` that :func:`server.capture.read_capture`
makes of the benchmark's photos and returns a :class:`server.methods.FitResult`
with flat normals, its report as ``info``. The flash is nominal (at the camera,
:func:`server.material.flash_light`), as a method sees it. The photo baselines have constant specular F0
:data:`BASELINE_SPECULAR` and roughness :data:`BASELINE_ROUGHNESS`;
:func:`best_homogeneous` fits its constant F0 and roughness. The flash
intensity is nominal and the photos auto-exposed, so a raw albedo estimate has
an arbitrary scale: it is brought down to a plausible one
(:func:`server.material.plausible_albedo`) rather than clipped.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.optimize import least_squares

from server.capture import AlignmentError, align_pair
from server.material import SVBRDF, Camera, flash_light, plausible_albedo, render
from server.methods import FitResult
from server.material.microfacet import MIN_ROUGHNESS

from tools.bench.inputs import CLIPPED

BASELINE_SPECULAR = 0.04
"""Specular F0 of every baseline."""
BASELINE_ROUGHNESS = 0.5
"""Roughness of the photo baselines."""
HOMOGENEOUS_FIT_SIDE = 64
"""Long side (px) of the copy of the flash photo :func:`best_homogeneous` is fitted on."""
HOMOGENEOUS_STARTS = ((0.04, 0.2), (0.04, 0.5), (0.04, 0.8), (0.5, 0.2), (0.5, 0.5))
"""(grey F0, roughness) starts of :func:`best_homogeneous`'s grey fit."""


def flash_shading(capture):
    """Flash renderings of the baseline's constant specular alone and of a unit diffuse albedo alone.

    The renderer is affine in the diffuse albedo, so a baseline with diffuse D
    renders as ``specular + D * unit_diffuse`` under the flash.

    Returns
    -------
    base : SVBRDF
        The baseline material with a zero diffuse albedo, the camera's size.
    specular, unit_diffuse : (H, W, 3) ndarray
        The flash renderings (linear radiance) of ``base`` and of a unit
        diffuse albedo without the specular.
    """
    camera = capture.camera
    points, eye = camera.surface_points(), camera.position
    base = SVBRDF.constant((camera.height, camera.width), diffuse=0.0, specular=BASELINE_SPECULAR,
                           roughness=BASELINE_ROUGHNESS)
    specular = render(base, points, eye, flash_light(capture.camera))
    unit_diffuse = render(base.replace(diffuse=np.ones_like(base.diffuse)), points, eye, flash_light(capture.camera)) - specular
    return base, specular, unit_diffuse


def photo_as_albedo(capture, *, progress=None):
    """Baseline: the aligned no-flash photo as the diffuse albedo.

    The no-flash photo is aligned to the flash photo (:func:`server.capture.align_pair`;
    where that fails, a same-size photo is used unaligned and ``info`` says so)
    and scaled by the single factor s that best explains the flash photo
    (least squares over its unclipped, covered pixels); ``s * guide`` is
    brought to a plausible albedo scale (:func:`plausible_albedo`), uncovered
    pixels get the mean. This is the "just use the photo" approach.
    """
    flash = capture.photo.linear
    try:
        alignment = align_pair(capture.photo, capture.guide)
        guide, covered = alignment.warped.astype(np.float64), alignment.mask
        report = {"method": alignment.method, "n_inliers": alignment.n_inliers,
                  "residual_px": alignment.residual_px, "correlation": alignment.correlation,
                  "overlap": alignment.overlap}
    except AlignmentError as exc:
        if capture.guide.linear.shape != flash.shape:
            raise
        guide, covered = np.asarray(capture.guide.linear, np.float64), np.ones(flash.shape[:2], bool)
        report = {"method": "none (unaligned photo used)", "error": str(exc)}
    base, specular, unit_diffuse = flash_shading(capture)
    valid = covered & np.all(flash < CLIPPED, axis=-1)
    shading = guide * unit_diffuse
    scale = float(np.sum(shading[valid] * (flash - specular)[valid]) / max(np.sum(shading[valid] ** 2), 1e-30))
    diffuse, factor = plausible_albedo(scale * guide)
    diffuse[~covered] = diffuse[covered].mean(axis=0)
    info = {"guide_scale": scale, "albedo_normalisation": factor, "alignment": report}
    return FitResult(base.replace(diffuse=diffuse, metadata={"method": "photo-as-albedo"}), info=info)


def flash_as_albedo(capture, *, progress=None):
    """Baseline: the flash photo with its shading divided out, as the diffuse albedo.

    ``(flash - S) / U`` at a plausible albedo scale (:func:`plausible_albedo`),
    with S and U the renderings of :func:`flash_shading`: the highlight and
    any shading stay baked in.
    """
    base, specular, unit_diffuse = flash_shading(capture)
    flash = capture.photo.linear
    diffuse = np.where(unit_diffuse > 0, (flash - specular) / np.maximum(unit_diffuse, 1e-12), 0.0)
    diffuse, factor = plausible_albedo(np.maximum(diffuse, 0.0))
    info = {"albedo_normalisation": factor, "clipped_fraction": float(np.mean(np.any(flash >= CLIPPED, axis=-1)))}
    return FitResult(base.replace(diffuse=diffuse, metadata={"method": "flash-as-albedo"}), info=info)


def flash_crop_tile(capture, *, progress=None):
    """Tile baseline: the centred square crop (half the short side) of :func:`flash_as_albedo`."""
    result = flash_as_albedo(capture)
    maps, info = result.svbrdf, result.info
    rows, cols = maps.shape
    side = max(min(rows, cols) // 2, 1)
    top, left = (rows - side) // 2, (cols - side) // 2
    tile = maps.crop(slice(top, top + side), slice(left, left + side))
    return FitResult(tile.replace(metadata={"method": "flash-crop-tile"}), info=info)


def _small_flash(capture, side):
    """The flash photo area-averaged to ``side`` px on its long side, its camera, and its unclipped pixels.

    A small pixel is unclipped when none of the photo's pixels it averages is
    clipped (:data:`~tools.bench.inputs.CLIPPED`).
    """
    flash = np.asarray(capture.photo.linear, np.float32)
    rows, cols = flash.shape[:2]
    camera = capture.camera
    factor = min(1.0, side / max(rows, cols))
    width, height = max(1, round(cols * factor)), max(1, round(rows * factor))
    clipped = np.any(flash >= CLIPPED, axis=-1).astype(np.float32)
    if (width, height) != (cols, rows):
        flash = cv2.resize(flash, (width, height), interpolation=cv2.INTER_AREA)
        clipped = cv2.resize(clipped, (width, height), interpolation=cv2.INTER_AREA)
    small = Camera(width, height, camera.focal_px * width / cols, camera.distance)
    return flash.astype(np.float64), small, clipped == 0


def best_homogeneous(capture, *, progress=None):
    """Baseline: the best single homogeneous GGX material for the flash photo.

    Constant diffuse RGB, constant F0 and roughness, flat normals, fitted by
    least squares (``scipy.optimize.least_squares``, bounded) of its flash
    rendering (:func:`server.material.render`, ``flash_light(capture.camera)``)
    against the flash photo, on a copy :data:`HOMOGENEOUS_FIT_SIDE` px on the
    long side (camera scaled with it) over its unclipped pixels. F0 is first
    grey, from each of :data:`HOMOGENEOUS_STARTS` (the diffuse of a start
    solved linearly), then RGB from the best grey answer; the lower cost
    wins. Diffuse and F0 are then brought to a plausible scale together
    (:func:`server.material.plausible_albedo`). This is the "one material
    everywhere" answer: a method that does not beat it has learnt nothing
    spatial.
    """
    photo, camera, valid = _small_flash(capture, HOMOGENEOUS_FIT_SIDE)
    if not valid.any():
        valid = np.ones(valid.shape, bool)
    points, eye, light = camera.surface_points(), camera.position, flash_light(capture.camera)
    target = photo[valid]
    shape = (camera.height, camera.width)

    def rendering(params):
        diffuse, specular, roughness = params[:3], params[3:-1], params[-1]
        material = SVBRDF.constant(shape, diffuse=diffuse, specular=specular if len(specular) == 3 else specular[0],
                                   roughness=roughness)
        return render(material, points, eye, light).astype(np.float64)[valid]

    def residuals(params):
        return (rendering(params) - target).ravel()

    def solve(start, n_specular):
        lower = np.r_[np.zeros(3 + n_specular), MIN_ROUGHNESS]
        upper = np.r_[np.full(3 + n_specular, np.inf), 1.0]
        fit = least_squares(residuals, np.clip(start, lower + 1e-9, upper - 1e-9), bounds=(lower, upper),
                            x_scale="jac", method="trf", diff_step=1e-3)   # the renderer is float32
        return fit.x, 2.0 * fit.cost, fit.nfev

    grey, evaluations = None, 0
    for f0, roughness in HOMOGENEOUS_STARTS:
        base = np.r_[0.0, 0.0, 0.0, f0, roughness]
        specular = rendering(base).reshape(-1, 3)
        unit = rendering(np.r_[1.0, 1.0, 1.0, 0.0, roughness]).reshape(-1, 3) - rendering(
            np.r_[0.0, 0.0, 0.0, 0.0, roughness]).reshape(-1, 3)
        diffuse = np.maximum(np.sum(unit * (target - specular), axis=0) / np.maximum(np.sum(unit**2, axis=0), 1e-30),
                             0.0)
        x, cost, nfev = solve(np.r_[diffuse, f0, roughness], 1)
        evaluations += nfev
        if grey is None or cost < grey[1]:
            grey = (x, cost)
    rgb_x, rgb_cost, nfev = solve(np.r_[grey[0][:3], np.repeat(grey[0][3], 3), grey[0][4]], 3)
    evaluations += nfev
    use_rgb = rgb_cost < grey[1]
    x = rgb_x if use_rgb else grey[0]
    diffuse, specular, roughness = x[:3], (x[3:6] if use_rgb else np.repeat(x[3], 3)), float(x[-1])
    diffuse, specular, factor = plausible_albedo(diffuse, specular)
    rows, cols = capture.photo.height, capture.photo.width
    maps = SVBRDF.constant((rows, cols), diffuse=diffuse, specular=specular, roughness=roughness)
    level = max(float(np.sqrt(np.mean(target**2))), 1e-12)
    info = {"diffuse": diffuse.tolist(), "specular": specular.tolist(), "roughness": roughness,
            "specular_kind": "rgb" if use_rgb else "grey", "cost_grey": float(grey[1]), "cost_rgb": float(rgb_cost),
            "relative_rms_residual": float(np.sqrt(min(grey[1], rgb_cost) / target.size)) / level,
            "albedo_normalisation": factor, "fit_size": [camera.height, camera.width],
            "fit_pixels": int(valid.sum()), "evaluations": int(evaluations)}
    return FitResult(maps.replace(metadata={"method": "best-homogeneous"}), info=info)
