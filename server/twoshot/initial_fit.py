"""Step 2: the initial reflectance fit of the master tile from the transported observations.

Every master-tile pixel has one observation per tile, each with its own light
and view direction (:class:`server.twoshot.transport.Stack`). The fit
(:mod:`server.twoshot._lm`) is one Levenberg-Marquardt solve over the whole
tile with pointwise, smoothness and curl priors; the data is noisy (false and
approximate matches), so the priors let pixels share it and the result is
smooth and low in contrast, which step 3 repairs.

Start (:func:`initial_guess`): flat normals, no anisotropy, one roughness for
the whole tile chosen from :data:`ROUGHNESS_GRID` by the best per-pixel linear
fit on a subsample, one specular F0 colour (the median of those fits), and
the per-pixel diffuse albedo that best explains the observations given them.
Radiance is affine in the albedos for fixed roughness and normal,
``o = rho_d D + F0 S + C`` (``D``, ``S``, ``C`` renderings of unit diffuse,
unit specular and the Fresnel offset), so each of these fits is a tiny
weighted least-squares problem per pixel.

Examples
--------
See :func:`server.twoshot.fit`; the tests in ``tests/twoshot`` fit synthetic stacks.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.material import BRDF_MODELS, SVBRDF, parameters, render
from server.material.uncertainty import Noise

from . import _lm

__all__ = ["TileFit", "ROUGHNESS_GRID", "initial_guess", "initial_fit", "render_stack"]

ROUGHNESS_GRID = (0.1, 0.15, 0.22, 0.3, 0.4, 0.55, 0.75)
"""Candidate tile roughnesses of the start."""


@dataclasses.dataclass
class TileFit:
    """A fitted master tile.

    Attributes
    ----------
    svbrdf : SVBRDF
        The tile's maps.
    theta : (h, w, P) ndarray
        The fit's parameters (:mod:`server.twoshot._lm`).
    report : dict
        Iterations, cost history, timings, settings.
    priors : server.twoshot._lm.Priors
        The priors of the fit (pointwise targets centred on the start).
    """

    svbrdf: SVBRDF
    theta: np.ndarray
    report: dict
    priors: _lm.Priors

    @property
    def anisotropic(self):
        return self.theta.shape[-1] == parameters.n_params(True)


def check_model(model):
    """Raise ValueError for an unknown BRDF model name."""
    if model not in BRDF_MODELS:
        raise ValueError(f"model must be one of {sorted(BRDF_MODELS)}, got {model!r}")


def render_stack(svbrdf, points, eye, light, *, model=None):
    """Radiance (T, h, w, 3) of one tile's maps at each observation's position."""
    return np.stack([render(svbrdf, p, eye, light, model=model) for p in points])


def _affine_parts(shape, points, eye, light, roughness, model, metadata):
    """Renderings (T, h, w) of the flash on unit diffuse (D), unit specular (S) and the Fresnel offset (C)."""
    def constant(diffuse, specular):
        m = SVBRDF.constant(shape, diffuse=diffuse, specular=specular, roughness=roughness, model=model)
        return m.replace(metadata=dict(metadata or {}))

    c = np.stack([render(constant(0.0, 0.0), p, eye, light, dtype=np.float64)[..., 0] for p in points])
    d = np.stack([render(constant(1.0, 0.0), p, eye, light, dtype=np.float64)[..., 0] for p in points]) - c
    s = np.stack([render(constant(0.0, 1.0), p, eye, light, dtype=np.float64)[..., 0] for p in points]) - c
    return d, s, c


def _weighted_fit(values, weights, d, s, c):
    """Per pixel and channel least squares of ``values = x D + y S + C`` over tiles; x >= 0, y in [0, 1].

    values (T, h, w, 3), weights (T, h, w, 3), d/s/c (T, h, w). Returns x, y (h, w, 3) and the cost.
    """
    y_ = values - c[..., None]
    dd = np.sum(weights * (d * d)[..., None], axis=0)
    ss = np.sum(weights * (s * s)[..., None], axis=0)
    ds = np.sum(weights * (d * s)[..., None], axis=0)
    dy = np.sum(weights * d[..., None] * y_, axis=0)
    sy = np.sum(weights * s[..., None] * y_, axis=0)
    det = dd * ss - ds * ds
    ok = det > 1e-12 * np.maximum(dd * ss, 1e-300)
    y = np.clip(np.where(ok, (dd * sy - ds * dy) / np.where(ok, det, 1.0), 0.0), 0.0, 1.0)
    x = np.maximum((dy - ds * y) / np.maximum(dd, 1e-300), 0.0)
    resid = values - (x[None] * d[..., None] + y[None] * s[..., None] + c[..., None])
    return x, y, float(np.sum(weights * resid * resid))


def initial_guess(stack, *, eye, light, model="ggx", metadata=None, anisotropic=True, noise=None, sample=4):
    """The start of the initial fit (see the module docstring).

    Parameters
    ----------
    stack : Stack
        Observations (T, h, w).
    eye, light
        Camera position and flash.
    model : str
        BRDF model.
    metadata : dict, optional
        SVBRDF metadata (``model_a_exponent``).
    anisotropic : bool
        Parameter layout with anisotropy.
    noise : server.material.uncertainty.Noise, optional
        Weights of the least-squares fits.
    sample : int
        Pixel step of the subsample on which the roughness is chosen.

    Returns
    -------
    theta : (h, w, P) ndarray
    info : dict
        The chosen roughness and F0.
    """
    noise = Noise() if noise is None else noise
    values = stack.values.astype(np.float64)
    weights = (stack.weights[..., None] / (noise.sigma0 + noise.kappa * np.maximum(values, 0.0)) ** 2)
    sub = (slice(None), slice(None, None, sample), slice(None, None, sample))
    sub_shape = stack.values[sub].shape[1:3]
    best = None
    for roughness in ROUGHNESS_GRID:
        d, s, c = _affine_parts(sub_shape, stack.points[sub], eye, light, roughness, model, metadata)
        _, y, cost = _weighted_fit(values[sub], weights[sub], d, s, c)
        if best is None or cost < best[0]:
            best = (cost, roughness, y)
    _, roughness, y = best
    f0 = np.clip(np.median(y.reshape(-1, 3), axis=0), 0.01, 1.0)
    d, s, c = _affine_parts(stack.shape, stack.points, eye, light, roughness, model, metadata)
    y_ = values - (c[..., None] + f0 * s[..., None])
    diffuse = np.sum(weights * d[..., None] * y_, axis=0) / np.maximum(np.sum(weights * (d * d)[..., None], axis=0), 1e-300)
    diffuse = np.clip(diffuse, 1e-3, 1.5)
    h, w = stack.shape
    theta = parameters.encode(diffuse, np.broadcast_to(f0, (h, w, 3)), np.full((h, w), roughness),
                              anisotropy=np.full((h, w), 0.05) if anisotropic else None, anisotropic=anisotropic)
    return theta, {"roughness": float(roughness), "specular": [float(v) for v in f0]}


def initial_fit(stack, *, eye, light, model="ggx", anisotropic=True, metadata=None, priors=None, noise=None,
                iterations=10, progress=None):
    """Fit the master tile to the transported observations (step 2).

    Parameters
    ----------
    stack : Stack
        The forward transport's observations.
    eye : (3,) array_like
        Camera position (working camera).
    light : PointLight
        The flash.
    model : {"ggx", "model_a", "blinn_phong"}
        BRDF model (anisotropic GGX is the default; ``model_a`` is
        Publication II's lobe).
    anisotropic : bool
        Fit anisotropy strength and direction (ignored by isotropic models).
    metadata : dict, optional
        SVBRDF metadata, e.g. ``{"model_a_exponent": 2.0}``.
    priors : server.twoshot._lm.Priors, optional
        Their pointwise specular and roughness targets are moved to the
        start's tile-wide values (:meth:`~server.twoshot._lm.Priors.centred`),
        so pixels the data says little about stay near the tile's typical
        values rather than at a fixed guess.
    noise : server.material.uncertainty.Noise, optional
    iterations : int
        Levenberg-Marquardt iterations.
    progress : callable, optional
        ``progress(fraction)``.

    Returns
    -------
    TileFit
    """
    check_model(model)
    anisotropic = bool(anisotropic) and BRDF_MODELS[model].ANISOTROPIC
    theta, start = initial_guess(stack, eye=eye, light=light, model=model, metadata=metadata,
                                 anisotropic=anisotropic, noise=noise)
    priors = (_lm.Priors() if priors is None else priors).centred(
        specular=float(np.mean(start["specular"])), roughness=start["roughness"])
    theta, report = _lm.levenberg_marquardt(stack, theta, eye=eye, light=light, model=model, metadata=metadata,
                                            priors=priors, noise=noise, iterations=iterations, progress=progress)
    svbrdf = parameters.decode(theta, model=model, metadata=metadata)
    return TileFit(svbrdf, theta, {"start": start, **report.as_dict()}, priors)
