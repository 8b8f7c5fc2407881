"""Step 6 (beyond the paper): the photometric refinement, per pixel, at the photo's own resolution.

Reverse transport (step 5) gives every pixel the master tile's answer for the
place it resembles; it knows nothing of that pixel's own observation. This
step fits full-size maps to both photos, pixel by pixel, with the
transported maps as the start and the prior.

**The guide** is lit by the room (:mod:`server.material.ambient`): a smooth
ambient irradiance E that the surface reflects diffusely *and* specularly,
``g_k(x) = E_k(x) (rho_d,k(x) + F0_k(x))``. So ``t = log g - log E`` is the
log *total* albedo ``a = rho_d + F0`` the guide says; its chromaticity pins
the colour per pixel, and a gold foil, which looks gold in the room and dark
under the flash away from its highlight, is a total albedo that is all
specular. ``log E`` is unknown but smooth: the low-pass of ``log g - log a``
with the current maps (:func:`server.material.ambient.ambient_field`),
alternated with the fit.

**Unknowns** per pixel (unconstrained), P = 5:

=====  ==================  =============================================
k      parameter           map
=====  ==================  =============================================
0      ``u`` brightness    total albedo ``a_k = exp(t_k + u)``
1      ``b`` log specular  ``F0_k = exp(b) c_k`` (c: the pixel's specular
                           colour, largest channel 1); ``rho_d = a - F0``
2      ``z``               roughness ``roughness_from_logit(z)``
3-4    ``(p, q)`` slopes   normal ``~ (p, q, 1)``
=====  ==================  =============================================

The specular colour c is the transported map's (grey for a dielectric); a
metal (a pixel whose transported F0 exceeds its diffuse, or one refitted as
a metal by :func:`_metal_retry`) takes the guide's colour, since the room
sees a metal's F0. Only the pixels of a metal material may be metals
(``metal_allowed``: the master tile's metal clusters,
:mod:`server.twoshot._materials`).
Anisotropy stays the transported one. F0 stays below the total albedo (not
below 1: the albedos are relative, docs/conventions.md, and a bright metal's
F0 may exceed 1 in the fit's units).

**Objective**, per pixel x:

.. math::

    E_x = \\sum_k \\rho\\!\\left(\\frac{L_k(\\theta_x; x) - I_k(x)}{\\sigma_0 + \\kappa I_k(x)}\\right)
        + \\tfrac12\\Big[\\frac{u^2}{\\sigma_u(x)^2}
        + \\sum_{j \\ge 1} \\frac{(\\theta_{x,j} - \\theta^0_{x,j})^2}{\\sigma_j^2}\\Big]

with the flash photo I rendered with the exact near-field geometry of the
pixel (its own surface point, the eye, the fitted flash of
:mod:`server.twoshot.flash`), the Cauchy loss rho of
:mod:`server.material.uncertainty`, the transported parameters theta^0 as anchors
(sigmas :class:`PixelPriors`), and the brightness sigma ``sigma_u`` widened
where the guide is dark and noisy (:func:`guide_targets`). Every pixel's
problem is its own, so :func:`server.lm.levenberg_marquardt` with
per-block damping solves each step exactly (the block-Jacobi
preconditioner is the inverse of the block).

**Normals come from a height field.** After each round the slope field is
projected onto the nearest integrable one
(:func:`server.material.heights.integrable_slopes`, the
Frankot-Chellappa projection of the mirrored field), without the heights
slower than a tile (the sample is flat); the next round is anchored to the
projection (:attr:`PixelPriors.integrable`), and the answer is projected
once more, so the normal map is the normal of a surface.

The photo is processed in blocks of :data:`BLOCK_PIXELS` (memory: the
per-pixel Gauss-Newton blocks), which the per-pixel problem allows without
overlap.
"""

from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np
import scipy.sparse as sp

from server import lm
from server.material import SVBRDF, parameters, render, render_jacobian
from server.material.ambient import ambient_field
from server.material.heights import integrable_slopes
from server.material.microfacet import roughness_from_logit, roughness_logit, roughness_logit_slope
from server.material.uncertainty import Noise, normal_angle_std_deg, summary_confidence

__all__ = ["PixelPriors", "guide_targets", "photometric_refine"]

