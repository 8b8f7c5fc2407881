"""Quality figures and error maps of one benchmark result.

Pixel methods on synthetic inputs: :func:`server.metrics.map_errors`,
:func:`server.metrics.relighting_errors` and :func:`server.metrics.statistics_errors`
under the capture's held-out shots (``SynthCapture.heldout``,
:func:`server.synth.heldout_geometry`), and ``input_rerender``: the
:func:`server.metrics.radiance_errors` of the result rendered under the input
flash against the flash photo, over the pixels no channel of which is clipped
(:data:`~tools.bench.inputs.CLIPPED`). Tile methods:
:func:`server.metrics.statistics_errors`, and ``input_rerender`` as
:func:`server.metrics.image_statistics_errors` of the tile repeated over the
photo and rendered under the flash, against the photo. Both kinds, on
synthetic inputs: ``lowpass_relighting``,
:func:`server.metrics.lowpass_relighting_errors` under the same held-out
shots (a tile shifted to its best phase and repeated over the truth's
extent, :func:`server.metrics.tile_over`; both renderings low-passed with the
default sigma, long side / 16, so pixel and tile methods get one comparable
figure), and ``lpips``, :func:`tools.bench.perceptual.relit_lpips` of the
renders under the same shots, the tile placed the same way and the renders
at the low-pass figure's radiance scale s (``lpips`` None, with the reason
under ``error``, where the LPIPS graph is not exported). Real inputs have
no ground truth, so only ``input_rerender`` is reported. Photos are auto-exposed
and flash power is unknown, so albedos are relative; the ``*_scaled`` figures
(after the least-squares global scale) are the ones to compare, the raw ones
are kept beside them.

The input flash of ``input_rerender``: real inputs have no known flash
position, so where the method's ``info`` carries a fitted flash
(``info["flash"]["light_position"]``, world units = camera heights, and
optionally ``info["flash"]["eye_position"]``; :mod:`server.material.geometry`)
the result is rendered under that light (seen from that eye), else under the
nominal ``inputs.flash_light`` from the camera; ``input_rerender["flash"]``
says which (``"fitted"`` or ``"nominal"``), on synthetic inputs too.

Error maps (pixel methods), after the fitted albedo and radiance scales:
``diffuse``, ``specular``, ``roughness``, ``normal_angle_deg``, ``anisotropy``,
``relighting`` (held-out shots) and ``input_rerender`` (the flash photo; also
for real inputs).
"""

from __future__ import annotations

import numpy as np

from server import metrics
from server.material import PointLight, render, resample_tile, to_ggx

from tools.bench.inputs import CLIPPED
from tools.bench.perceptual import relit_lpips

ERROR_MAP_VMAX = {"diffuse": 0.25, "specular": 0.25, "roughness": 0.5, "normal_angle_deg": 30.0,
                  "anisotropy": 0.5}
"""Top of the colour scale of each error map; relighting and re-rendering maps
use the mean true (or photo) radiance, i.e. 100% relative error."""


def comparable(svbrdf, info, kind):
    """A method's result made comparable with the truth: GGX maps, a tile at the photo's texel size.

    Maps of another model are converted to GGX (:func:`server.material.to_ggx`,
    its report without the table in ``info["conversion"]``); a tile whose
    method reports ``info["working_scale"]`` (its texels per photo pixel) is
    resampled to the photo's texel size (:func:`server.material.resample_tile`),
    so that texture statistics compare like with like. List-valued
    ``*_curve`` entries of ``info`` are dropped, the loss curve kept every
    10th value as ``loss_curve_every_10``.

    Returns
    -------
    svbrdf : SVBRDF
    info : dict
    """
    info = dict(info)
    scale = info.get("working_scale", 1.0)
    if kind == "tile" and scale != 1.0:
        svbrdf = resample_tile(svbrdf, tuple(round(n / scale) for n in svbrdf.shape))
    if svbrdf.model != "ggx":
        svbrdf, report = to_ggx(svbrdf)
        info["conversion"] = {k: v for k, v in report.items() if k != "table"}
    curves = {k for k, v in info.items() if k.endswith("_curve") and isinstance(v, list)}
    if "loss_curve" in curves:
        info["loss_curve_every_10"] = info["loss_curve"][::10]
    return svbrdf, {k: v for k, v in info.items() if k not in curves}


