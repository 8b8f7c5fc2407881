"""The two-shot method's one entry point: :func:`fit` runs the steps on a flash photo and its no-flash guide."""

from __future__ import annotations

import time
import typing

import cv2
import numpy as np

from server.capture import (align_pair, clipped_mask, scale_structure, stationarity_issue, stationarity_map,
                            structure_image, texture_scale, validate_capture)
from server.material import Camera, parameters
from server.material.uncertainty import GUESS_LEVEL, Noise
from server.methods import METHODS, FitResult

from . import _lm
from .final_fit import final_fit
from .flash import fit_flash
from .initial_fit import TileFit, initial_fit, render_stack
from .photometric import photometric_refine
from .refine import layout_points, refine_stack, refined_stack
from .reverse import channels_to_svbrdf, colour_consistency, reverse_transport, tile_channels
from ._checks import check_highlight
from ._master import choose_master
from ._materials import material_texels, tile_materials
from ._tile_size import TileChoice, choose_tile, guide_lattice, working_side_for
from ._vignetting import estimate_vignetting
from .tiling import DEFAULT_TILE, plan_tiles, working_scale
from .transport import brief_descriptors, default_patch_size, forward_transport, match_quality

__all__ = ["fit", "DEFAULTS"]

DEFAULTS = METHODS["twoshot"].defaults()
"""Default options of :func:`fit` (the schema: :data:`server.twoshot.options.OPTIONS`)."""

_STAGES = (("align", 0.03), ("transport", 0.08), ("initial_fit", 0.15), ("refine", 0.08), ("final_fit", 0.2),
           ("reverse", 0.06), ("photometric", 0.36), ("output", 0.04))


class _Progress:
    """Maps a stage's own fraction to the method's overall fraction."""

    def __init__(self, report):
        self.report = report
        self.starts, total = {}, 0.0
        for name, weight in _STAGES:
            self.starts[name] = (total, weight)
            total += weight

    def __call__(self, stage, fraction=0.0):
        if self.report is not None:
            start, weight = self.starts[stage]
            self.report(stage, min(1.0, start + weight * float(fraction)))


def _resize(image, size, interpolation=cv2.INTER_AREA):
    if image.shape[1] == size[0] and image.shape[0] == size[1]:
        return image
    return cv2.resize(image, size, interpolation=interpolation)


