"""The per-texel photometric fit of the multi-flash method: observations in, GGX maps out.

Every texel of the :class:`~server.multiflash._observations.Observations`
grid has its own diffuse RGB, specular F0 (RGB or grey), roughness, normal
(slopes ``p, q``, normal ``~ (p, q, 1)``) and optionally anisotropy, fitted
to the 2 to 12 photos that saw it, each rendered with its own camera and
near point flash (intensity 1) and scaled by its own exposure
(:mod:`~server.multiflash._fit_model`: residuals, noise model
``sigma_0 + kappa o``, Cauchy loss, clipped values as lower bounds). The
solver is :func:`server.lm.levenberg_marquardt` with one block per texel
and per-block damping; the parameters are those of
:mod:`server.material.parameters`.

Coarse to fine
--------------
1. **Coarse** (long side ``coarse_side``, :meth:`Observations.resized`): the
   closed-form start (:mod:`~server.multiflash._fit_start`), then rounds of
   per-texel Levenberg-Marquardt, the normals' integrable projection and one
   Gauss-Newton step of the shared unknowns, the exposures, the lens's
   vignetting and the flash offset (:mod:`~server.multiflash._fit_shared`). The first round has weak
   priors and a free specular colour (``specular="rgb"``).
2. **Clusters** (:mod:`~server.multiflash._fit_priors`), after the first
   round: materials from the coarse diffuse, each with its colour and
   metalness, and its specular level and roughness fitted to all its texels'
   observations at once (:func:`~server.multiflash._fit_shared.cluster_step`,
   again after every later round); every texel's specular colour is its
   cluster's from then on, and its specular and roughness are pulled toward
   the cluster's, the harder the fewer photos saw it. :data:`COARSE_ROUNDS`
   rounds take ``iterations // 2`` iterations (at least 2), a last one
   ``iterations``.
3. **Fine**: the observations' own grid, or the largest grid of at most
   ``fit_texels`` texels (the maps are then upsampled, bilinear), from the
   upsampled coarse answer, in blocks of :data:`BLOCK_TEXELS` texels (the
   problem is per texel: no overlap needed), ``iterations // 4``
   iterations (at least 2); then the normals are projected onto the
   nearest integrable field without heights slower than
   :data:`FLAT_FRACTION` of the map (the sample is flat;
   :func:`server.material.heights.integrable_slopes`).

Albedo scale
------------
The photos' exposures and the flash's power are unknown, so albedos are
relative: the first photo's exposure is 1. An auto-exposed photo of a dark
metal is exposed for its dim surround, and its highlight then calls for an F0
far above 1 on that scale; the fit therefore runs with the first photo's
exposure at :data:`ALBEDO_HEADROOM` and scales the maps back at the end, by
``ALBEDO_HEADROOM / max(1, a)`` with ``a`` the :data:`ALBEDO_PERCENTILE` percentile of the
largest albedo (diffuse or F0 channel) on the scale of an exposure of 1.

A no-flash guide, when given, only pulls the diffuse chromaticity toward its
own (:func:`~server.multiflash._fit_priors.guide_chroma`).

Confidence
----------
Per texel, the Laplace covariance of :func:`server.lm.block_covariance` at
the answer (curvature of the texel's own data and of its priors, scaled by
its reduced chi-square where above 1; at the fine level from the solver's
last Jacobian, one step before the answer, which saves a pass over the
photos), propagated to the normal angle, the
relative diffuse and the roughness and summarised by
:func:`server.material.uncertainty.summary_confidence`; 0 where no photo
saw the texel. The cluster prior counts as for a texel many photos saw
(what its material says about any texel), not with the boost that lets the
cluster decide a texel one photo saw: such a texel is not confident.
"""

from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np
import scipy.sparse as sp

from server import lm
from server.material import SVBRDF, parameters
from server.material.heights import integrable_slopes
from server.material.microfacet import roughness_from_logit, roughness_logit_slope
from server.material.uncertainty import Noise, diffuse_relative_std, normal_angle_std_deg, summary_confidence

from ._fit_model import Layout, TexelProblem
from ._fit_priors import assign, cluster_statistics, diffuse_features, find_clusters, guide_chroma, prior_arrays
from ._fit_shared import SharedState, cluster_step, shared_step
from ._fit_start import flat_geometry, start_diffuse, start_exposures, start_specular
from ._observations import Observations

