"""The one-shot fit: objective, L-BFGS over scales, and the result."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from server.material import Camera, plausible_albedo, render, render_with_vjp, to_ggx
from server.methods import METHODS, FitResult
from server.metrics import delta_e2000
from server.oneshot._data import ColourTerm, TileTransform, make_descriptor
from server.oneshot._maps import Layout, resample_tile
from server.oneshot._precondition import make_preconditioner
from server.oneshot._priors import StationarityPrior
from server.oneshot._checks import _warning
from server.oneshot._problem import build_problem

DEFAULTS = METHODS["oneshot"].defaults()
"""Default options of :func:`fit` (the schema: :data:`server.methods.ONESHOT_OPTIONS`)."""

PRESETS = {
    "default": {},
    "quick": {"n_tiles": 9, "max_seconds": 40.0},
}
"""Named option sets over :data:`DEFAULTS`; explicit options win."""

STEP_SCALES = {"diffuse": 0.3, "specular": 0.3, "roughness": 0.5, "height": 0.1}
"""Default per-group step scales sigma_g (log albedo, roughness variable, slope), see ``_precondition``."""

SPECULAR = {"rgb": 3, "grey": 1}

POOR_FIT_LOSS = 0.5
"""Final relative data loss above which the result is flagged ``poor_fit``: half the error of a black rendering."""

START_CHROMA = 0.3
"""Share of the starting noise of the diffuse channels that differs between them."""


@dataclasses.dataclass
class _Level:
    """One scale of the coarse-to-fine fit."""

    factor: int
    size: int
    points: np.ndarray        # (K * S, S, 3)
    photo_tiles: np.ndarray   # (K, S, S, 3)
    layout: Layout
    precond: object
    transform: TileTransform
    descriptor: object
    colour: ColourTerm | None
    prior: StationarityPrior | None


def _block_mean(a, factor):
    """Average of factor x factor blocks over axes 1 and 2 of (K, S, S, C)."""
    if factor == 1:
        return a
    k, rows, cols, c = a.shape
    return a.reshape(k, rows // factor, factor, cols // factor, factor, c).mean(axis=(2, 4))


def tile_shifts(count, size):
    """(K, 2) circular shifts (rows, cols) of the solution tile in each photo tile's rendering.

    The k-th rendering shows the periodic tile rolled by about ``(0.618 k, 0.382 k)`` tiles, so
    that its wrap-around seams fall inside some renderings: the descriptor sees them, and the tile
    comes out seamless (the Gram statistics do not care where the tile starts).
    """
    k = np.arange(count)[:, None]
    return (np.round(np.mod(k * np.array([0.618034, 0.381966]), 1.0) * size).astype(int)) % size


def _stack(svbrdf, shifts):
    """The tile's maps, rolled by each shift, stacked down the rows (one block per photo tile)."""
    return svbrdf.replace(**{name: np.concatenate([np.roll(value, tuple(shift), axis=(0, 1)) for shift in shifts])
                             for name, value in svbrdf.maps().items()})