BLOCK_PIXELS = 131_072
"""Pixels solved at a time (whole rows)."""
N_PARAMS = 5
"""Unknowns per pixel: u, b, z, p, q."""
MIN_DIFFUSE_SHARE = 1e-3
"""F0 stays below ``1 - MIN_DIFFUSE_SHARE`` of the total albedo in every channel."""
METAL_DIFFUSE_SHARE = 0.05
"""A metal's diffuse stays below this share of its total albedo in its most specular channel."""
RETRY_COST = 2.0
"""Objective per flash residual above which a pixel is fitted again as a metal."""
RETRY_GAIN = 0.5
"""A metal refit is kept when its objective is below this share of the first fit's."""
RETRY_LOOSEN = 0.1
"""Factor on the specular and roughness prior weights of a metal."""
METAL_START = {"share": 0.9, "roughness": 0.25}
"""The metal start: F0 as this share of the guide's albedo, this roughness."""


@dataclasses.dataclass(frozen=True)
class PixelPriors:
    """Prior standard deviations of the refinement, in parameter units (module table).

    Attributes
    ----------
    brightness : float
        Of u, the total albedo's brightness about the guide's (log units).
    specular, roughness, slope : float
        Of the pull of log F0, the roughness logit and the slopes toward the
        transported maps.
    integrable : float
        Of the slopes about their integrable projection, in the rounds after the first.
    """

    brightness: float = 0.15
    specular: float = 0.15
    roughness: float = 0.15
    slope: float = 0.3
    integrable: float = 0.05

    def as_dict(self):
        return dataclasses.asdict(self)


def guide_targets(guide, log_ambient, *, luminance_sigma):
    """The guide's log albedo ``t = log g - log E`` and the per-pixel brightness sigma.

    The brightness sigma grows where the guide is dark:
    ``sqrt(luminance_sigma**2 + (n / g)**2)`` with the guide's noise n (the
    median absolute deviation of its Laplacian) and its mean g.

    Returns
    -------
    target : (H, W, 3) ndarray
    sigma : (H, W) ndarray
    """
    g = np.asarray(guide, np.float64)
    lum = g.mean(axis=-1)
    lap = cv2.Laplacian(lum.astype(np.float32), cv2.CV_32F)
    noise = 1.4826 * float(np.median(np.abs(lap - np.median(lap)))) / np.sqrt(20.0)
    target = np.log(np.maximum(g, 1e-6)) - log_ambient
    sigma = np.sqrt(luminance_sigma**2 + (noise / np.maximum(lum, 1e-6)) ** 2)
    return target, sigma