__all__ = ["SPECULAR_MODES", "FitMaps", "fit_maps"]

SPECULAR_MODES = ("rgb", "grey")
"""Specular colour: per material cluster (``"rgb"``: metals keep their colour) or always grey."""
COARSE_ROUNDS = 2
"""Short coarse rounds (per-texel fit, normal projection, shared step, cluster step) before the last, long one."""
BLOCK_TEXELS = 131_072
"""Texels solved at a time at the fine level (whole rows; bounds the memory)."""
FLAT_FRACTION = 0.25
"""Heights slower than this fraction of the map's long side are removed from the normals."""
ALBEDO_HEADROOM = 8.0
"""The first photo's exposure in the fit (the others' relative to it): albedos are fitted this many times smaller
than with an exposure of 1, so that a metal whose highlight an auto-exposed photo shows far brighter than a white
diffuse surface keeps an F0 within its range (at most 1); the maps are brought back to the scale of an exposure of 1
at the end, or lower where that would put an albedo above 1 (module docstring)."""
ALBEDO_PERCENTILE = 97.5
"""Percentile of the texels' largest albedo that the maps' scale keeps at or below 1 (the few texels above it, a
poorly seen edge or a glint, are clipped rather than darkening the whole map)."""
AUTO_ANISOTROPY_GAIN = 0.5
"""``anisotropic="auto"``: an anisotropic lobe wins a texel when its smoothed search cost is this much lower
(relative) than the best isotropic lobe's (:func:`~server.multiflash._fit_start.start_specular`; an anisotropic
lobe wins by a little almost anywhere, having more shapes to choose from: brushed metal by 0.5 to 0.75 on most of
its texels, paint and plastic on 1 % or fewer)."""
AUTO_ANISOTROPY_SHARE = 0.15
"""``anisotropic="auto"``: the fit is anisotropic when anisotropic lobes win at least this share of the seen texels
(a brushed swatch on an isotropic table is a part of the map)."""
CLUSTER_ITERATIONS = 4
"""Gauss-Newton steps of the clusters' specular and roughness per coarse round (twice after the clustering)."""


@dataclasses.dataclass
class FitMaps:
    """What :func:`fit_maps` returns.

    Attributes
    ----------
    svbrdf : server.material.SVBRDF
        GGX maps at the observations' grid shape (relative albedos: the first photo's exposure is 1, or
        lower where an albedo would exceed 1; module docstring).
    confidence : (H, W) ndarray of float32
        In [0, 1] (module docstring); 0 where no photo saw the texel.
    report : dict
        JSON-ready: ``exposures`` (per photo, the first 1), ``albedo_scale`` (the maps' albedos over
        those of an exposure of 1; below 1 where those would exceed 1),
        ``flash_offset`` (camera axes, world units; None when the flash
        positions were given) and whether it was fitted, ``clusters``,
        ``levels`` (per level: shape, iterations, cost, seconds), ``fit_shape``,
        ``warnings`` (list of str) and ``seconds``.
    """

    svbrdf: SVBRDF
    confidence: np.ndarray
    report: dict


class _Progress:
    """``progress(fraction)`` through a sub-range, never decreasing."""

    def __init__(self, callback):
        self.callback, self.done = callback, 0.0

    def __call__(self, fraction):
        self.done = max(self.done, min(1.0, float(fraction)))
        if self.callback is not None:
            self.callback(self.done)

    def span(self, low, high):
        """A callable mapping [0, 1] onto [low, high] of this progress."""
        return lambda fraction: self(low + (high - low) * min(1.0, max(0.0, fraction)))


def _check(observations, specular, anisotropic, iterations, fit_texels, coarse_side, priors):
    if not isinstance(observations, Observations):
        raise ValueError(f"observations must be an Observations, got {type(observations).__name__}")
    if observations.count < 2:
        raise ValueError(f"the fit needs at least 2 photos, got {observations.count}")
    if specular not in SPECULAR_MODES:
        raise ValueError(f"specular must be one of {SPECULAR_MODES}, got {specular!r}")
    if isinstance(anisotropic, str) and anisotropic != "auto":
        raise ValueError(f"anisotropic must be a bool or 'auto', got {anisotropic!r}")
    for name, value, low in (("iterations", iterations, 1), ("fit_texels", fit_texels, 16),
                             ("coarse_side", coarse_side, 8)):
        if int(value) != value or value < low:
            raise ValueError(f"{name} must be an integer of at least {low}, got {value!r}")
    if not (np.isfinite(priors) and priors >= 0):
        raise ValueError(f"priors must be a non-negative number, got {priors!r}")


