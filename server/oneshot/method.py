"""The one-shot method's one entry point: :func:`fit` finds the tiles, fits the tile coarse to fine, and reports."""

from __future__ import annotations

import time

import numpy as np

from server.material import plausible_albedo
from server.methods import METHODS, FitResult
from server.metrics import delta_e2000
from server.oneshot._fit import Objective, _level_deadline, _make_level, _minimise, _start, _upsample, plateau_share
from server.oneshot._checks import _warning
from server.oneshot._problem import build_problem
from server.oneshot.options import PRESETS, STEP_SCALES

__all__ = ["fit", "DEFAULTS", "colour_check"]

DEFAULTS = METHODS["oneshot"].defaults()
"""Default options of :func:`fit` (the schema: :data:`server.oneshot.options.OPTIONS`)."""

POOR_FIT_LOSS = 0.5
"""Final relative data loss above which the result is flagged ``poor_fit``: half the error of a black rendering."""

def _check_options(options):
    """The preset's and the given options over the defaults, checked (schema, then what it cannot say)."""
    given = METHODS["oneshot"].check_options(options)
    preset = given.get("preset", "default")
    merged = {**DEFAULTS, **PRESETS[preset], **given}

    levels = merged["levels"]
    if merged["tile"] is not None and merged["tile"] % (16 * 2 ** (levels - 1)):
        raise ValueError(f"tile must be a multiple of {16 * 2 ** (levels - 1)} for {levels} level(s) "
                         f"(the descriptor needs multiples of 16 at every scale; got {merged['tile']})")
    iterations = merged["iterations"]
    iterations = [iterations] * levels if np.isscalar(iterations) else list(iterations)
    if len(iterations) != levels or any(isinstance(i, bool) or int(i) != i or i < 0 for i in iterations):
        raise ValueError(f"iterations must be a non-negative integer or one per level, coarse to fine "
                         f"({levels} values; got {merged['iterations']!r})")
    merged["iterations"] = tuple(int(i) for i in iterations)
    merged["step_scales"] = dict(STEP_SCALES, **(merged["step_scales"] or {}))
    if merged["expand"] is not None:
        merged["expand"] = tuple(int(v) for v in merged["expand"])
    if not isinstance(merged["highlight"], str):
        merged["highlight"] = tuple(float(v) for v in merged["highlight"])
    return merged


def _photo_array(flash):
    """The flash photo's linear (H, W, 3) float32 values, negatives clipped (the capture guarantees the shape)."""
    image = np.asarray(flash.linear)
    if not np.all(np.isfinite(image)):
        raise ValueError("flash contains NaN or infinite values")
    return np.clip(image, 0.0, None).astype(np.float32)


def colour_check(photo_tiles, renderings):
    """How far the fitted tile's mean colour under the input light is from the photo's (CIE Delta E 2000).

    Parameters
    ----------
    photo_tiles, renderings : (K, S, S, 3) ndarray
        Linear photo tiles and the tile rendered at their places; both are clipped at 1, as the camera does.

    Returns
    -------
    dict
        ``delta_e2000`` (below 1: invisible; 2-3: seen side by side), and the
        two mean colours (linear RGB).
    """
    photo = np.minimum(np.asarray(photo_tiles, np.float64), 1.0).reshape(-1, 3).mean(axis=0)
    rendered = np.minimum(np.asarray(renderings, np.float64), 1.0).reshape(-1, 3).mean(axis=0)
    return {"delta_e2000": delta_e2000(photo, rendered), "photo_mean_rgb": photo.tolist(),
            "rendered_mean_rgb": rendered.tolist()}


def _finish(svbrdf):
    """Unit normals, albedos at a plausible scale (:func:`server.material.plausible_albedo`); returns (maps, factor)."""
    normal = svbrdf.normal / np.linalg.norm(svbrdf.normal, axis=-1, keepdims=True)
    diffuse, specular, factor = plausible_albedo(svbrdf.diffuse, svbrdf.specular)
    return svbrdf.replace(diffuse=diffuse, specular=specular, normal=normal), factor


