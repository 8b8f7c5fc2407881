"""Step 6 (beyond the paper): the photometric refinement, per pixel, at the photo's own resolution.

Reverse transport (step 5) gives every pixel the master tile's answer for the
place it resembles; it knows nothing of that pixel's own observation. This
step fits full-size maps to both photos, pixel by pixel, with the
transported maps as the start and the prior.

**The guide** is the diffuse albedo times a smooth ambient irradiance field,
``g_k(x) = rho_d,k(x) E_k(x)``, so ``t = log g - log E`` is the log albedo
the guide says. Its chromaticity pins the diffuse colour per pixel: the
diffuse is ``rho_d,k = exp(t_k + u)`` with one unknown brightness u per
pixel. ``log E`` is unknown but smooth: the normalised-convolution low-pass
(:data:`AMBIENT_SIGMA` of the frame) of ``log g - log rho_d`` with the current
diffuse (:func:`ambient_field`), alternated with the fit.

**Unknowns** per pixel (unconstrained): ``u``, log specular ``b`` (RGB),
roughness logit ``z`` and slopes ``(p, q)`` (normal ``~ (p, q, 1)``), as in
:mod:`server.twoshot._lm`; anisotropy stays the transported one.

**Objective**, per pixel x:

.. math::

    E_x = \\sum_k \\rho\\!\\left(\\frac{L_k(\\theta_x; x) - I_k(x)}{\\sigma_0 + \\kappa I_k(x)}\\right)
        + \\tfrac12\\Big[\\frac{u^2}{\\sigma_u(x)^2}
        + \\sum_g \\frac{\\lVert\\theta_{x,g} - \\theta^0_{x,g}\\rVert^2}{\\sigma_g^2}\\Big]

with the flash photo I rendered with the exact near-field geometry of the
pixel (its own surface point, the eye, the fitted flash of
:mod:`server.twoshot.flash`), the Cauchy loss rho, the transported
parameters theta^0 as anchors (sigmas :class:`PixelPriors`), and the
brightness sigma ``sigma_u`` widened where the guide is dark and noisy
(:func:`guide_targets`). Every pixel's problem is its own (P = 7), so
:func:`server.lm.levenberg_marquardt` with per-block damping solves each
step exactly (the block-Jacobi preconditioner is the inverse).

**Normals come from a height field.** After each round the slope field is
projected onto the nearest integrable one (:func:`integrable_slopes`, the
Frankot-Chellappa projection of the mirrored field); the next round is
anchored to the projection (:attr:`PixelPriors.integrable`), and the
answer is projected once more, so the normal map is the normal of a surface.

The photo is processed in blocks of :data:`BLOCK_PIXELS` (memory: the
per-pixel Gauss-Newton blocks), which the per-pixel problem allows without
overlap.
"""

from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np
import scipy.fft
import scipy.sparse as sp

from server import lm
from server.material import SVBRDF, render, render_jacobian
from server.material.microfacet import roughness_from_logit, roughness_logit_slope

from . import _lm

__all__ = ["PixelPriors", "ambient_field", "guide_targets", "integrable_slopes", "photometric_refine"]

BLOCK_PIXELS = 262_144
"""Pixels solved at a time (whole rows)."""
AMBIENT_SIGMA = 1.0 / 8.0
"""Gaussian sigma of the ambient irradiance field, as a fraction of the photo's long side."""
N_PARAMS = 7
"""Unknowns per pixel: u, b (3), z, p, q."""


@dataclasses.dataclass(frozen=True)
class PixelPriors:
    """Prior standard deviations of the refinement, in parameter units.

    Attributes
    ----------
    brightness : float
        Of u, the diffuse brightness about the guide's (log units).
    specular, roughness, slope : float
        Of the pull of log specular, the roughness logit and the slopes
        toward the transported maps.
    integrable : float
        Of the slopes about their integrable projection, in the rounds after the first.
    """

    brightness: float = 0.15
    specular: float = 0.3
    roughness: float = 0.4
    slope: float = 0.3
    integrable: float = 0.05

    def as_dict(self):
        return dataclasses.asdict(self)