class _PixelProblem:
    """The flash data of a set of pixels as residual blocks for :func:`server.lm.levenberg_marquardt`."""

    def __init__(self, image, usable, points, target, colour, metal, fixed, eye, light, model, metadata, noise):
        self.image = np.asarray(image, np.float64)
        self.usable, self.points, self.target, self.colour, self.fixed = usable, points, target, colour, fixed
        self.metal = metal
        self.eye, self.light, self.model, self.metadata = np.asarray(eye, np.float64), light, model, metadata
        self.noise = noise
        self.scale = usable[:, None] / (noise.sigma0 + noise.kappa * np.maximum(self.image, 0.0))

    def subset(self, index, colour=None, metal=None):
        """The same problem for the pixels ``index`` only (with another specular colour and metal mask)."""
        fixed = None if self.fixed is None else (self.fixed[0][index], self.fixed[1][index])
        return _PixelProblem(self.image[index], self.usable[index], self.points[index], self.target[index],
                             self.colour[index] if colour is None else colour,
                             self.metal[index] if metal is None else metal, fixed, self.eye, self.light,
                             self.model, self.metadata, self.noise)

    @property
    def loss(self):
        return "cauchy" if self.noise.cauchy else "linear"

    def albedos(self, x):
        """Total albedo ``a`` and F0 (N, 3) at parameters ``x``; the diffuse is ``a - F0``."""
        return np.exp(self.target + x[:, :1]), np.exp(x[:, 1:2]) * self.colour

    def project(self, x):
        """Parameters clipped into their ranges, F0 below the total albedo (in place)."""
        x[:, 0] = np.clip(x[:, 0], -8.0, 8.0)
        log_ratio = self.target + x[:, :1] - np.log(self.colour)
        top = np.min(log_ratio, axis=1) + np.log1p(-MIN_DIFFUSE_SHARE)
        low = parameters.LOG_SPECULAR_RANGE[0]
        top = np.maximum(top, low)                # bounded by the total albedo, not by 1 (albedos are relative)
        bottom = np.where(self.metal, np.min(log_ratio, axis=1) + np.log1p(-METAL_DIFFUSE_SHARE), low)
        x[:, 1] = np.clip(x[:, 1], np.minimum(bottom, top), top)
        x[:, 2] = np.clip(x[:, 2], *parameters.Z_RANGE)
        x[:, 3:5] = np.clip(x[:, 3:5], -parameters.SLOPE_MAX, parameters.SLOPE_MAX)
        return x

    def svbrdf(self, x):
        """The pixels' maps (as an N x 1 image) at parameters ``x`` (N, 5)."""
        n = x.shape[0]
        total, f0 = self.albedos(x)
        normal = np.concatenate([x[:, 3:5], np.ones((n, 1))], axis=1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        shaped = lambda a: a.reshape((n, 1) + a.shape[1:])
        return SVBRDF(diffuse=shaped(np.maximum(total - f0, 0.0)), specular=shaped(f0),
                      roughness=shaped(roughness_from_logit(x[:, 2])), normal=shaped(normal),
                      anisotropy=None if self.fixed is None else shaped(self.fixed[0]),
                      anisotropy_rotation=None if self.fixed is None else shaped(self.fixed[1]),
                      model=self.model, metadata=self.metadata)

    def residuals(self, x, jacobian):
        """``(index, e, J)`` of :func:`server.lm.normal_equations`: 3 residuals per pixel."""
        maps = self.svbrdf(x)
        points = self.points[:, None]
        if not jacobian:
            rad = render(maps, points, self.eye, self.light, dtype=np.float64)[:, 0]
            yield slice(None), (rad - self.image) * self.scale, None
            return
        rad, jac = render_jacobian(maps, points, self.eye, self.light, dtype=np.float64)
        rad, jac = rad[:, 0], {k: v[:, 0] for k, v in jac.items()}
        total, f0 = self.albedos(x)
        jd = np.einsum("nkk->nk", jac["diffuse"])              # the renderer's Jacobians are diagonal in colour
        js = np.einsum("nkk->nk", jac["specular"])
        j = np.empty((x.shape[0], 3, N_PARAMS))
        j[:, :, 0] = jd * total                                 # d(a - F0)/du = a
        j[:, :, 1] = (js - jd) * f0                             # F0 moves albedo from diffuse to specular
        j[:, :, 2] = jac["roughness"][..., 0] * roughness_logit_slope(x[:, 2])[:, None]
        norm = np.sqrt(1.0 + x[:, 3] ** 2 + x[:, 4] ** 2)
        j[:, :, 3:5] = jac["normal"][..., 0:2] / norm[:, None, None]
        yield slice(None), (rad - self.image) * self.scale, j * self.scale[..., None]

    def solve(self, start, weight, anchor, iterations):
        """Levenberg-Marquardt from ``start`` (N, 5) with the unary prior ``weight * (x - anchor)``."""
        prior = sp.diags(weight.ravel(), format="csr")
        return lm.levenberg_marquardt(self.residuals, start, prior=prior, prior_target=(weight * anchor).ravel(),
                                      loss=self.loss, loss_scale=self.noise.cauchy or 1.0, damping="per_block",
                                      project=self.project, max_iter=int(iterations), tol=1e-4, cg_maxiter=2,
                                      cg_rtol=1e-6).x

    def confidence(self, x, weight):
        """Laplace confidence (N,) of :mod:`server.material.uncertainty` from the pixel's own 5 x 5 covariance.

        The covariance is :func:`server.lm.block_covariance` (the pixel's data
        and its prior, scaled by its reduced chi-square where that exceeds 1);
        the normal angle (degrees, through ``n = (p, q, 1) / |.|``), the
        relative diffuse (``u`` moves the whole albedo: its standard deviation
        relative to the pixel's albedo) and the roughness standard deviations
        are summarised as ``exp(-1/2 sum (sigma_k / tau_k)**2)`` with
        :data:`~server.material.uncertainty.TOLERANCES`. A pixel the flash photo
        does not see (clipped, or outside the guide) is pinned by its prior
        alone, which says it is a guess. ``weight`` is the nominal prior (a
        metal's loosened specular and roughness pull is not counted as
        ignorance).
        """
        cov, _, _ = lm.block_covariance(self.residuals, x, prior=sp.diags(weight.ravel(), format="csr"),
                                        prior_target=np.zeros(weight.size), loss=self.loss,
                                        loss_scale=self.noise.cauchy or 1.0)
        normal_deg = normal_angle_std_deg(x[:, 3], x[:, 4], cov[:, 3:5, 3:5])
        diffuse_rel = np.sqrt(np.maximum(cov[:, 0, 0], 0.0))
        rough = roughness_logit_slope(x[:, 2]) * np.sqrt(np.maximum(cov[:, 2, 2], 0.0))
        return np.where(self.usable > 0, summary_confidence(normal_deg, diffuse_rel, rough), 0.0)

    def data_cost(self, x):
        """Data cost of every pixel (N,)."""
        data, _, _ = lm.normal_equations(self.residuals, x, loss=self.loss, loss_scale=self.noise.cauchy or 1.0,
                                         jacobian=False)
        return data

    def cost(self, x, weight, anchor):
        """Objective of every pixel (N,): its data cost and its prior."""
        return self.data_cost(x) + _prior_cost(x, weight, anchor)


def _prior_cost(x, weight, anchor):
    """Prior cost of every pixel (N,) of the unary prior ``weight * (x - anchor)``."""
    return 0.5 * np.sum((weight * (x - anchor)) ** 2, axis=1)


def _prior(anchors, brightness_sigma, priors, slope_sigma, metal):
    """Per-pixel prior weights (1 / sigma) and anchors (N, 5): u toward 0, the rest toward ``anchors``."""
    sigma = np.empty(anchors.shape)
    sigma[:, 0] = brightness_sigma
    sigma[:, 1] = priors.specular
    sigma[:, 2] = priors.roughness
    sigma[:, 3:5] = slope_sigma
    weight = 1.0 / sigma
    weight[metal, 1:3] *= RETRY_LOOSEN
    anchor = anchors.copy()
    anchor[:, 0] = 0.0
    return weight, anchor


def _metal_retry(problem, x, weight, anchor, iterations, allowed):
    """Pixels fitted badly from the transported start, fitted again as a metal.

    A metal (gold foil) reads bright in the guide (it mirrors the room) and
    dark in the flash photo away from its highlight; from a dielectric start
    the fit darkens it by tilting its normal. Pixels whose objective exceeds
    :data:`RETRY_COST` per flash residual are fitted again with the guide's
    colour as their specular colour, F0 at :data:`METAL_START` of the total
    albedo, and the pull of specular and roughness toward the transported
    maps (what failed there) loosened by :data:`RETRY_LOOSEN`. The metal is
    kept where its objective is below :data:`RETRY_GAIN` of the first fit's
    (both judged with the loosened prior). Only the pixels ``allowed`` (N,)
    are tried.

    Returns
    -------
    x : (N, 5) ndarray
    colour : (N, 3) ndarray
        Specular colours (the guide's for the new metals).
    chosen : (M,) ndarray of int
        Indices of the pixels that became metals.
    """
    data = problem.data_cost(x)
    retry = np.flatnonzero(allowed & (data + _prior_cost(x, weight, anchor) > RETRY_COST * 3))
    if retry.size == 0:
        return x, problem.colour, retry
    total = np.exp(problem.target[retry] + x[retry, :1])
    colour = total / total.max(axis=1, keepdims=True)
    sub = problem.subset(retry, colour, np.ones(retry.size, bool))
    loose = weight[retry].copy()
    loose[:, 1:3] *= RETRY_LOOSEN
    start = x[retry].copy()
    start[:, 1] = np.log(METAL_START["share"] * total.max(axis=1))
    start[:, 2] = roughness_logit(METAL_START["roughness"])
    metal = sub.solve(start, loose, anchor[retry], iterations)
    first = data[retry] + _prior_cost(x[retry], loose, anchor[retry])
    better = sub.cost(metal, loose, anchor[retry]) < RETRY_GAIN * first
    x, colours = x.copy(), problem.colour.copy()
    x[retry[better]] = metal[better]
    colours[retry[better]] = colour[better]
    return x, colours, retry[better]


def photometric_refine(flash, guide, start, *, points, eye, light, usable, covered=None, metal_allowed=None,
                       model="ggx", metadata=None, priors=None, noise=None, iterations=4, rounds=2,
                       flat_beyond_px=None, progress=None):
    """Fit full-size maps to the flash photo and the guide, from the transported maps (module docstring).

    Parameters
    ----------
    flash : (H, W, 3) ndarray
        The flash photo, linear, vignetting divided out.
    guide : (H, W, 3) ndarray
        The aligned guide, linear.
    start : SVBRDF
        The transported maps (H, W): the start and the anchors.
    points : (H, W, 3) ndarray
        Surface points of the pixels (``Camera.surface_points()``).
    eye : (3,) array_like
        Camera position.
    light : PointLight
        The flash.
    usable : (H, W) bool ndarray
        Pixels whose flash value is usable (unclipped, covered by the guide).
    covered : (H, W) bool ndarray, optional
        Pixels the aligned guide covers (default: all); elsewhere the
        transported total albedo stands in for the guide's.
    metal_allowed : (H, W) bool ndarray, optional
        Pixels that may be metals (default: all); the others stay dielectrics
        with a grey F0, whatever their transported maps say.
    model, metadata
        BRDF model of the fit.
    priors : PixelPriors, optional
    noise : server.material.uncertainty.Noise, optional
    iterations : int
        Levenberg-Marquardt iterations of the first round (later rounds, which
        start from it, take half as many, at least 2).
    rounds : int
        Alternations of the ambient field, the fit and the height projection (>= 1).
    flat_beyond_px : float, optional
        Heights slower than this wavelength (pixels; the tile) are removed
        (:func:`server.material.heights.integrable_slopes`): the sample is flat.
    progress : callable, optional
        ``progress(fraction)``.

    Returns
    -------
    svbrdf : SVBRDF
        The refined maps (H, W), integrable normals; anisotropy as ``start``.
    confidence : (H, W) ndarray of float32
        Per-pixel Laplace confidence in [0, 1] (:meth:`_PixelProblem.confidence`).
    report : dict
        Settings, objective per round, the metals' share, the ambient field's range, time.
    """
    priors = PixelPriors() if priors is None else priors
    noise = Noise() if noise is None else noise
    started = time.perf_counter()
    rows, cols = start.shape
    n = rows * cols
    f0 = np.asarray(start.specular, np.float64).reshape(n, 3)
    colour = np.maximum(f0, 1e-6) / np.maximum(f0.max(axis=1, keepdims=True), 1e-6)
    normal = np.asarray(start.normal, np.float64).reshape(n, 3)
    nz = np.maximum(normal[:, 2], 1.0 / parameters.SLOPE_MAX)
    anchors = np.stack([np.zeros(n), np.log(np.maximum(f0.max(axis=1), 1e-4)),
                        roughness_logit(np.asarray(start.roughness, np.float64), eps=1e-3).ravel(),
                        np.clip(normal[:, 0] / nz, -parameters.SLOPE_MAX, parameters.SLOPE_MAX),
                        np.clip(normal[:, 1] / nz, -parameters.SLOPE_MAX, parameters.SLOPE_MAX)], axis=1)
    x = anchors.copy()
    fixed = None if not start.is_anisotropic else (np.asarray(start.anisotropy, np.float64).ravel(),
                                                   np.asarray(start.anisotropy_rotation, np.float64).ravel())
    log_total = np.log(np.maximum(np.asarray(start.diffuse, np.float64) + np.asarray(start.specular), 1e-6))
    outside = np.zeros(n, bool) if covered is None else ~np.asarray(covered, bool).ravel()
    transported_total = log_total.reshape(n, 3)[outside]
    image = np.asarray(flash, np.float64).reshape(n, 3)
    flat_points = np.asarray(points, np.float64).reshape(n, 3)
    observed = np.asarray(usable, np.float64).ravel()
    step = max(cols, (BLOCK_PIXELS // cols) * cols)
    blocks = [slice(i, min(i + step, n)) for i in range(0, n, step)]
    costs, done = [], 0
    confidence = np.zeros(n)
    allowed = np.ones(n, bool) if metal_allowed is None else np.asarray(metal_allowed, bool).ravel()
    colour[~allowed] = 1.0                                    # a dielectric reflects white
    metal = allowed & (f0.mean(axis=1) > np.asarray(start.diffuse, np.float64).reshape(n, 3).mean(axis=1))
    for round_ in range(int(rounds)):
        log_ambient = ambient_field(guide, log_total, usable if covered is None else usable & covered)
        target, brightness_sigma = guide_targets(guide, log_ambient, luminance_sigma=priors.brightness)
        target, brightness_sigma = target.reshape(n, 3), brightness_sigma.ravel()
        target[outside] = transported_total
        if round_ == 0:           # a transported metal takes the guide's colour, the colour of its F0
            colour[metal] = np.exp(target[metal] - target[metal].max(axis=1, keepdims=True))
        slope_anchor = anchors if round_ == 0 else x.copy()
        cost = 0.0
        for block in blocks:
            fixed_block = None if fixed is None else (fixed[0][block], fixed[1][block])
            problem = _PixelProblem(image[block], observed[block], flat_points[block], target[block], colour[block],
                                    metal[block], fixed_block, eye, light, model, metadata, noise)
            anchors_block = np.concatenate([anchors[block, :3], slope_anchor[block, 3:5]], axis=1)
            slope_sigma = priors.slope if round_ == 0 else priors.integrable
            weight, anchor = _prior(anchors_block, brightness_sigma[block], priors, slope_sigma, metal[block])
            fitted = problem.solve(x[block], weight, anchor, iterations if round_ == 0 else max(2, iterations // 2))
            if round_ == 0:
                fitted, colour[block], chosen = _metal_retry(problem, fitted, weight, anchor, iterations,
                                                             allowed[block])
                metal[np.arange(n)[block][chosen]] = True
                problem = problem.subset(slice(None), colour[block], metal[block])
                weight[chosen, 1:3] *= RETRY_LOOSEN
            x[block] = fitted
            cost += float(problem.cost(fitted, weight, anchor).sum())
            if round_ == int(rounds) - 1:
                nominal, _ = _prior(anchors_block, brightness_sigma[block], priors, slope_sigma, False)
                confidence[block] = problem.confidence(fitted, nominal)
            done += 1
            if progress is not None:
                progress(done / (len(blocks) * rounds))
        p, q = integrable_slopes(x[:, 3].reshape(rows, cols), x[:, 4].reshape(rows, cols),
                                 flat_beyond_px=flat_beyond_px)
        x[:, 3], x[:, 4] = p.ravel(), q.ravel()
        log_total = (target + x[:, :1]).reshape(rows, cols, 3)
        costs.append(round(float(cost), 2))
    shaped = lambda a: a.reshape((rows, cols) + a.shape[1:])
    total, specular = np.exp(log_total), shaped(np.exp(x[:, 1:2]) * colour)
    normal = np.concatenate([x[:, 3:5], np.ones((n, 1))], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    svbrdf = SVBRDF(diffuse=np.maximum(total - specular, 0.0), specular=specular,
                    roughness=shaped(roughness_from_logit(x[:, 2])), normal=shaped(normal),
                    anisotropy=start.anisotropy, anisotropy_rotation=start.anisotropy_rotation,
                    model=model, metadata=dict(metadata or {}))
    report = {"resolution": [rows, cols], "blocks": len(blocks), "rounds": int(rounds),
              "iterations": int(iterations), "objective_per_round": costs,
              "metal_fraction": round(float(metal.mean()), 4),
              "priors": priors.as_dict(),
              "ambient_log_range": [round(float(log_ambient.min()), 3), round(float(log_ambient.max()), 3)],
              "seconds": round(time.perf_counter() - started, 3)}
    return svbrdf, confidence.reshape(rows, cols).astype(np.float32), report
