"""The reflectance fit of steps 2 and 4: one Levenberg-Marquardt solve for the whole master tile.

Unknowns
--------
Per master-tile pixel, the unconstrained parameters of
:mod:`server.material.parameters` (log diffuse, log specular, roughness
logit, slopes and, for an anisotropic fit, the anisotropy vector),
pixel-major (index ``i * P + k``).

Objective
---------
.. math::

    E(\\theta) = \\sum_{t, i, k} \\rho\\!\\left(\\sqrt{v_{ti}}\\,
        \\frac{L_k(\\theta_i; x_{ti}) - o_{tik}}{\\sigma_0 + \\kappa o_{tik}}\\right)
      + \\tfrac12 \\lVert R\\theta - b \\rVert^2

with observations o (the stack), their weights v, the noise model
``sigma_0 + kappa o`` (sensor noise plus a relative part for JPEG,
mismatches and model error; :class:`server.material.uncertainty.Noise`), the Cauchy loss
``rho(e) = c**2 / 2 log(1 + e**2 / c**2)`` against false matches, and the
priors as sparse rows ``R`` (:func:`prior_system`): pointwise
``(theta_k - mu_k) / sigma_k``, specular chroma (differences of ``b``
between channels), smoothness ``(theta_k(j) - theta_k(i)) /
sigma_k`` between 4-neighbours, and the curl of the slope field over every
2 x 2 cell (``dq/dcol + dp/drow = 0`` for ``n ~ (-dh/dx, -dh/dy, 1)`` with
y up the image).

Every data residual depends on one pixel's parameters only, so this is the
block-sparse problem of :mod:`server.lm` (blocks = pixels, Cauchy loss,
prior rows ``R``), solved there with its global damping rule (the thesis,
eq. 3.37). Every iterate is projected onto the valid ranges and onto zero
mean slope (:func:`server.material.parameters.flatten_slopes`: the sample is flat).

Uncertainty (the thesis, 7.1): :func:`covariance` is the per-pixel Laplace
covariance of :func:`server.lm.block_covariance` (the pixel's own data and
pointwise priors; the smoothness coupling left out).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp

from server import lm
from server.material import render, render_jacobian
from server.material.microfacet import roughness_logit
from server.material.parameters import GROUPS, chain, decode, flatten_slopes, project
from server.material.uncertainty import Noise

_TILES_PER_PRODUCT = 5


@dataclasses.dataclass(frozen=True)
class Priors:
    """Prior standard deviations, in parameter units (:mod:`server.material.parameters`); None switches a term off.

    Attributes
    ----------
    pointwise : dict
        Group name -> (target, sigma): a weak pull of every pixel's
        parameters toward a plausible value.
    smoothness : dict
        Group name -> sigma of the difference between 4-neighbours.
    curl : float or None
        Sigma of the discrete curl of the slope field per 2 x 2 cell.
    specular_chroma : float or None
        Sigma of the differences of log specular between colour channels
        (dielectrics reflect white; metals need the data to say otherwise).
    scale : float
        Multiplies every prior's weight (1 / sigma**2); 0 switches all off.
    """

    pointwise: dict = dataclasses.field(default_factory=lambda: {
        "specular": (np.log(0.04), 1.0), "roughness": (0.0, 1.0), "slope": (0.0, 1.0), "anisotropy": (0.0, 0.5)})
    smoothness: dict = dataclasses.field(default_factory=lambda: {
        "diffuse": 0.3, "specular": 0.1, "roughness": 0.15, "slope": 0.08, "anisotropy": 0.2})
    curl: float | None = 0.03
    specular_chroma: float | None = 0.2
    scale: float = 1.0

    def __post_init__(self):
        for table in (self.pointwise, self.smoothness):
            unknown = set(table) - set(GROUPS)
            if unknown:
                raise ValueError(f"unknown prior groups {sorted(unknown)}; known: {sorted(GROUPS)}")
        if not self.scale >= 0:
            raise ValueError(f"prior scale must be non-negative, got {self.scale!r}")

    def scaled(self, factor):
        """The same priors with every weight multiplied by ``factor``."""
        return dataclasses.replace(self, scale=self.scale * factor)

    def loosened(self, smooth_factor):
        """Smoothness sigmas (and curl) multiplied by ``smooth_factor`` (weaker for > 1)."""
        return dataclasses.replace(self, smoothness={k: v * smooth_factor for k, v in self.smoothness.items()},
                                   curl=None if self.curl is None else self.curl * smooth_factor)

    def centred(self, *, specular=None, roughness=None):
        """The same priors with the pointwise specular and roughness targets moved to these values.

        Parameters
        ----------
        specular : float, optional
            F0 (the log is the target of every channel's ``b``).
        roughness : float, optional
            Perceptual roughness (its logit ``z`` is the target).
        """
        table = dict(self.pointwise)
        if specular is not None and "specular" in table:
            table["specular"] = (float(np.log(specular)), table["specular"][1])
        if roughness is not None and "roughness" in table:
            table["roughness"] = (float(roughness_logit(roughness, eps=1e-3)), table["roughness"][1])
        return dataclasses.replace(self, pointwise=table)

    def as_dict(self):
        return {"pointwise": {k: [float(v[0]), float(v[1])] for k, v in self.pointwise.items()},
                "smoothness": {k: float(v) for k, v in self.smoothness.items()},
                "curl": self.curl, "specular_chroma": self.specular_chroma, "scale": self.scale}


def prior_system(shape, n, priors):
    """Sparse prior rows: ``R`` (rows x h*w*n, CSR) and targets ``b`` with residual ``R theta - b``."""
    h, w = shape
    idx = np.arange(h * w).reshape(h, w) * n
    rows, cols, vals, targets = [], [], [], []
    count = 0

    def add(entries, target):
        nonlocal count
        m = entries[0][0].size
        r = np.arange(count, count + m)
        for col, val in entries:
            rows.append(r)
            cols.append(col.ravel())
            vals.append(np.broadcast_to(val, (m,)).ravel())
        targets.append(np.broadcast_to(target, (m,)).astype(np.float64))
        count += m

    if priors.scale > 0:
        root = np.sqrt(priors.scale)
        for group, (target, sigma) in priors.pointwise.items():
            for k in range(GROUPS[group].start, min(GROUPS[group].stop, n)):
                add([(idx + k, root / sigma)], root * target / sigma)
        for group, sigma in priors.smoothness.items():
            for k in range(GROUPS[group].start, min(GROUPS[group].stop, n)):
                g = root / sigma
                add([(idx[:, 1:] + k, g), (idx[:, :-1] + k, -g)], 0.0)
                add([(idx[1:, :] + k, g), (idx[:-1, :] + k, -g)], 0.0)
        if priors.specular_chroma is not None:
            g = root / priors.specular_chroma
            add([(idx + 3, g), (idx + 4, -g)], 0.0)
            add([(idx + 4, g), (idx + 5, -g)], 0.0)
        if priors.curl is not None:
            g = 0.5 * root / priors.curl
            p, q = 7, 8
            a, b_, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
            # dq/dcol + dp/drow over the cell (top-left a, top-right b, bottom-left c, bottom-right d)
            add([(b_ + q, g), (a + q, -g), (d + q, g), (c + q, -g),
                 (c + p, g), (a + p, -g), (d + p, g), (b_ + p, -g)], 0.0)
    size = h * w * n
    if not count:
        return sp.csr_matrix((0, size)), np.zeros(0)
    matrix = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(count, size))
    return matrix, np.concatenate(targets)


@dataclasses.dataclass
class Report:
    """What a fit did."""

    iterations: int
    accepted: int
    cost: list
    mu: float
    seconds: float
    cg_iterations: list

    def as_dict(self):
        return {"iterations": self.iterations, "accepted_steps": self.accepted,
                "cost_start": self.cost[0], "cost_end": self.cost[-1], "cost": [round(c, 4) for c in self.cost],
                "final_damping": self.mu, "seconds": round(self.seconds, 3), "cg_iterations": self.cg_iterations}


class _Problem:
    """The data term of one fit as residual blocks for :func:`server.lm.levenberg_marquardt`."""

    def __init__(self, stack, eye, light, model, metadata, noise, shape):
        self.stack, self.eye, self.light = stack, np.asarray(eye, np.float64), light
        self.model, self.metadata, self.shape = model, dict(metadata or {}), tuple(shape)
        values = stack.values.astype(np.float64)
        self.values = values
        self.scale = np.sqrt(stack.weights.astype(np.float64))[..., None] / (noise.sigma0 + noise.kappa * np.maximum(values, 0.0))

    def residuals(self, x, jacobian):
        """Pieces ``(index, e, J)``: all pixels, 3 residuals per tile, tiles batched in groups."""
        h, w = self.shape
        n = x.shape[1]
        theta = x.reshape(h, w, n)
        svbrdf = decode(theta, model=self.model, metadata=self.metadata)
        step = _TILES_PER_PRODUCT if jacobian else 1
        for start in range(0, self.stack.n_tiles, step):
            es, js = [], []
            for t in range(start, min(start + step, self.stack.n_tiles)):
                points, s = self.stack.points[t], self.scale[t]
                if jacobian:
                    rad, jac = render_jacobian(svbrdf, points, self.eye, self.light, dtype=np.float64)
                    js.append((chain(theta, jac) * s[..., None]).reshape(h * w, 3, n))
                else:
                    rad = render(svbrdf, points, self.eye, self.light, dtype=np.float64)
                es.append(((rad - self.values[t]) * s).reshape(h * w, 3))
            # one batched product per group of tiles: (N, P, 3G) @ (N, 3G, P)
            yield slice(None), np.concatenate(es, axis=1), np.concatenate(js, axis=1) if jacobian else None


def _loss(noise):
    return ("linear", 1.0) if noise.cauchy is None else ("cauchy", noise.cauchy)


def levenberg_marquardt(stack, theta, *, eye, light, model="ggx", metadata=None, priors=None, noise=None,
                        iterations=10, tolerance=1e-4, progress=None):
    """Minimise the objective of the module docstring from ``theta`` (h, w, P).

    Parameters
    ----------
    stack : server.twoshot.transport.Stack
        Observations (T, h, w).
    theta : (h, w, P) ndarray
        Start (see :func:`encode`).
    eye : (3,) array_like
        Camera position.
    light : PointLight
        The flash.
    model : str
        BRDF model of the renderer.
    metadata : dict, optional
        SVBRDF metadata (``model_a_exponent``).
    priors : Priors, optional
    noise : Noise, optional
    iterations : int
        Most Jacobian evaluations.
    tolerance : float
        Stop when an accepted step lowers the cost by less than this fraction.
    progress : callable, optional
        ``progress(fraction)`` after each iteration.

    Returns
    -------
    theta : (h, w, P) ndarray
    report : Report
    """
    started = time.perf_counter()
    priors = Priors() if priors is None else priors
    noise = Noise() if noise is None else noise
    h, w, n = np.shape(theta)
    problem = _Problem(stack, eye, light, model, metadata, noise, (h, w))
    matrix, target = prior_system((h, w), n, priors)
    loss, loss_scale = _loss(noise)

    def feasible(x):
        return flatten_slopes(project(x.reshape(h, w, n))).reshape(h * w, n)

    def callback(done, cost, accepted):
        if progress is not None:
            progress(done / iterations)

    result = lm.levenberg_marquardt(problem.residuals, np.reshape(theta, (h * w, n)), prior=matrix,
                                    prior_target=target, loss=loss, loss_scale=loss_scale, damping="global",
                                    project=feasible, max_iter=int(iterations), tol=tolerance, cg_maxiter=30,
                                    cg_rtol=1e-2, callback=callback)
    report = Report(result.iterations, result.accepted, result.cost, result.damping,
                    time.perf_counter() - started, result.cg_iterations)
    return result.x.reshape(h, w, n), report


def covariance(stack, theta, *, eye, light, model="ggx", metadata=None, priors=None, noise=None):
    """Per-pixel Laplace covariances of the parameters at ``theta`` (:func:`server.lm.block_covariance`).

    Each pixel's precision is its own data term plus its pointwise and
    specular-chroma priors (the prior rows touching it alone); the
    smoothness and curl priors are left out (see :mod:`server.lm`), so the
    covariance says how well the photo alone pins the pixel down.

    Returns
    -------
    covariance : (h, w, P, P) ndarray
        Scaled by the pixel's reduced chi-square where it exceeds 1.
    chi2 : float
        Twice the data cost over the degrees of freedom of the whole tile
        (about 1 when the noise model is right).
    """
    priors = Priors() if priors is None else priors
    noise = Noise() if noise is None else noise
    h, w, n = theta.shape
    problem = _Problem(stack, eye, light, model, metadata, noise, (h, w))
    matrix, _ = prior_system((h, w), n, priors)
    loss, loss_scale = _loss(noise)
    cov, _, data_cost = lm.block_covariance(problem.residuals, np.reshape(theta, (h * w, n)), prior=matrix,
                                            loss=loss, loss_scale=loss_scale)
    used = max(float(np.count_nonzero(stack.weights)) * 3.0 - h * w * n, 1.0)
    return cov.reshape(h, w, n, n), 2.0 * float(data_cost.sum()) / used