def input_flash(inputs, info=None):
    """The light and eye ``input_rerender`` uses: the method's fitted flash if its ``info`` has one (module docstring).

    Parameters
    ----------
    inputs : Inputs
    info : dict, optional
        The method's own ``info``.

    Returns
    -------
    light : PointLight
        The fitted light (at the nominal intensity) or ``inputs.flash_light``.
    eye : (3,) ndarray
        The fitted eye position, else the camera's.
    which : {"fitted", "nominal"}

    Raises
    ------
    ValueError
        If ``info["flash"]`` has a light or eye position that is not 3 finite numbers.
    """
    fitted = info.get("flash") if isinstance(info, dict) else None
    position = fitted.get("light_position") if isinstance(fitted, dict) else None
    if position is None:
        return inputs.flash_light, inputs.camera.position, "nominal"
    light = PointLight(position, inputs.flash_light.intensity)
    eye = fitted.get("eye_position")
    if eye is None:
        return light, inputs.camera.position, "fitted"
    eye = np.asarray(eye, np.float64).reshape(-1)
    if eye.shape != (3,) or not np.all(np.isfinite(eye)):
        raise ValueError(f"info['flash']['eye_position'] must be 3 finite numbers, got {fitted['eye_position']!r}")
    return light, eye.astype(np.float32), "fitted"


def evaluate(kind, result, inputs, capture=None, *, info=None):
    """Quality figures and error maps of one result.

    Parameters
    ----------
    kind : {"pixel", "tile"}
        What ``result`` is (:data:`server.methods.KINDS`).
    result : SVBRDF
        The method's maps (pixel) or tile.
    inputs : Inputs
        What the method got.
    capture : SynthCapture, optional
        The synthetic capture with its ground truth; None for real inputs.
    info : dict, optional
        The method's own ``info``; a fitted flash in it is used for
        ``input_rerender`` (:func:`input_flash`).

    Returns
    -------
    figures : dict
        Figure groups: ``input_rerender``, and on synthetic inputs
        ``statistics``, ``lowpass_relighting`` and ``lpips`` (and, for pixel
        methods, ``maps`` and ``relighting``).
    maps : dict
        ``name -> ((H, W) error map, colour-scale top)``.

    Raises
    ------
    ValueError
        If a pixel method's maps do not have the flash photo's size.
    """
    camera = inputs.camera
    points = camera.surface_points()
    light, eye, which = input_flash(inputs, info)
    photo = np.asarray(inputs.flash.linear)
    unclipped = np.all(photo < CLIPPED, axis=-1)
    figures, maps = {}, {}
    if kind == "pixel":
        if result.shape != photo.shape[:2]:
            raise ValueError(f"pixel method returned {result.shape} maps for a {photo.shape[:2]} photo")
        rerendered = render(result, points, eye, light)
        figures["input_rerender"] = metrics.radiance_errors(rerendered, photo, mask=unclipped if unclipped.any() else None)
        scale = figures["input_rerender"]["radiance_scale"]
        maps["input_rerender"] = (np.sqrt(np.mean((scale * rerendered - photo) ** 2, axis=-1)), float(photo.mean()))
    else:
        tiled = metrics.tile_to_shape(result, photo.shape[:2])
        figures["input_rerender"] = metrics.image_statistics_errors(
            render(tiled, points, eye, light), photo, min_period=min(64, *photo.shape[:2]))
    figures["input_rerender"].update(flash=which, light_position=list(light.position),
                                     eye_position=[float(v) for v in eye])
    if capture is None:
        return figures, maps
    truth = capture.material
    geometries = [(np.asarray(shot.eye, np.float32), shot.light) for shot in capture.heldout]
    figures["statistics"] = metrics.statistics_errors(result, truth, points, geometries,
                                                      min_period=min(64, *truth.shape))
    figures["lowpass_relighting"] = metrics.lowpass_relighting_errors(result, truth, points, geometries)
    try:
        figures["lpips"] = relit_lpips(result, truth, points, geometries,
                                       figures["lowpass_relighting"]["radiance_scale"])
    except FileNotFoundError as missing:
        figures["lpips"] = {"lpips": None, "error": str(missing)}
    if kind == "pixel":
        figures["maps"] = metrics.map_errors(result, truth)
        figures["relighting"] = metrics.relighting_errors(result, truth, points, geometries)
        level = float(np.mean([shot.image.mean() for shot in capture.heldout]))
        scaled = metrics.error_maps(result, truth, points=points, geometries=geometries,
                                    albedo_scale=figures["maps"]["albedo_scale"],
                                    radiance_scale=figures["relighting"]["radiance_scale"])
        for name, error in scaled.items():
            maps[name] = (error, ERROR_MAP_VMAX.get(name, level))
    return figures, maps