def _fold(grad, shifts):
    """The adjoint of :func:`_stack`: the blocks of a stacked gradient rolled back and summed."""
    blocks = grad.reshape((len(shifts), grad.shape[0] // len(shifts)) + grad.shape[1:])
    return sum(np.roll(block, tuple(-shift), axis=(0, 1)) for block, shift in zip(blocks, shifts))


class Objective:
    """Total loss and gradient in the preconditioned variables at one level, with timings."""

    def __init__(self, level, problem, *, model, prior_weight, colour_weight):
        self.level = level
        self.problem = problem
        self.model = model
        self.prior_weight = prior_weight
        self.colour_weight = colour_weight
        self.count = len(problem.origins)
        self.shifts = tile_shifts(self.count, level.size)
        self.timings = {"descriptor_s": 0.0, "render_s": 0.0, "colour_s": 0.0, "prior_s": 0.0, "objective_s": 0.0,
                        "evaluations": 0}
        self.last = {}
        self._cache = (None, None)

    def maps(self, x):
        u = self.level.precond.forward(np.asarray(x, np.float64))
        svbrdf, prior_channels = self.level.layout.svbrdf(u, model=self.model)
        return u, svbrdf, prior_channels

    def render_tiles(self, svbrdf):
        """(K, S, S, 3) linear renderings of the tile under every photo tile's lighting."""
        size = self.level.size
        rad = render(_stack(svbrdf, self.shifts), self.level.points, self.problem.eye, self.problem.light,
                     model=self.model, dtype=np.float64)
        return rad.reshape(self.count, size, size, 3)

    def render_with_vjp(self, svbrdf):
        """``render_tiles`` and a function from d loss / d renderings (K * S, S, 3) to tile-shaped map gradients."""
        size = self.level.size
        rad, vjp = render_with_vjp(_stack(svbrdf, self.shifts), self.level.points, self.problem.eye,
                                   self.problem.light, model=self.model, dtype=np.float64)

        def tile_vjp(grad_rad):
            return {name: _fold(g, self.shifts) for name, g in vjp(grad_rad).items()}

        return rad.reshape(self.count, size, size, 3), tile_vjp

    def __call__(self, x):
        if self._cache[0] is not None and np.array_equal(self._cache[0], x):
            return self._cache[1]
        start = time.perf_counter()
        value = self._evaluate(x)
        self.timings["objective_s"] += time.perf_counter() - start
        self._cache = (np.array(x, copy=True), value)
        return value

    def _evaluate(self, x):
        level = self.level
        u, svbrdf, prior_channels = self.maps(x)
        start = time.perf_counter()
        rad, tile_vjp = self.render_with_vjp(svbrdf)
        self.timings["render_s"] += time.perf_counter() - start
        start = time.perf_counter()
        losses, grad_t = level.descriptor(level.transform(rad))
        self.timings["descriptor_s"] += time.perf_counter() - start
        start = time.perf_counter()
        grad_rad = level.transform.backward(rad, grad_t)
        colour, colour_parts = 0.0, {}
        if level.colour is not None and self.colour_weight > 0:
            colour_start = time.perf_counter()
            colour_losses, colour_grad, colour_parts = level.colour(rad)
            colour = self.colour_weight * float(np.sum(colour_losses))
            grad_rad = grad_rad + self.colour_weight * colour_grad
            self.timings["colour_s"] += time.perf_counter() - colour_start
        grads = tile_vjp(grad_rad.reshape(-1, level.size, 3))
        self.timings["render_s"] += time.perf_counter() - start
        start = time.perf_counter()
        if level.prior is not None and self.prior_weight > 0:
            prior, prior_grad, terms = level.prior(prior_channels)
            prior, prior_grad = self.prior_weight * prior, self.prior_weight * prior_grad
        else:
            prior, prior_grad, terms = 0.0, np.zeros_like(prior_channels), {}
        g_u = level.layout.backward(u, svbrdf, grads, prior_grad)
        g_x = level.precond.adjoint(g_u)
        self.timings["prior_s"] += time.perf_counter() - start
        self.timings["evaluations"] += 1
        data = float(np.sum(losses))
        self.last = {"data": data, "colour": colour, "prior": float(prior), "terms": terms,
                     "colour_terms": {k: self.colour_weight * v for k, v in colour_parts.items()}}
        return data + colour + prior, g_x


def _upsample(u, factor, layout):
    """Fourier (periodic) upsampling of a channel stack; heights scale with the texel size."""
    from scipy.signal import resample

    if factor == 1:
        return u
    size = u.shape[-1] * factor
    out = resample(resample(u, size, axis=1), size, axis=2)
    out[layout.groups.index("height")] *= factor
    return out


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
    from server.capture import Photo

    image = flash.linear if isinstance(flash, Photo) else flash
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype.kind != "f":
        raise ValueError(f"flash must be a Photo or an (H, W, 3) float linear RGB image (got {image.shape}, "
                         f"{image.dtype})")
    if not np.all(np.isfinite(image)):
        raise ValueError("flash contains NaN or infinite values")
    return np.clip(image, 0.0, None).astype(np.float32)


def _make_level(problem, factor, settings, extra):
    size = problem.tile // factor
    points = _block_mean(problem.tile_points(), factor).reshape(-1, size, 3)
    photo_tiles = _block_mean(problem.photo_tiles().astype(np.float64), factor)
    layout = Layout(size, SPECULAR[problem.specular])
    scales = [settings["step_scales"][g] for g in layout.groups]
    heights = [g == "height" for g in layout.groups]
    photo = problem.photo
    if factor > 1:
        import cv2

        photo = cv2.resize(photo, (photo.shape[1] // factor, photo.shape[0] // factor), interpolation=cv2.INTER_AREA)
    precond = make_preconditioner(settings["preconditioner"], size, scales, heights, photo=photo,
                                  low_cut=settings["low_cut"], spectrum_power=settings["spectrum_power"])
    transform = TileTransform(photo_tiles)
    descriptor_options = {} if settings["descriptor"] == "spectrum" else extra
    descriptor = make_descriptor(settings["descriptor"], transform(photo_tiles), **descriptor_options)
    prior = (StationarityPrior(size, cutoff=settings["prior_cutoff"], term_weights=settings["prior_terms"])
             if settings["prior_weight"] > 0 else None)
    colour = ColourTerm(photo_tiles, transform.gain) if settings["colour_weight"] > 0 else None
    return _Level(factor, size, points, photo_tiles, layout, precond, transform, descriptor, colour, prior)


def _start(level, problem, rng, noise):
    """Variables of the homogeneous fit plus stationary noise shaped by the preconditioner.

    The noise of the three diffuse channels is mostly shared (chroma at :data:`START_CHROMA` of
    it): textures vary more in brightness than in hue.
    """
    u = level.layout.channels_of(problem.homogeneous)
    wiggle = noise * level.precond.forward(rng.standard_normal(level.precond.n_vars))
    common = wiggle[0:3].mean(axis=0)
    wiggle[0:3] = common + START_CHROMA * (wiggle[0:3] - common)
    return level.precond.inverse(u + wiggle)


def _minimise(objective, x0, *, iterations, patience, rel_tol, deadline, report):
    """L-BFGS (scipy) with an early stop; returns (x, history, reason, seconds of the iterations)."""
    from scipy.optimize import minimize

    history = []
    state = {"reason": "iterations"}
    f0, _ = objective(x0)
    history.append((f0, objective.last["data"], objective.last["prior"], objective.last["colour"]))
    report(0, f0)

    def callback(intermediate_result):
        history.append((float(intermediate_result.fun), objective.last["data"], objective.last["prior"],
                        objective.last["colour"]))
        report(len(history) - 1, history[-1][0])
        if len(history) > patience:
            before, now = history[-1 - patience][0], history[-1][0]
            if before - now < rel_tol * patience * abs(now):
                state["reason"] = "converged"
                raise StopIteration
        if deadline is not None and time.perf_counter() > deadline:
            state["reason"] = "time limit"
            raise StopIteration

    if iterations == 0:
        return x0, history, "no iterations", 0.0
    started = time.perf_counter()
    result = minimize(objective, x0, jac=True, method="L-BFGS-B", callback=callback,
                      options={"maxiter": iterations, "maxfun": 2 * iterations + 10, "maxcor": 20,
                               "ftol": 0.0, "gtol": 0.0})
    if state["reason"] == "iterations" and not result.success and result.nit < iterations:
        state["reason"] = str(result.message)
    return result.x, history, state["reason"], time.perf_counter() - started


def _level_deadline(deadline, costs):
    """This level's deadline: its share, by cost, of the time left (later levels get what it leaves)."""
    if deadline is None:
        return None
    now = time.perf_counter()
    return now + max(deadline - now, 0.0) * float(costs[0] / costs.sum())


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


def _overlay(problem, renderings):
    """Display image: the working photo, and the photo with the re-rendered tiles pasted at their places."""
    import cv2

    from server.export.previews import display_exposure, tone_map

    exposure = display_exposure(problem.photo)
    photo = tone_map(problem.photo, exposure)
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


def fit(flash, noflash=None, *, camera, progress=None, model_dir=None, threads=None, provider=None,
        layer_weights=None, **options):
    """Reconstruct a stationary SVBRDF tile from one flash photo (Publication III).

    Parameters
    ----------
    flash : server.capture.Photo or (H, W, 3) ndarray
        The flash photo, linear RGB.
    noflash : None
        Not used (the method needs the flash photo only); accepted for the
        :mod:`server.reconstruct` interface.
    camera : Camera
        The photo's camera.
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

        The schema with ranges and help: :data:`server.methods.ONESHOT_OPTIONS`.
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
        beside the photo with the re-rendered tiles pasted in; ``info``:
        settings, tiles, loss curves, per-level iterations and timings,
        ``speed``, ``tile_choice``, ``specular_choice``, ``colour_check``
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
    del noflash
    settings = _check_options(options)
    extra = {k: v for k, v in dict(model_dir=model_dir, threads=threads, provider=provider,
                                   layer_weights=layer_weights).items() if v is not None}
    if not isinstance(camera, Camera):
        raise ValueError(f"camera must be a Camera (got {type(camera).__name__})")
    image = _photo_array(flash)
    if (camera.height, camera.width) != image.shape[:2]:
        raise ValueError(f"camera is {camera.width} x {camera.height}, the photo {image.shape[1]} x {image.shape[0]}")
    report = progress or (lambda stage, fraction, **details: None)
    rng = np.random.default_rng(settings["rng"])
    report("setup", 0.0)
    problem = build_problem(image, camera, tile=settings["tile"], n_tiles=settings["n_tiles"],
                            spacing=settings["spacing"], working_side=settings["working_side"],
                            model=settings["model"], highlight=settings["highlight"], specular=settings["specular"],
                            step=16 * 2 ** (settings["levels"] - 1),
                            descriptor_options={k: v for k, v in extra.items() if k != "layer_weights"})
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

        def level_report(iteration, loss, index=index, iterations=iterations, end=level_deadline, begin=level_start):
            share = min(iteration / max(iterations, 1), 1.0)
            if end is not None:           # the time budget, not the iteration cap, usually ends a level
                share = max(share, min((time.perf_counter() - begin) / max(end - begin, 1e-9), 1.0))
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
        "specular_choice": problem.choices["specular"],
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


BENCH_ENVIRONMENT = "SVBRDF_BENCH_ONESHOT"
"""Environment variable with JSON options for :func:`bench_run` (e.g. ``{"preset": "quick"}``)."""


def _fit_warnings(data_loss):
    """``poor_fit`` when the final relative data loss exceeds :data:`POOR_FIT_LOSS`."""
    if data_loss <= POOR_FIT_LOSS:
        return []
    return [_warning(
        "poor_fit", f"The fitted material does not reproduce the photo's texture (relative texture error "
        f"{data_loss:.2f}; good fits end near 0.01-0.2), so the maps are unreliable. This happens when the "
        "photo shows separate regions or large objects rather than one repeating material: photograph a "
        "patch of a single material, filling the frame.", data_loss, POOR_FIT_LOSS)]


def bench_run(inputs, **options):
    """:func:`fit` on a ``tools/bench.py`` ``Inputs``; returns ``(tile, info)`` with the tile in GGX.

    The tile is resampled (:func:`server.oneshot._maps.resample_tile`) from the
    working resolution to the input photo's texel size, so that the
    benchmark's texture statistics compare like with like.

    Options in the JSON object of ``$SVBRDF_BENCH_ONESHOT`` apply first (a
    smaller budget for a whole benchmark run); ``options`` (the registry's
    ablation flags) win over them.
    """
    import json
    import os

    text = os.environ.get(BENCH_ENVIRONMENT, "")
    try:
        base = json.loads(text) if text.strip() else {}
    except json.JSONDecodeError as error:
        raise ValueError(f"${BENCH_ENVIRONMENT} must hold a JSON object of oneshot options ({error})") from None
    if not isinstance(base, dict):
        raise ValueError(f"${BENCH_ENVIRONMENT} must hold a JSON object of oneshot options (got {text!r})")
    result = fit(inputs.flash, camera=inputs.camera, **{**base, **options})
    tile = result.svbrdf
    scale = result.info["working_scale"]
    if scale != 1.0:
        tile = resample_tile(tile, tuple(round(n / scale) for n in tile.shape))
    if tile.model != "ggx":
        tile, report = to_ggx(tile)
        result.info["conversion"] = {k: v for k, v in report.items() if k != "table"}
    info = {k: v for k, v in result.info.items() if k not in ("loss_curve", "data_curve", "prior_curve", "colour_curve")}
    info["loss_curve_every_10"] = result.info["loss_curve"][::10]
    return tile, info