def _grid_shapes(shape, fit_texels, coarse_side):
    """The fine (at most ``fit_texels``) and coarse (long side at most ``coarse_side``) grid shapes."""
    rows, cols = shape
    fine = shape
    if rows * cols > fit_texels:
        scale = np.sqrt(fit_texels / (rows * cols))
        fine = (max(1, int(rows * scale)), max(1, int(cols * scale)))
    long = max(fine)
    coarse = fine if long <= coarse_side else (max(1, round(fine[0] * coarse_side / long)),
                                               max(1, round(fine[1] * coarse_side / long)))
    return tuple(fine), tuple(coarse)


def _flat(observations):
    """Images (N, n, 3), seen (N, n), clipped (N, n) and points (n, 3) of a grid, as views where possible."""
    count = observations.count
    n = observations.shape[0] * observations.shape[1]
    return (observations.images.reshape(count, n, 3), observations.seen.reshape(count, n),
            observations.clipped.reshape(count, n), observations.points().reshape(n, 3).astype(np.float64))


def _problem(layout, observations, state, noise, rows=slice(None), log_colour=None):
    images, seen, clipped, points = _flat(observations)
    radii = None
    if state.vignetting is not None:
        radii = observations.radii.reshape(observations.count, -1)[:, rows]
    return TexelProblem(layout, images[:, rows], seen[:, rows], clipped[:, rows], points[rows], state.eyes,
                        state.lights(), state.exposures, noise, log_colour, radii=radii,
                        vignetting=state.vignetting or 0.0)


def _solve(problem, x, weight, target, iterations, tick):
    """Per-texel Levenberg-Marquardt (one block per texel, per-block damping); returns the LMResult."""
    loss, scale = problem.loss
    return lm.levenberg_marquardt(problem.residuals, x, prior=sp.diags(weight.ravel(), format="csr"),
                                  prior_target=(weight * target).ravel(), loss=loss, loss_scale=scale,
                                  damping="per_block", project=problem.project, max_iter=int(iterations), tol=1e-4,
                                  cg_maxiter=2, cg_rtol=1e-6, callback=lambda it, cost, _: tick(it / iterations))


def _integrable(x, layout, shape):
    """Unknowns with the slopes replaced by the nearest integrable, flat-on-average field."""
    p, q = layout.index["p"], layout.index["q"]
    x = x.copy()
    sp_, sq = integrable_slopes(x[:, p].reshape(shape), x[:, q].reshape(shape),
                                flat_beyond_px=FLAT_FRACTION * max(shape))
    x[:, p], x[:, q] = sp_.ravel(), sq.ravel()
    return x


def _maps(problem, x):
    """Diffuse and specular (n, 3) of unknowns ``x``."""
    theta = problem.theta(x)
    return np.exp(theta[:, 0:3]), np.exp(theta[:, 3:6])


def _guide(observations, diffuse, specular, usable):
    """The guide prior ``(target (n, 2), weight (n,))``, or None without a guide.

    The room light is estimated where some photo saw the texel unclipped (``usable`` (n,) > 0).
    """
    if observations.guide is None:
        return None
    shape = observations.shape
    target, trust = guide_chroma(observations.guide, observations.guide_seen, diffuse.reshape(shape + (3,)),
                                 specular.reshape(shape + (3,)), (usable > 0).reshape(shape))
    return target.reshape(-1, 2), trust.ravel()