def ambient_field(guide, log_diffuse, weight, *, sigma_fraction=AMBIENT_SIGMA):
    """Log ambient irradiance ``log E`` (H, W, 3): the smooth part of ``log g - log rho_d``.

    Parameters
    ----------
    guide : (H, W, 3) ndarray
        The aligned no-flash photo (linear).
    log_diffuse : (H, W, 3) ndarray
        Current log diffuse albedo.
    weight : (H, W) ndarray
        Trust of each pixel (0 = unused).
    sigma_fraction : float
        Gaussian sigma as a fraction of the long side.

    Returns
    -------
    (H, W, 3) ndarray of float64
        Normalised convolution of the log ratio, computed on a copy of 64 px
        on the long side and resized back (the field is smooth by design).
    """
    rows, cols = guide.shape[:2]
    factor = min(1.0, 64.0 / max(rows, cols))
    size = (max(2, round(cols * factor)), max(2, round(rows * factor)))
    ratio = np.log(np.maximum(guide, 1e-6)) - log_diffuse
    w = np.asarray(weight, np.float64) * np.all(guide > 1e-6, axis=-1)
    small_w = cv2.resize(w, size, interpolation=cv2.INTER_AREA)
    small = cv2.resize(ratio * w[..., None], size, interpolation=cv2.INTER_AREA)
    sigma = sigma_fraction * max(size)
    blur = lambda a: cv2.GaussianBlur(a, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    field = blur(small) / np.maximum(blur(small_w), 1e-9)[..., None]
    return cv2.resize(field, (cols, rows), interpolation=cv2.INTER_LINEAR).astype(np.float64)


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


def integrable_slopes(p, q):
    """The integrable slope field nearest ``(p, q)`` (least squares), via a height field.

    Slopes are those of :mod:`server.twoshot._lm`: the normal is ``~ (p, q, 1)``
    with ``p = -dh/dcol`` and ``q = dh/drow`` (y up the image) for a height h
    in pixel units. The field is mirrored to twice its size (even extension of
    h, so no seam at the borders), and in the Fourier domain the gradient is
    projected onto its curl-free part ``k (k . G) / |k|**2`` (Frankot and
    Chellappa 1988); the mean slope is kept.

    Returns
    -------
    p, q : (H, W) ndarray of float64
    """
    gx, gy = -np.asarray(p, np.float64), np.asarray(q, np.float64)      # dh/dcol, dh/drow
    rows, cols = gx.shape
    # even extension of h: dh/dcol is odd across a column mirror, even across a row mirror
    ex = np.block([[gx, -gx[:, ::-1]], [gx[::-1], -gx[::-1, ::-1]]])
    ey = np.block([[gy, gy[:, ::-1]], [-gy[::-1], -gy[::-1, ::-1]]])
    fx, fy = scipy.fft.fft2(ex), scipy.fft.fft2(ey)
    kx = 2j * np.pi * scipy.fft.fftfreq(2 * cols)[None, :]
    ky = 2j * np.pi * scipy.fft.fftfreq(2 * rows)[:, None]
    k2 = np.abs(kx) ** 2 + np.abs(ky) ** 2
    k2[0, 0] = 1.0
    h = (np.conj(kx) * fx + np.conj(ky) * fy) / k2
    h[0, 0] = 0.0
    hx = np.real(scipy.fft.ifft2(kx * h))[:rows, :cols] + gx.mean()
    hy = np.real(scipy.fft.ifft2(ky * h))[:rows, :cols] + gy.mean()
    return -hx, hy



class _PixelProblem:
    """The data term of one block of pixels as residual blocks for :func:`server.lm.levenberg_marquardt`."""

    def __init__(self, image, usable, points, target, fixed, eye, light, model, metadata, noise):
        self.image = np.asarray(image, np.float64)
        self.points, self.target, self.fixed = points, target, fixed
        self.eye, self.light, self.model, self.metadata = np.asarray(eye, np.float64), light, model, metadata
        self.scale = usable[:, None] / (noise.sigma0 + noise.kappa * np.maximum(self.image, 0.0))

    def svbrdf(self, x):
        """The block's maps (as an N x 1 image) at parameters ``x`` (N, 7)."""
        n = x.shape[0]
        normal = np.concatenate([x[:, 5:7], np.ones((n, 1))], axis=1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        shaped = lambda a: a.reshape((n, 1) + a.shape[1:])
        return SVBRDF(diffuse=shaped(np.exp(self.target + x[:, :1])), specular=shaped(np.exp(x[:, 1:4])),
                      roughness=shaped(roughness_from_logit(x[:, 4])), normal=shaped(normal),
                      anisotropy=None if self.fixed is None else shaped(self.fixed[0]),
                      anisotropy_rotation=None if self.fixed is None else shaped(self.fixed[1]),
                      model=self.model, metadata=self.metadata)

    def residuals(self, x, jacobian):
        maps = self.svbrdf(x)
        points = self.points[:, None]
        if not jacobian:
            rad = render(maps, points, self.eye, self.light, dtype=np.float64)[:, 0]
            yield slice(None), (rad - self.image) * self.scale, None
            return
        rad, jac = render_jacobian(maps, points, self.eye, self.light, dtype=np.float64)
        rad, jac = rad[:, 0], {k: v[:, 0] for k, v in jac.items()}
        j = np.empty((x.shape[0], 3, N_PARAMS))
        diffuse, specular = maps.diffuse[:, 0].astype(np.float64), maps.specular[:, 0].astype(np.float64)
        j[:, :, 0] = np.einsum("nkc,nc->nk", jac["diffuse"], diffuse)
        j[:, :, 1:4] = jac["specular"] * specular[:, None, :]
        j[:, :, 4] = jac["roughness"][..., 0] * roughness_logit_slope(x[:, 4])[:, None]
        norm = np.sqrt(1.0 + x[:, 5] ** 2 + x[:, 6] ** 2)
        j[:, :, 5:7] = jac["normal"][..., 0:2] / norm[:, None, None]
        yield slice(None), (rad - self.image) * self.scale, j * self.scale[..., None]


def _anchor_prior(x0, brightness_sigma, priors, slope_sigma):
    """Unary prior rows ``(R, b)``: u toward 0, the rest toward the anchors ``x0`` (N, 7)."""
    n = x0.shape[0]
    sigma = np.empty((n, N_PARAMS))
    sigma[:, 0] = brightness_sigma
    sigma[:, 1:4] = priors.specular
    sigma[:, 4] = priors.roughness
    sigma[:, 5:7] = slope_sigma
    weight = (1.0 / sigma).ravel()
    size = n * N_PARAMS
    target = x0.copy()
    target[:, 0] = 0.0
    return sp.diags(weight, format="csr", shape=(size, size)), weight * target.ravel()


def _project(x):
    x[:, 1:4] = np.clip(x[:, 1:4], *_lm.LOG_SPECULAR_RANGE)
    x[:, 4] = np.clip(x[:, 4], *_lm.Z_RANGE)
    x[:, 5:7] = np.clip(x[:, 5:7], -_lm.SLOPE_MAX, _lm.SLOPE_MAX)
    x[:, 0] = np.clip(x[:, 0], -8.0, 8.0)
    return x


def photometric_refine(flash, guide, start, *, points, eye, light, usable, model="ggx", metadata=None,
                       priors=None, noise=None, iterations=6, rounds=2, progress=None):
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
    model, metadata
        BRDF model of the fit.
    priors : PixelPriors, optional
    noise : server.twoshot._lm.Noise, optional
    iterations : int
        Levenberg-Marquardt iterations per round.
    rounds : int
        Alternations of the ambient field, the fit and the height projection (>= 1).
    progress : callable, optional
        ``progress(fraction)``.

    Returns
    -------
    svbrdf : SVBRDF
        The refined maps (H, W), integrable normals; anisotropy as ``start``.
    report : dict
        Settings, cost per round, the ambient field's range, time.
    """
    priors = PixelPriors() if priors is None else priors
    noise = _lm.Noise() if noise is None else noise
    started = time.perf_counter()
    rows, cols = start.shape
    theta0 = _lm.encode_svbrdf(start, anisotropic=False)
    anchors = np.concatenate([np.zeros((rows, cols, 1)), theta0[..., 3:9]], axis=-1).reshape(-1, N_PARAMS)
    x = anchors.copy()
    fixed = None if not start.is_anisotropic else (np.asarray(start.anisotropy, np.float64).ravel(),
                                                   np.asarray(start.anisotropy_rotation, np.float64).ravel())
    log_diffuse = theta0[..., 0:3]
    image = np.asarray(flash, np.float64).reshape(-1, 3)
    flat_points = np.asarray(points, np.float64).reshape(-1, 3)
    weight = np.asarray(usable, np.float64).ravel()
    step = max(cols, (BLOCK_PIXELS // cols) * cols)
    blocks = [slice(i, min(i + step, rows * cols)) for i in range(0, rows * cols, step)]
    costs, done = [], 0
    for round_ in range(int(rounds)):
        log_ambient = ambient_field(guide, log_diffuse, usable)
        target, brightness_sigma = guide_targets(guide, log_ambient, luminance_sigma=priors.brightness)
        target, brightness_sigma = target.reshape(-1, 3), brightness_sigma.ravel()
        slope_anchor = anchors if round_ == 0 else x
        cost = 0.0
        for block in blocks:
            fixed_block = None if fixed is None else (fixed[0][block], fixed[1][block])
            problem = _PixelProblem(image[block], weight[block], flat_points[block], target[block], fixed_block,
                                    eye, light, model, metadata, noise)
            x0 = np.concatenate([anchors[block, :5], slope_anchor[block, 5:7]], axis=1)
            prior, prior_target = _anchor_prior(x0, brightness_sigma[block], priors,
                                                priors.slope if round_ == 0 else priors.integrable)
            result = lm.levenberg_marquardt(problem.residuals, x[block], prior=prior, prior_target=prior_target,
                                            loss="cauchy" if noise.cauchy else "linear",
                                            loss_scale=noise.cauchy or 1.0, damping="per_block", project=_project,
                                            max_iter=int(iterations), tol=1e-4, cg_maxiter=2, cg_rtol=1e-6)
            x[block] = result.x
            cost += result.cost[-1]
            done += 1
            if progress is not None:
                progress(done / (len(blocks) * rounds))
        p, q = integrable_slopes(x[:, 5].reshape(rows, cols), x[:, 6].reshape(rows, cols))
        x[:, 5], x[:, 6] = p.ravel(), q.ravel()
        log_diffuse = (target + x[:, :1]).reshape(rows, cols, 3)
        costs.append(round(float(cost), 2))
    normal = np.concatenate([x[:, 5:7], np.ones((rows * cols, 1))], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    shaped = lambda a: a.reshape((rows, cols) + a.shape[1:])
    svbrdf = SVBRDF(diffuse=np.exp(np.clip(log_diffuse, *_lm.LOG_DIFFUSE_RANGE)),
                    specular=shaped(np.exp(x[:, 1:4])), roughness=shaped(roughness_from_logit(x[:, 4])),
                    normal=shaped(normal), anisotropy=start.anisotropy, anisotropy_rotation=start.anisotropy_rotation,
                    model=model, metadata=dict(metadata or {}))
    report = {"resolution": [rows, cols], "blocks": len(blocks), "rounds": int(rounds),
              "iterations": int(iterations), "cost_per_round": costs, "priors": priors.as_dict(),
              "ambient_log_range": [round(float(log_ambient.min()), 3), round(float(log_ambient.max()), 3)],
              "seconds": round(time.perf_counter() - started, 3)}
    return svbrdf, report
