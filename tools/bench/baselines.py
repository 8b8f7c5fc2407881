"""The baselines a real method must beat: the photos themselves as the diffuse albedo.

Every baseline has constant specular F0 :data:`BASELINE_SPECULAR`, roughness
:data:`BASELINE_ROUGHNESS` and flat normals, and takes an
:class:`~tools.bench.inputs.Inputs`; it returns ``(SVBRDF, info)``. The flash
intensity is nominal and the photos auto-exposed, so a raw albedo estimate has
an arbitrary scale: it is brought down to a plausible one
(:func:`server.material.plausible_albedo`) rather than clipped.
"""

from __future__ import annotations

import numpy as np

from server.capture import AlignmentError, align_pair
from server.material import SVBRDF, plausible_albedo, render

from tools.bench.inputs import CLIPPED

BASELINE_SPECULAR = 0.04
"""Specular F0 of every baseline."""
BASELINE_ROUGHNESS = 0.5
"""Roughness of every baseline."""


def flash_shading(inputs):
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
    camera = inputs.camera
    points, eye = camera.surface_points(), camera.position
    base = SVBRDF.constant((camera.height, camera.width), diffuse=0.0, specular=BASELINE_SPECULAR,
                           roughness=BASELINE_ROUGHNESS)
    specular = render(base, points, eye, inputs.flash_light)
    unit_diffuse = render(base.replace(diffuse=np.ones_like(base.diffuse)), points, eye, inputs.flash_light) - specular
    return base, specular, unit_diffuse


def photo_as_albedo(inputs):
    """Baseline: the aligned no-flash photo as the diffuse albedo.

    The no-flash photo is aligned to the flash photo (:func:`server.capture.align_pair`;
    where that fails, a same-size photo is used unaligned and ``info`` says so)
    and scaled by the single factor s that best explains the flash photo
    (least squares over its unclipped, covered pixels); ``s * guide`` is
    brought to a plausible albedo scale (:func:`plausible_albedo`), uncovered
    pixels get the mean. This is the "just use the photo" approach.
    """
    flash = inputs.flash.linear
    try:
        alignment = align_pair(inputs.flash, inputs.noflash)
        guide, covered = alignment.warped.astype(np.float64), alignment.mask
        report = {"method": alignment.method, "n_inliers": alignment.n_inliers,
                  "residual_px": alignment.residual_px, "correlation": alignment.correlation,
                  "overlap": alignment.overlap}
    except AlignmentError as exc:
        if inputs.noflash.linear.shape != flash.shape:
            raise
        guide, covered = np.asarray(inputs.noflash.linear, np.float64), np.ones(flash.shape[:2], bool)
        report = {"method": "none (unaligned photo used)", "error": str(exc)}
    base, specular, unit_diffuse = flash_shading(inputs)
    valid = covered & np.all(flash < CLIPPED, axis=-1)
    shading = guide * unit_diffuse
    scale = float(np.sum(shading[valid] * (flash - specular)[valid]) / max(np.sum(shading[valid] ** 2), 1e-30))
    diffuse, factor = plausible_albedo(scale * guide)
    diffuse[~covered] = diffuse[covered].mean(axis=0)
    info = {"guide_scale": scale, "albedo_normalisation": factor, "alignment": report}
    return base.replace(diffuse=diffuse, metadata={"method": "photo-as-albedo"}), info


def flash_as_albedo(inputs):
    """Baseline: the flash photo with its shading divided out, as the diffuse albedo.

    ``(flash - S) / U`` at a plausible albedo scale (:func:`plausible_albedo`),
    with S and U the renderings of :func:`flash_shading`: the highlight and
    any shading stay baked in.
    """
    base, specular, unit_diffuse = flash_shading(inputs)
    flash = inputs.flash.linear
    diffuse = np.where(unit_diffuse > 0, (flash - specular) / np.maximum(unit_diffuse, 1e-12), 0.0)
    diffuse, factor = plausible_albedo(np.maximum(diffuse, 0.0))
    info = {"albedo_normalisation": factor, "clipped_fraction": float(np.mean(np.any(flash >= CLIPPED, axis=-1)))}
    return base.replace(diffuse=diffuse, metadata={"method": "flash-as-albedo"}), info


def flash_crop_tile(inputs):
    """Tile baseline: the centred square crop (half the short side) of :func:`flash_as_albedo`."""
    maps, info = flash_as_albedo(inputs)
    rows, cols = maps.shape
    side = max(min(rows, cols) // 2, 1)
    top, left = (rows - side) // 2, (cols - side) // 2
    tile = maps.crop(slice(top, top + side), slice(left, left + side))
    return tile.replace(metadata={"method": "flash-crop-tile"}), info