def _start(observations, state, layout, noise):
    """The closed-form start: unknowns (n, P) of the coarse grid and the anisotropic lobes' gain (n,)
    (:func:`~server.multiflash._fit_start.start_specular`); updates ``state.exposures``."""
    images, seen, clipped, points = _flat(observations)
    images, seen = np.nan_to_num(images.astype(np.float64)), seen.astype(np.float64)
    usable = (seen > 0) & ~clipped
    gain, half = flat_geometry(points, state.eyes, state.lights())
    state.exposures = ALBEDO_HEADROOM * start_exposures(images, usable, gain, half, observations.exposures)
    diffuse, _ = start_diffuse(images, usable, gain, half, state.exposures)
    diffuse, f0, rough, anisotropy, rotation, gain = start_specular(
        images, usable, seen, points, state.eyes, state.lights(), state.exposures, diffuse, gain, noise,
        observations.shape, anisotropic=layout.anisotropic)
    theta = parameters.encode(diffuse[:, None], np.repeat(f0[:, None, None], 3, axis=2), rough[:, None],
                              anisotropy=anisotropy[:, None], rotation=rotation[:, None],
                              anisotropic=layout.anisotropic)[:, 0]
    return layout.reduce(theta), gain


def _covariance(problem, x, weight, *, last=False):
    """Per-texel Laplace covariance (n, P, P) with the prior ``weight`` (:func:`server.lm.block_covariance`).

    With ``last``, at the problem's last linearisation (the solver's last Jacobian) instead of at ``x``.
    """
    loss, scale = problem.loss
    residuals = problem.linearised if last else problem.residuals
    cov, _, _ = lm.block_covariance(residuals, x, prior=sp.diags(weight.ravel(), format="csr"),
                                    prior_target=np.zeros(weight.size), loss=loss, loss_scale=scale)
    return cov


def _confidence(problem, x, cov, seen_any):
    """Confidence (n,) of :func:`server.material.uncertainty.summary_confidence` from covariances (n, P, P)."""
    index = problem.layout.index
    slopes = [index["p"], index["q"]]
    normal_std = normal_angle_std_deg(x[:, index["p"]], x[:, index["q"]], cov[:, slopes][:, :, slopes])
    e = problem.layout.log_diffuse()[:, 0:3]
    cov_log_diffuse = np.einsum("ka,nab,lb->nkl", e, cov[:, 0:3, 0:3], e)
    diffuse, specular = _maps(problem, x)
    diffuse_std = diffuse_relative_std(diffuse, specular, cov_log_diffuse)
    z = index["z"]
    rough_std = roughness_logit_slope(x[:, z]) * np.sqrt(np.maximum(cov[:, z, z], 0.0))
    return np.where(seen_any, summary_confidence(normal_std, diffuse_std, rough_std), 0.0)


def _precision(problem, x, weight):
    """Laplace precision (n,) of every texel's log F0 level ``s0`` under the prior ``weight``."""
    k = problem.layout.index["s0"]
    variance = _covariance(problem, x, weight)[:, k, k]
    return np.where(variance > 0, 1.0 / np.maximum(variance, 1e-300), 0.0)