def _draw_lattice(image, lattice, scale):
    """Draw a lattice (photo px, :class:`server.capture.Lattice` dict) on a display image at ``scale`` (in place).

    Its two basis vectors as arrows from the image centre, and the lattice points around it as dots.
    """
    import cv2

    basis = np.asarray(lattice["basis_px"], np.float64) * scale       # (x, y) per vector, y down the rows
    rows, cols = image.shape[:2]
    centre = np.array([cols / 2.0, rows / 2.0])
    i, j = np.mgrid[-6:7, -6:7]
    points = centre + i.reshape(-1, 1) * basis[0] + j.reshape(-1, 1) * basis[1]
    inside = (points[:, 0] >= 0) & (points[:, 0] < cols) & (points[:, 1] >= 0) & (points[:, 1] < rows)
    for x, y in points[inside]:
        cv2.circle(image, (int(round(x)), int(round(y))), 2, (0.1, 0.9, 1.0), -1)
    for vector, colour in zip(basis, ((1.0, 0.3, 0.2), (0.3, 1.0, 0.3))):
        tip = centre + vector
        cv2.arrowedLine(image, tuple(int(round(v)) for v in centre), tuple(int(round(v)) for v in tip), colour, 1,
                        tipLength=0.2)


def _overlay(problem, renderings):
    """Display image: the working photo (its lattice drawn, if any), and the photo with the re-rendered tiles."""
    import cv2

    from server.export.previews import display_exposure, tone_map

    exposure = display_exposure(problem.photo)
    photo = np.ascontiguousarray(tone_map(problem.photo, exposure))
    if problem.choices.get("lattice") is not None:
        _draw_lattice(photo, problem.choices["lattice"], problem.scale)
    pasted = problem.photo.copy()
    for k in reversed(range(len(problem.origins))):
        rows, cols = problem.window(k)
        pasted[rows, cols] = np.minimum(renderings[k], 1.0)
    pasted = np.ascontiguousarray(tone_map(pasted, exposure))
    for k in range(len(problem.origins)):
        r, c = (int(v) for v in problem.origins[k])
        cv2.rectangle(pasted, (c, r), (c + problem.tile - 1, r + problem.tile - 1), (1.0, 0.85, 0.1), 1)
    gap = np.full((photo.shape[0], 4, 3), 0.2, np.float32)
    return np.concatenate([photo, gap, pasted], axis=1).astype(np.float32)