def _fill(image, valid):
    """``image`` with the pixels outside ``valid`` filled from the valid ones (normalised convolution)."""
    if valid.all():
        return image
    weight = valid.astype(np.float32)
    sigma = 0.02 * max(image.shape[:2]) + 2.0
    blur = lambda a: cv2.GaussianBlur(a, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    filled = blur(image * weight[..., None]) / np.maximum(blur(weight), 1e-6)[..., None]
    return np.where(valid[..., None], image, filled).astype(np.float32)


class _Working(typing.NamedTuple):
    """The flash photo, the aligned guide and the camera at the working resolution."""

    camera: Camera
    scale: float
    image: np.ndarray
    guide: np.ndarray
    covered: np.ndarray


def _working_images(flash, alignment, camera, working_side):
    scale = working_scale((flash.height, flash.width), working_side)
    cam = camera.scaled(scale) if scale < 1 else camera
    size = (cam.width, cam.height)
    covered = _resize(alignment.mask.astype(np.float32), size) > 0.999
    return _Working(cam, scale, _resize(flash.linear, size), _fill(_resize(alignment.warped, size), covered), covered)


def _upsample(svbrdf, shape):
    """Maps resized to (rows, cols) through their transported channels (bilinear)."""
    if tuple(svbrdf.shape) == tuple(shape):
        return svbrdf
    channels = _resize(tile_channels(svbrdf), (shape[1], shape[0]), cv2.INTER_LINEAR)
    return channels_to_svbrdf(channels, model=svbrdf.model, metadata=svbrdf.metadata)


def fit(capture, *, progress=None, **options):
    """Two-shot SVBRDF capture: a flash photo and a no-flash guide photo to full-size maps.

    Parameters
    ----------
    capture : server.capture.Capture
        One flash photo and its no-flash guide of the same spot, taken from
        (nearly) the same place (the guide is aligned to the flash photo
        here), and the flash photo's camera (its size and focal length).
    progress : callable, optional
        ``progress(stage, fraction)``: stages ``align``, ``transport``,
        ``initial_fit``, ``refine``, ``final_fit``, ``reverse``,
        ``photometric``, ``output``; ``fraction`` of the whole method in [0, 1].
    tile_px : int, optional
        Tile side at the working resolution; default measured from the guide
        (:func:`~server.twoshot._tile_size.choose_tile`: at least 192 px and,
        for a guide with a 2-D lattice, whole cells of it both ways, else two
        repeats of the texture, with a ``pattern_too_large`` warning where the
        frame cannot hold enough such tiles).
    working_side : int
        Long side of the working resolution of steps 1-5 (default 1024; when
        not given, raised where the texture is finer than 4 px there).
    master : (int, int), optional
        Grid (row, col) of the master tile; default the tile whose colour and
        structure histograms are closest to the whole guide's
        (:func:`~server.twoshot._master.choose_master`).
    model : {"ggx", "model_a", "blinn_phong"}
        BRDF model of the fit (default anisotropic GGX; ``model_a`` is the
        paper's lobe, converted to GGX on export).
    anisotropic : bool
        Fit anisotropy (default True).
    model_a_exponent : float
        Kurtosis exponent of ``model_a`` (default 2).
    refine : bool
        Run step 3 (Heeger-Bergen refinement) and fit its stack in step 4;
        False fits the forward stack again at full tile resolution instead.
    priors : float
        Scale of every prior weight (default 1; 0 fits the data alone).
    initial_iterations, final_iterations : int
        Levenberg-Marquardt iterations of steps 2 and 4 (default 10, 6).
    initial_binning : int
        Step 2 fits the stack binned by this factor (default 2; it is smooth anyway).
    match_iterations : int
        PatchMatch iterations of both transports (default 4).
    refine_iterations : int
        Heeger-Bergen rounds (default 4).
    screen : float
        Screened Poisson weight of step 5 (default 0.05).
    clip_level : float
        Flash values at or above this count as clipped (default 0.98).
    rng : int
        Seed of the matching and of the BRIEF pattern (default 0).
    flash_position : {"fit", "lens"}
        Where the flash was: fitted to the highlight and fall-off
        (:mod:`~server.twoshot.flash`, default) or at the lens.
    photometric : bool
        Run step 6, the per-pixel photometric refinement against both photos
        (:mod:`~server.twoshot.photometric`, default True).
    photometric_iterations : int
        Its Levenberg-Marquardt iterations of the first round (default 4;
        the second round takes half).
    fit_pixels : int
        Most pixels step 6 fits at: the photo's own resolution up to this
        (default 1.05 MP, for the 2-minute budget of a 2 MP photo on 2 cores);
        larger photos get maps upsampled from it.

    Returns
    -------
    FitResult
        ``svbrdf``: maps of the photo's size, aligned with the flash photo;
        ``extra_images["confidence"]``: (H, W) in [0, 1], 0 in the tiles
        unlike the master (:func:`server.capture.stationarity_map`); below
        :data:`server.material.uncertainty.GUESS_LEVEL` the maps are a guess
        (``info["confidence"]["guess_fraction"]``, the viewer's tint);
        ``extra_results["master_tile"]``: the fitted master tile;
        ``info``: settings, per-step timings, alignment, the guide's
        ``lattice`` (``{"basis_px": [[x1, y1], [x2, y2]], "strength": s}`` in
        pixels of the flash photo, x along the columns, y down the rows;
        None when it is not periodic, :func:`~server.twoshot._tile_size.guide_lattice`),
        ``tile_choice`` (with the lattice cells a tile holds), tiling, match
        quality, iterations, the master tile's ``materials``
        (:meth:`~server.twoshot._materials.TileMaterials.as_dict`: per colour
        cluster its colour, photo and tile shares and metalness, and the
        tile's ``metal_fraction``), confidence summary, method warnings.

    Raises
    ------
    ValueError
        Bad options or inputs.
    server.capture.CaptureError
        Photos the method cannot use: :class:`server.capture.AlignmentError`
        (different scenes, cannot be aligned), :class:`NoHighlight`,
        :class:`TooFewTiles`, and the errors of
        :func:`server.capture.validate_capture`.
    """
    flash, noflash, camera = capture.photo, capture.guide, capture.camera
    if noflash is None:
        raise ValueError("two-shot needs the no-flash guide photo in the capture")
    if (camera.width, camera.height) != (flash.width, flash.height):
        raise ValueError(f"camera must be a Camera of the flash photo's size {flash.width} x {flash.height}")
    opts = METHODS["twoshot"].resolve(options)
    step = _Progress(progress)
    timings, started = {}, time.perf_counter()

    def lap(name):
        nonlocal started
        now = time.perf_counter()
        timings[f"{name}_s"] = round(now - started, 3)
        started = now

    step("align")
    alignment = align_pair(flash, noflash)
    validate_capture(flash, noflash, alignment=alignment, min_side=2 * (opts["tile_px"] or DEFAULT_TILE))
    working = _working_images(flash, alignment, camera, opts["working_side"])
    texture = texture_scale(scale_structure(working.guide), working.covered)
    side = working_side_for((flash.height, flash.width), texture, working_side=opts["working_side"])
    if side > opts["working_side"] and "working_side" not in options:      # an explicit side is kept
        working = _working_images(flash, alignment, camera, side)
        texture = texture_scale(scale_structure(working.guide), working.covered)
    cam, scale, guide, covered = working.camera, working.scale, working.guide, working.covered
    image = working.image
    lattice = guide_lattice(guide, covered, opts["clip_level"])
    highlight = check_highlight(image, guide, covered)
    usable = covered & ~clipped_mask(image, opts["clip_level"], axis=-1)
    vignetting, corner_loss = estimate_vignetting(guide, covered)
    image = image / vignetting[..., None]
    flash_fit = fit_flash(image, guide, cam, covered, clip_level=opts["clip_level"],
                          fit_offset=opts["flash_position"] == "fit")
    lap("align")

    step("transport")
    rng = np.random.default_rng(opts["rng"])
    if opts["tile_px"] is None:
        choice = choose_tile((cam.height, cam.width), texture, lattice=lattice, default_tile=DEFAULT_TILE)
    else:
        choice = TileChoice(opts["tile_px"], opts["tile_px"], "set by the caller")
    tile = choice.tile
    structure = structure_image(guide, flatten_sigma=tile / 8.0)
    tiling = plan_tiles((cam.height, cam.width), tile=tile, master=opts["master"], scale=scale)
    if opts["master"] is None:
        tiling = plan_tiles((cam.height, cam.width), tile=tile, scale=scale,
                            master=choose_master(guide, structure, tiling, covered))
    descriptors = brief_descriptors(structure, patch_size=default_patch_size(tile), rng=int(opts["rng"]))
    points = cam.surface_points()
    stack, matches = forward_transport(image, descriptors, tiling, points, valid=usable, clip_level=np.inf,
                                       iterations=opts["match_iterations"], rng=rng)
    mr, mc = tiling.window(tiling.master)
    quality = match_quality(matches, descriptors[mr, mc], descriptors, tiling.origins, (tiling.tile,) * 2,
                            n_sample=500, rng=rng)
    tile_costs = stack.cost.reshape(stack.n_tiles, -1).mean(axis=1)
    stationarity = stationarity_map(guide, tiling.tile, valid=covered, reference=((mr.start + mr.stop) // 2,
                                                                          (mc.start + mc.stop) // 2))
    warnings = [] if choice.warning is None else [choice.warning]
    lap("transport")

    model = opts["model"]
    metadata = {"model_a_exponent": float(opts["model_a_exponent"])} if model == "model_a" else {}
    eye, light = cam.position, flash_fit.light
    priors = _lm.Priors().scaled(opts["priors"])
    common = dict(eye=eye, light=light, model=model, metadata=metadata)
    step("initial_fit")
    coarse = initial_fit(stack.binned(opts["initial_binning"]), anisotropic=opts["anisotropic"], priors=priors,
                         iterations=opts["initial_iterations"],
                         progress=lambda f: step("initial_fit", f), **common)
    initial_theta = parameters.resized(coarse.theta, stack.shape)
    initial = TileFit(parameters.decode(initial_theta, model=model, metadata=metadata), initial_theta, coarse.report,
                      coarse.priors)
    lap("initial_fit")

    step("refine")
    if opts["refine"]:
        layout = layout_points(points, tiling)
        relit = render_stack(initial.svbrdf, layout, eye, light)
        exemplars = np.stack([image[tiling.window(t)] for t in range(tiling.n_tiles)])
        refined = refine_stack(relit, exemplars, iterations=opts["refine_iterations"])
        # a clipped pixel of tile t reads at least clip_level / max(V) there after the vignetting correction
        tile_clip = [opts["clip_level"] / float(vignetting[tiling.window(t)].max()) for t in range(tiling.n_tiles)]
        final_stack = refined_stack(refined, layout, clip_level=np.array(tile_clip))
    else:
        final_stack = stack
    lap("refine")

    step("final_fit")
    tile_fit, uncertainty = final_fit(final_stack, initial,
                                      iterations=opts["final_iterations"],
                                      progress=lambda f: step("final_fit", f), **common)
    albedo_like = guide / vignetting[..., None]         # the guide's colours, the materials' (room light is smooth)
    materials, a, b = tile_materials(albedo_like[mr, mc], stack, tile_fit.svbrdf, eye=eye, light=light,
                                     photo=albedo_like, photo_valid=covered)
    tile_maps, materials = material_texels(tile_fit.svbrdf, materials, a, b)
    lap("final_fit")

    step("reverse")
    back = reverse_transport(tile_maps, descriptors, tiling, iterations=opts["match_iterations"], rng=rng,
                             screen=opts["screen"], flatten_sigma=tile / 4.0)
    # how far each pixel's transported answer can be trusted to describe it at all
    likeness = (back.match_confidence * colour_consistency(guide, back.rows, back.cols, tiling, sigma=tile / 12.0)
                * stationarity.likeness)                                  # unlike the master: a guess
    lap("reverse")

    step("photometric")
    full_shape = (flash.height, flash.width)
    if opts["photometric"]:
        fit_scale = working_scale(full_shape, int(np.sqrt(opts["fit_pixels"] * max(full_shape) / min(full_shape))))
        fit_cam = camera.scaled(fit_scale) if fit_scale < 1 else camera
        fit_size = (fit_cam.width, fit_cam.height)
        fit_covered = _resize(alignment.mask.astype(np.float32), fit_size) > 0.999
        fit_flash_photo = _resize(flash.linear, fit_size)
        fit_usable = fit_covered & ~clipped_mask(fit_flash_photo, opts["clip_level"], axis=-1)
        fit_vignetting = _resize(vignetting, fit_size, cv2.INTER_LINEAR)[..., None]
        fit_image = fit_flash_photo / fit_vignetting
        fit_guide = _fill(_resize(alignment.warped, fit_size), fit_covered)
        maps, pixel_confidence, photometric = photometric_refine(
            fit_image, fit_guide, _upsample(back.svbrdf, (fit_cam.height, fit_cam.width)),
            points=fit_cam.surface_points(), eye=fit_cam.position, light=light, usable=fit_usable,
            covered=fit_covered, metal_allowed=materials.metal_pixels(fit_guide / fit_vignetting), model=model,
            metadata=metadata,
            iterations=opts["photometric_iterations"], flat_beyond_px=tile * fit_cam.width / cam.width,
            progress=lambda f: step("photometric", f))
        confidence = pixel_confidence * _resize(likeness, fit_size, cv2.INTER_LINEAR)
    else:
        maps, photometric = back.svbrdf, {"skipped": True}
        confidence = uncertainty.confidence[back.rows, back.cols] * likeness
    lap("photometric")

    step("output")
    maps = _upsample(maps, full_shape)
    confidence = _resize(confidence, (flash.width, flash.height), cv2.INTER_LINEAR)
    guess = float(np.mean(confidence < GUESS_LEVEL))   # what the viewer's tint covers: the unlike tiles and more
    unlike = stationarity_issue(stationarity, photo="pair", where=f"With the rest of the fit's uncertainty the maps "
                                f"are a guess over {guess:.0%} of it: the pink tint of \"Show where the maps are a "
                                "guess\".")
    warnings += [] if unlike is None else [unlike]
    provenance = {"albedo_scale": {
        "calibrated": False, "note": "relative: the flash is given intensity 1 at its fitted place (1 camera height "
        "above the sample, offset from the lens as in the manifest's method.flash) and the photo values are used as "
        "decoded; flash power and exposure are unknown"}}
    maps = maps.replace(metadata={**maps.metadata, **provenance})
    master_tile = tile_maps.replace(metadata={
        **tile_maps.metadata, **provenance, "tileable": False,
        "master_tile": {"origin_working_px": list(tiling.master_origin), "working_scale": scale,
                        "note": "the two-shot fit's master tile: the photo's tile it summarises all tiles in"}})
    lap("output")
    info = {
        "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in opts.items()},
        "timings": timings,
        "alignment": {"method": alignment.method, "residual_px": float(alignment.residual_px),
                      "correlation": float(alignment.correlation), "n_inliers": int(alignment.n_inliers),
                      "overlap": float(alignment.overlap), "streak_deg": alignment.streak_deg},
        "highlight": highlight,
        "flash": flash_fit.as_dict(),
        "vignetting_corner_loss": corner_loss,
        "texture_scale": texture.as_dict(),
        "lattice": None if lattice is None else lattice.scaled(1.0 / scale).as_dict(),
        "tile_choice": choice.as_dict(),
        "working_side": int(max(cam.width, cam.height)),
        "tiling": tiling.as_dict(),
        "transport": {"match_quality_vs_brute_force": quality,
                      "mean_cost_per_tile_bits": [round(float(c), 2) for c in tile_costs],
                      "usable_observations": float(stack.weights.mean()),
                      "reverse_median_cost_bits": float(np.median(back.cost))},
        "initial_fit": coarse.report,
        "final_fit": tile_fit.report,
        "materials": materials.as_dict(),
        "photometric": photometric,
        "priors": {"initial": coarse.priors.as_dict(), "final": tile_fit.priors.as_dict()},
        "noise_model": Noise().as_dict(),
        "confidence": {"median": float(np.median(confidence)), "mean": float(np.mean(confidence)),
                       "guess_level": GUESS_LEVEL, "guess_fraction": guess},
        "stationarity": {"unlike_fraction": stationarity.fraction, "tiles": stationarity.tiles},
        "warnings": [issue.as_dict() for issue in warnings],
    }
    step("output", 1.0)
    return FitResult(svbrdf=maps, extra_images={"confidence": confidence},
                     extra_results={"master_tile": master_tile}, info=info)