def _coarse(observations, state, options, noise, tick, level):
    """Steps 1 and 2 of the module docstring: the coarse unknowns (n, P) of the tied layout, the clusters and the
    start's anisotropy vectors (n, 2) (None for an isotropic fit)."""
    started = time.perf_counter()
    shape = observations.shape
    free = Layout(free_colour=options["specular"] == "rgb", anisotropic=options["anisotropic"] != "off")
    x, gain = _start(observations, state, free, noise)
    if options["anisotropic"] == "auto":
        seen_any = np.any(observations.seen > 0, axis=0).ravel()
        share = float(np.mean(gain[seen_any] > AUTO_ANISOTROPY_GAIN)) if np.any(seen_any) else 0.0
        options["anisotropic"] = "on" if share >= AUTO_ANISOTROPY_SHARE else "off"
        level["anisotropic_share"] = round(share, 4)
        if options["anisotropic"] == "off":
            free = Layout(free_colour=free.free_colour, anisotropic=False)
            x, _ = _start(observations, state, free, noise)
    n = len(x)
    aniso = x[:, [free.index["w0"], free.index["w1"]]].copy() if free.anisotropic else None
    problem = _problem(free, observations, state, noise)
    _, seen, clipped, _ = _flat(observations)
    usable = np.sum(seen * ~clipped, axis=0)
    seen_any = np.any(seen > 0, axis=0)
    short = max(2, options["iterations"] // 2)
    budgets = [short] * COARSE_ROUNDS + [options["iterations"]]
    costs, iterations, done, clusters, labels = [], 0, 0, None, None
    for budget in budgets:
        guide = _guide(observations, *_maps(problem, x), usable)
        weight, target = prior_arrays(problem.layout, n, priors=options["priors"], clusters=clusters, labels=labels,
                                      usable=usable, guide=guide, albedo_scale=1.0 / ALBEDO_HEADROOM,
                                      anisotropy=aniso)
        result = _solve(problem, x, weight, target, budget,
                        lambda f, d=done, b=budget: tick((d + f * b) / sum(budgets)))
        done += budget
        iterations += result.iterations
        x = _integrable(result.x, problem.layout, shape)
        x, cost = shared_step(problem, x, weight, target, state, fit_offset=options["fit_offset"])
        costs += [round(result.cost[0], 3), round(cost[1], 3)]
        steps = CLUSTER_ITERATIONS
        if clusters is None:
            # the materials and their colours; from now on each texel's specular colour is its cluster's
            diffuse, _ = _maps(problem, x)
            features = diffuse_features(diffuse)
            centres = find_clusters(features, seen_any.astype(float))
            labels = assign(features, centres)
            clusters = cluster_statistics(centres, labels, seen_any, diffuse, problem.theta(x)[:, 3:6],
                                          x[:, free.index["z"]], _precision(problem, x, weight),
                                          coloured=options["specular"] == "rgb")
            tied = Layout(free_colour=False, anisotropic=options["anisotropic"] == "on")
            log_colour = np.log(clusters.colour[labels])
            x = tied.reduce(problem.theta(x), log_colour)
            problem = _problem(tied, observations, state, noise, log_colour=log_colour)
            weight, target = prior_arrays(tied, n, priors=options["priors"], guide=guide,
                                          albedo_scale=1.0 / ALBEDO_HEADROOM, anisotropy=aniso)
            steps = 2 * CLUSTER_ITERATIONS
        values = cluster_step(problem, x, weight, target, labels, np.column_stack([clusters.specular,
                                                                                   clusters.roughness]),
                              iterations=steps)
        clusters = dataclasses.replace(clusters, specular=values[:, 0], roughness=values[:, 1])
    level.update({"shape": list(shape), "iterations": iterations, "cost": costs,
                  "seconds": round(time.perf_counter() - started, 3)})
    return x, clusters, aniso


def _fine(observations, coarse_shape, x_coarse, clusters, aniso, state, options, noise, tick, level):
    """Step 3 of the module docstring: tied unknowns (n, P) of the fine grid, its confidence (n,) and colours.

    ``aniso``: the start's anisotropy vectors (coarse n, 2) or None.
    """
    started = time.perf_counter()
    shape = observations.shape
    rows, cols = shape
    n = rows * cols
    tied = Layout(free_colour=False, anisotropic=options["anisotropic"] == "on")
    grid = x_coarse.reshape(coarse_shape + (tied.size,))
    x = cv2.resize(grid, (cols, rows), interpolation=cv2.INTER_LINEAR).reshape(n, tied.size) \
        if coarse_shape != shape else x_coarse.copy()
    if aniso is not None and coarse_shape != shape:
        aniso = cv2.resize(aniso.reshape(coarse_shape + (2,)), (cols, rows), interpolation=cv2.INTER_LINEAR)
        aniso = aniso.reshape(n, 2)
    theta = tied.expand(x)
    labels = assign(diffuse_features(np.exp(theta[:, 0:3])), clusters.centres)
    log_colour = np.log(clusters.colour[labels])
    _, seen, clipped, _ = _flat(observations)
    usable = np.sum(seen * ~clipped, axis=0)
    seen_any = np.any(seen > 0, axis=0)
    guide = _guide(observations, np.exp(theta[:, 0:3]), np.exp(theta[:, 3:6] + log_colour), usable)
    weight, target = prior_arrays(tied, n, priors=options["priors"], clusters=clusters, labels=labels,
                                  usable=usable, guide=guide, anisotropy=aniso)
    nominal, _ = prior_arrays(tied, n, priors=options["priors"], clusters=clusters, labels=labels, usable=usable,
                              guide=guide, boost=False, anisotropy=aniso)
    iterations = max(2, options["iterations"] // 4)
    step = max(cols, (BLOCK_TEXELS // cols) * cols)
    blocks = [slice(i, min(i + step, n)) for i in range(0, n, step)]
    confidence = np.zeros(n)
    cost = [0.0, 0.0]
    for b, block in enumerate(blocks):
        problem = _problem(tied, observations, state, noise, block, log_colour[block])
        part = lambda f, b=b: tick((b + f) / len(blocks))
        result = _solve(problem, x[block], weight[block], target[block], iterations, part)
        x[block] = result.x
        cost[0] += result.cost[0]
        cost[1] += result.cost[-1]
        covariance = _covariance(problem, result.x, nominal[block], last=True)
        confidence[block] = _confidence(problem, result.x, covariance, seen_any[block])
        tick((b + 1) / len(blocks))
    x = _integrable(x, tied, shape)
    level.update({"shape": list(shape), "iterations": iterations, "blocks": len(blocks),
                  "cost": [round(c, 3) for c in cost], "seconds": round(time.perf_counter() - started, 3)})
    return x, confidence, log_colour


def _albedo_scale(theta, seen):
    """``1 / max(1, a)`` (module docstring, albedo scale) of fitted parameters (H, W, P) in the fit's units."""
    largest = np.max(theta[..., 0:6], axis=-1)[np.any(seen > 0, axis=0)]
    if largest.size == 0:
        return 1.0
    level = float(np.exp(np.percentile(largest, ALBEDO_PERCENTILE))) * ALBEDO_HEADROOM
    return 1.0 / max(1.0, level)


def _warnings(observations, state, fit_shape, hit_offset):
    """The report's warnings (list of str): unseen texels, an upsampled fit, the offset's and vignetting's range,
    odd exposures."""
    out = []
    unseen = float(np.mean(~np.any(observations.seen > 0, axis=0)))
    if unseen > 0:
        out.append(f"{unseen:.1%} of the texels are seen by no photo: their maps are a guess (confidence 0)")
    if tuple(fit_shape) != tuple(observations.shape):
        out.append(f"fitted at {fit_shape[1]} x {fit_shape[0]} texels (fit_texels) and upsampled to "
                   f"{observations.shape[1]} x {observations.shape[0]}")
    if hit_offset:
        out.append("the flash offset reached the edge of its range: the flash geometry may be wrong")
    if state.vignetting_at_limit():
        out.append(f"the vignetting reached the edge of its range ({state.vignetting:.2f}): the photos' brightness "
                   f"falls off in a way the fit does not model")
    given = np.asarray(observations.exposures, np.float64) / float(observations.exposures[0])
    for name, fitted, exif in zip(observations.names, state.exposures / state.exposures[0], given):
        if np.any(given != 1.0) and not 0.7 < fitted / exif < 1.0 / 0.7:      # ones: nothing was given
            out.append(f"{name}: fitted exposure {fitted:.3g} is far from the given {exif:.3g}")
    return out


def fit_maps(observations, *, specular="rgb", anisotropic=False, iterations=8, fit_texels=1_100_000,
             coarse_side=192, fit_flash_offset=True, fit_vignetting=True, priors=1.0, progress=None):
    """Fit GGX maps to the registered photos of a multi-flash capture (module docstring).

    Parameters
    ----------
    observations : Observations
        N >= 2 photos on the texel grid (H, W), with their cameras and flashes.
    specular : {"rgb", "grey"}
        ``"rgb"``: a metal cluster keeps its specular colour; ``"grey"``: F0 is grey everywhere.
    anisotropic : bool or "auto"
        Also fit anisotropy (strength and rotation); ``"auto"``: where the
        coarse lobe search finds anisotropic lobes on at least
        :data:`AUTO_ANISOTROPY_SHARE` of the seen texels (``report["anisotropic"]`` says which).
    iterations : int
        Levenberg-Marquardt iterations of the coarse level's cluster pass
        (its earlier rounds take half, the fine level a quarter; at least 2 each), >= 1.
    fit_texels : int
        Most texels fitted at the fine level; a larger grid is fitted at the
        largest grid within it and upsampled.
    coarse_side : int
        Long side (texels) of the coarse level.
    fit_flash_offset : bool
        Fit the flash offset in camera axes (x, y), shared by the photos,
        unless ``observations.lights_known``.
    fit_vignetting : bool
        Fit the lens's vignetting, shared by the photos (where ``observations.radii`` is known).
    priors : float
        Multiplies every prior's weight ``1 / sigma**2`` (0 switches them off), >= 0.
    progress : callable, optional
        ``progress(fraction)``, fraction in [0, 1], non-decreasing, called often.

    Returns
    -------
    FitMaps

    Raises
    ------
    ValueError
        For a bad argument.
    """
    _check(observations, specular, anisotropic, iterations, fit_texels, coarse_side, priors)
    started = time.perf_counter()
    tick = _Progress(progress)
    tick(0.0)
    noise = Noise()
    fit_offset = bool(fit_flash_offset) and not observations.lights_known
    eyes = np.asarray(observations.eyes, np.float64)
    rotations = np.asarray(observations.rotations, np.float64)
    lights = np.asarray(observations.lights, np.float64)
    offset = None if observations.lights_known else np.mean(np.einsum("nij,nj->ni", rotations, lights - eyes), 0)
    # without the fit the flash stays where given (its mean offset is reported)
    vignetting = 0.0 if fit_vignetting and observations.radii is not None else None
    state = SharedState(np.ones(observations.count), eyes, rotations, offset if fit_offset else None, lights,
                        vignetting)
    fit_shape, coarse_shape = _grid_shapes(observations.shape, int(fit_texels), int(coarse_side))
    mode = "auto" if isinstance(anisotropic, str) else ("on" if anisotropic else "off")
    options = {"specular": specular, "anisotropic": mode, "iterations": int(iterations),
               "fit_offset": fit_offset, "priors": float(priors)}
    coarse_obs = observations if coarse_shape == tuple(observations.shape) else observations.resized(coarse_shape)
    fine_obs = observations if fit_shape == tuple(observations.shape) else observations.resized(fit_shape)
    coarse_work = coarse_shape[0] * coarse_shape[1] * (COARSE_ROUNDS * (max(2, iterations // 2) + 3) + iterations)
    fine_work = fit_shape[0] * fit_shape[1] * max(2, iterations // 4)
    split = 0.98 * coarse_work / (coarse_work + fine_work)
    levels = [{"level": "coarse"}, {"level": "fine"}]
    x, clusters, aniso = _coarse(coarse_obs, state, options, noise, tick.span(0.0, split), levels[0])
    hit = fit_offset and state.clip_offset()
    x, confidence, log_colour = _fine(fine_obs, coarse_shape, x, clusters, aniso, state, options, noise,
                                      tick.span(split, 0.98), levels[1])
    tied = Layout(free_colour=False, anisotropic=options["anisotropic"] == "on")
    theta = tied.expand(x, log_colour).reshape(fit_shape + (-1,))
    albedo_scale = _albedo_scale(theta, fine_obs.seen)
    theta[..., 0:6] = np.minimum(theta[..., 0:6] + np.log(ALBEDO_HEADROOM * albedo_scale), 0.0)   # albedos <= 1
    confidence = confidence.reshape(fit_shape).astype(np.float32)
    if fit_shape != tuple(observations.shape):
        theta = parameters.resized(theta, observations.shape)
        rows, cols = observations.shape
        confidence = np.clip(cv2.resize(confidence, (cols, rows), interpolation=cv2.INTER_LINEAR), 0.0, 1.0)
        confidence *= np.any(observations.seen > 0, axis=0)
    svbrdf = parameters.decode(parameters.project(theta))
    final_offset = state.offset if state.offset is not None else offset
    report = {
        "exposures": [round(float(v), 5) for v in state.exposures / state.exposures[0]],
        "albedo_scale": round(albedo_scale, 5),
        "flash_offset": None if final_offset is None else [round(float(v), 6) for v in final_offset],
        "flash_offset_fitted": fit_offset,
        "vignetting": None if state.vignetting is None else round(state.vignetting, 4),
        "lights_known": bool(observations.lights_known),
        "clusters": clusters.as_dict(roughness_from_logit, ALBEDO_HEADROOM * albedo_scale),
        "levels": levels,
        "fit_shape": list(fit_shape),
        "specular": specular,
        "anisotropic": options["anisotropic"] == "on",
        "noise": noise.as_dict(),
        "priors": float(priors),
        "warnings": _warnings(observations, state, fit_shape, hit),
        "seconds": round(time.perf_counter() - started, 3),
    }
    tick(1.0)
    return FitMaps(svbrdf, confidence.astype(np.float32), report)