def fit(capture, *, progress=None, model_dir=None, threads=None, provider=None, layer_weights=None, **options):
    """Reconstruct a stationary SVBRDF tile from one flash photo (Publication III).

    Parameters
    ----------
    capture : server.capture.Capture
        One flash photo and its camera.
    progress : callable, optional
        ``progress(stage, fraction, **details)``: stages ``"setup"``,
        ``"fit"`` (details ``level``, ``iteration`` counted over all levels, ``loss``) and
        ``"result"``; ``fraction`` in [0, 1].
    **options
        ``preset`` ("default" or "quick", :data:`PRESETS`) and any of
        :data:`DEFAULTS`, which win over the preset:

        - ``n_tiles`` (15), ``tile`` (None: from the texture's measured
          scale, two repeats, 64 to 128 px at the working resolution; a
          multiple of 16 at every level), ``working_side`` (None: 256, or
          smaller for a pattern too large for a 128 px tile, then adjusted
          so that the tile holds whole repeats of a periodic pattern; the
          long side the photo is reduced to), ``spacing`` (0.75: least distance between
          tile centres, in tiles); see ``info["tile_choice"]``;
        - ``levels`` (2: coarse-to-fine scales, each halving the tile),
          ``iterations`` (most L-BFGS iterations per level, coarse to fine,
          or one int for all), ``patience`` and ``rel_tol`` (the fit stops on
          a plateau: the loss fell by less than ``rel_tol`` per iteration over
          ``patience`` iterations), ``max_seconds`` (240 s: time limit of the
          optimisation, shared between the levels by their cost);
        - ``model`` ("ggx" or "blinn_phong", the paper's), ``specular``
          ("auto", default: RGB where the highlight is coloured like a
          metal's, see ``info["specular_choice"]``; "grey"; "rgb");
        - ``anisotropic`` ("auto", default: an anisotropy strength and tangent
          per texel where the flash highlight is elongated, see
          ``info["anisotropy_choice"]``; "on"; "off": isotropic, no anisotropy
          maps; GGX only);
        - ``colour_weight`` (0.2): weight of the colour-distribution and
          low-frequency terms (:class:`server.oneshot._data.ColourTerm`);
        - ``highlight`` ("fit": the mirror point from a homogeneous fit,
          "centre", or a (row, col) pixel of the photo);
        - ablations: ``preconditioner`` ("fourier", "none", "pyramid"),
          ``descriptor`` ("gram", "spectrum"), ``prior_weight`` (0.05; 0 =
          no stationarity prior);
        - tuning: ``prior_terms`` (weights of :data:`PRIOR_TERMS`),
          ``prior_cutoff`` (2 cycles per tile), ``low_cut`` (2 cycles per
          tile), ``spectrum_power`` (1; 0 = no photo spectrum weighting),
          ``step_scales`` (:data:`STEP_SCALES`), ``init_noise`` (0.5);
        - ``expand``: (rows, cols) of the tiled maps in ``extra_results``
          (default: the working photo's size); ``rng``: seed of the
          starting noise.

        The schema with ranges and help: :data:`server.oneshot.options.OPTIONS`.
    model_dir, threads, provider, layer_weights : optional
        Operator settings passed to :mod:`server.descriptor` (ONNX model
        folder, onnxruntime threads and execution provider, Gram layer
        weights); not options, so never set through the API.

    Returns
    -------
    server.methods.FitResult
        ``svbrdf``: the S x S tile (``metadata["tileable"] = True``, albedos
        relative); ``extra_results["expanded"]``: the tile repeated to
        ``expand``; ``extra_images["overlay"]``: display-encoded (sRGB) photo
        (the lattice drawn on it when one was found: basis arrows and lattice
        points) beside the photo with the re-rendered tiles pasted in; ``info``:
        settings, tiles, loss curves, per-level iterations and timings,
        ``speed``, ``tile_choice``, ``lattice`` (``{"basis_px": [[x1, y1], [x2, y2]],
        "strength": s}`` in pixels of the input photo, x along columns, y down
        the rows; None when the texture is not periodic), ``specular_choice``, ``anisotropy_choice``, ``materials`` (the
        photo's colour clusters in the fit's units, their metalness, share of
        the photo and of the tile: :mod:`server.oneshot._start_tile`), ``colour_check``
        (CIE Delta E 2000 of the re-rendered tiles' mean colour against the
        photo's) and ``warnings``.

    Raises
    ------
    ValueError
        Bad options or photo.
    server.capture.CaptureError
        ``NoHighlight``, ``OverExposed`` (the highlight is clipped),
        ``ImageTooSmall`` (too few tiles fit).
    """
    started = time.perf_counter()
    flash, camera = capture.photo, capture.camera
    settings = _check_options(options)
    extra = {k: v for k, v in dict(model_dir=model_dir, threads=threads, provider=provider,
                                   layer_weights=layer_weights).items() if v is not None}
    image = _photo_array(flash)
    if (camera.height, camera.width) != image.shape[:2]:
        raise ValueError(f"camera is {camera.width} x {camera.height}, the photo {image.shape[1]} x {image.shape[0]}")
    report = progress or (lambda stage, fraction, **details: None)
    rng = np.random.default_rng(settings["rng"])
    report("setup", 0.0)
    problem = build_problem(image, camera, tile=settings["tile"], n_tiles=settings["n_tiles"],
                            spacing=settings["spacing"], working_side=settings["working_side"],
                            model=settings["model"], highlight=settings["highlight"], specular=settings["specular"],
                            step=16 * 2 ** (settings["levels"] - 1), anisotropic=settings["anisotropic"])
    setup_s = time.perf_counter() - started

    factors = [2 ** level for level in reversed(range(settings["levels"]))]
    costs = np.array([(problem.tile // f) ** 2 * max(n, 1) for f, n in zip(factors, settings["iterations"])],
                     np.float64)
    done = np.concatenate([[0.0], np.cumsum(costs)]) / costs.sum()
    deadline = None if settings["max_seconds"] is None else time.perf_counter() + settings["max_seconds"]
    curves = {"loss": [], "data": [], "prior": [], "colour": []}
    records = []
    x, previous = None, None
    for index, (factor, iterations) in enumerate(zip(factors, settings["iterations"])):
        level_started = time.perf_counter()
        level = _make_level(problem, factor, settings, extra)
        objective = Objective(level, problem, model=settings["model"], prior_weight=settings["prior_weight"],
                              colour_weight=settings["colour_weight"])
        if previous is None:
            x = _start(level, problem, rng, settings["init_noise"])
        else:
            x = level.precond.inverse(_upsample(previous[0], previous[1] // factor, level.layout))

        level_deadline, level_start = _level_deadline(deadline, costs[index:]), time.perf_counter()

        losses, shown = [], [0.0]

        def level_report(iteration, loss, index=index, iterations=iterations, end=level_deadline, begin=level_start,
                         losses=losses, shown=shown):
            # the level ends at its iteration cap, its time budget or on a plateau: the share nearest its end
            losses.append(float(loss))
            share = max(min(iteration / max(iterations, 1), 1.0),
                        plateau_share(losses, settings["patience"], settings["rel_tol"]), shown[0])
            if end is not None:
                share = max(share, min((time.perf_counter() - begin) / max(end - begin, 1e-9), 1.0))
            shown[0] = share
            fraction = done[index] + (done[index + 1] - done[index]) * share
            done_before = sum(r["iterations"] for r in records)      # the step count runs on across levels
            report("fit", float(min(0.05 + 0.9 * fraction, 0.95)), level=index, iteration=done_before + iteration,
                   loss=float(loss))

        x, history, reason, loop_s = _minimise(objective, x, iterations=iterations, patience=settings["patience"],
                                               rel_tol=settings["rel_tol"], report=level_report,
                                               deadline=level_deadline)
        previous = (level.precond.forward(x), factor)
        seconds = time.perf_counter() - level_started
        steps = max(len(history) - 1, 1)
        evaluations = objective.timings["evaluations"]
        records.append({
            "tile": level.size, "iterations": len(history) - 1, "evaluations": evaluations, "stopped": reason,
            "loss_start": history[0][0], "loss_end": history[-1][0], "data_end": history[-1][1],
            "prior_end": history[-1][2], "colour_end": history[-1][3], "seconds": round(seconds, 3),
            **{k: round(v, 3) for k, v in objective.timings.items() if k != "evaluations"},
            "seconds_per_iteration": round(loop_s / steps, 4),
            "descriptor_seconds_per_call": round(objective.timings["descriptor_s"] / max(evaluations, 1), 4)})
        for key, column in (("loss", 0), ("data", 1), ("prior", 2), ("colour", 3)):
            curves[key].extend(float(h[column]) for h in history)
        final_objective = objective

    report("result", 0.95)
    _, tile, _ = final_objective.maps(x)
    renderings = final_objective.render_tiles(tile)
    materials = problem.materials.as_dict(problem.materials.tile_shares(tile))
    tile, factor = _finish(tile)
    tile.metadata["tileable"] = True
    expand = settings["expand"] or problem.photo.shape[:2]
    reps = (-(-expand[0] // tile.shape[0]), -(-expand[1] // tile.shape[1]))
    expanded = tile.replace(**{k: np.tile(v, reps + (1,) * (v.ndim - 2))[:expand[0], :expand[1]]
                               for k, v in tile.maps().items()},
                            metadata=dict(tile.metadata, tileable=bool(expand[0] % tile.shape[0] == 0
                                                                       and expand[1] % tile.shape[1] == 0)))
    fine = records[-1]
    info = {
        "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in settings.items() if k != "rng"
                     } | {"rng": settings["rng"] if isinstance(settings["rng"], int) else None},
        "working_size": list(problem.photo.shape[:2]), "working_scale": problem.scale,
        "tiles": [{"row": int(r), "col": int(c)} for r, c in problem.origins], "tile_size": problem.tile,
        "highlight": {"row": problem.highlight[0], "col": problem.highlight[1],
                      "world_offset": [float(problem.eye[0]), float(problem.eye[1])],
                      "contrast": problem.contrast},
        "stationarity": problem.stationarity,
        "light_intensity": float(problem.light.intensity[0]) / factor, "albedo_normalisation": factor,
        "homogeneous_fit": {"diffuse": problem.homogeneous.diffuse[0, 0].tolist(),
                            "specular": float(problem.homogeneous.specular[0, 0].mean()),
                            "specular_rgb": problem.homogeneous.specular[0, 0].tolist(),
                            "roughness": float(problem.homogeneous.roughness[0, 0])},
        "levels": records,
        "iterations": int(sum(r["iterations"] for r in records)),
        "loss_curve": curves["loss"], "data_curve": curves["data"], "prior_curve": curves["prior"],
        "colour_curve": curves["colour"],
        "final_prior_terms": final_objective.last.get("terms", {}),
        "final_colour_terms": final_objective.last.get("colour_terms", {}),
        "tile_choice": problem.choices["scale"], "texture_scale": problem.choices["texture_scale"],
        "lattice": problem.choices["lattice"],
        "specular_choice": problem.choices["specular"], "anisotropy_choice": problem.choices["anisotropy"],
        "materials": materials,
        "colour_check": colour_check(problem.photo_tiles(), renderings),
        "speed": {"seconds_per_iteration": fine["seconds_per_iteration"],
                  "descriptor_seconds_per_call": fine["descriptor_seconds_per_call"],
                  "ratio": round(fine["seconds_per_iteration"] / max(fine["descriptor_seconds_per_call"], 1e-9), 3)},
        "timings": {"setup_s": round(setup_s, 3), "optimise_s": round(sum(r["seconds"] for r in records), 3)},
        "overlay": "extra image 'overlay': display-encoded (sRGB, exposed like the photo), not linear radiance",
        "warnings": list(problem.warnings) + _fit_warnings(records[-1]["data_end"]),
    }
    overlay = _overlay(problem, renderings)
    info["timings"]["fit_s"] = round(time.perf_counter() - started, 3)
    report("result", 1.0)
    return FitResult(svbrdf=tile, extra_images={"overlay": overlay}, extra_results={"expanded": expanded},
                     info=info)


def _fit_warnings(data_loss):
    """``poor_fit`` when the final relative data loss exceeds :data:`POOR_FIT_LOSS`."""
    if data_loss <= POOR_FIT_LOSS:
        return []
    return [_warning(
        "poor_fit", f"The fitted material does not reproduce the photo's texture (relative texture error "
        f"{data_loss:.2f}; good fits end near 0.01-0.2), so the maps are unreliable. This happens when the "
        "photo shows separate regions or large objects rather than one repeating material: photograph a "
        "patch of a single material, filling the frame.", data_loss, POOR_FIT_LOSS)]
