"""Step 4: the final reflectance fit on the refined stack, and the confidence of its answer.

The refined tiles (step 3) are crisp and share the master tile's structure,
so the same Levenberg-Marquardt fit as step 2 (:mod:`server.twoshot._lm`),
started from step 2's solution and with looser smoothness priors, recovers
detail the initial fit smoothed away.

Confidence (the thesis, 7.1; :mod:`server.material.uncertainty`): per pixel,
the covariance of :func:`server.twoshot._lm.covariance`, i.e.
:func:`server.lm.block_covariance`: the inverse of the block of the pixel's
own data term and pointwise priors (the smoothness priors, which would make
every pixel look certain given its neighbours, are left out), scaled by the
pixel's reduced chi-square where that exceeds 1, propagated to the normal
angle, the relative diffuse and the roughness and summarised by
:func:`server.material.uncertainty.summary_confidence`. On the synthetic
brushed metals the photos leave ``log rho_d`` free (standard deviations of
9 to 30), which the relative diffuse measure weighs by the tiny diffuse.
"""

from __future__ import annotations

import typing

import numpy as np

from server.material import parameters
from server.material.microfacet import roughness_logit_slope
from server.material.uncertainty import diffuse_relative_std, normal_angle_std_deg, summary_confidence

from . import _lm
from .initial_fit import TileFit

__all__ = ["Confidence", "final_fit", "confidence"]


class Confidence(typing.NamedTuple):
    """Per-pixel uncertainty of a fitted tile (all (h, w) float32)."""

    confidence: np.ndarray
    normal_std_deg: np.ndarray
    diffuse_rel_std: np.ndarray
    roughness_std: np.ndarray
    chi2: float

    def summary(self):
        """JSON-ready medians and the chi-square."""
        return {"chi2": float(self.chi2), "median_confidence": float(np.median(self.confidence)),
                "median_normal_std_deg": float(np.median(self.normal_std_deg)),
                "median_diffuse_rel_std": float(np.median(self.diffuse_rel_std)),
                "median_roughness_std": float(np.median(self.roughness_std))}


def confidence(stack, theta, *, eye, light, model="ggx", metadata=None, priors=None, noise=None):
    """The Laplace-approximation uncertainty of a fitted tile (see the module docstring).

    Parameters
    ----------
    stack : Stack
        The observations the tile was fitted to.
    theta : (h, w, P) ndarray
        The fitted parameters.
    eye, light, model, metadata, priors, noise
        As for the fit.

    Returns
    -------
    Confidence
    """
    cov, chi2 = _lm.covariance(stack, theta, eye=eye, light=light, model=model, metadata=metadata, priors=priors,
                               noise=noise)
    groups = parameters.GROUPS
    cov_slope, cov_diffuse, cov_z = (cov[..., groups[g], groups[g]] for g in ("slope", "diffuse", "roughness"))
    normal_std = normal_angle_std_deg(theta[..., 7], theta[..., 8], cov_slope)
    diffuse_std = diffuse_relative_std(np.exp(theta[..., 0:3]), np.exp(theta[..., 3:6]), cov_diffuse)
    rough_std = roughness_logit_slope(theta[..., 6]) * np.sqrt(np.maximum(cov_z[..., 0, 0], 0.0))
    score = summary_confidence(normal_std, diffuse_std, rough_std)
    as32 = lambda a: np.asarray(a, np.float32)
    return Confidence(as32(score), as32(normal_std), as32(diffuse_std), as32(rough_std), float(chi2))


def final_fit(stack, initial, *, eye, light, model="ggx", metadata=None, priors=None, noise=None, iterations=6,
              progress=None):
    """Fit the refined stack starting from the initial fit (step 4).

    Parameters
    ----------
    stack : Stack
        The refined observations (:func:`server.twoshot.refine.refined_stack`).
    initial : TileFit
        Step 2's result (the start).
    eye, light, model, metadata, noise
        As for :func:`server.twoshot.initial_fit.initial_fit`.
    priors : server.twoshot._lm.Priors, optional
        Default: step 2's priors with smoothness sigmas doubled.
    iterations : int
        Levenberg-Marquardt iterations.
    progress : callable, optional
        ``progress(fraction)``.

    Returns
    -------
    fit : TileFit
    uncertainty : Confidence
    """
    if not isinstance(initial, TileFit):
        raise ValueError(f"initial must be a TileFit (from initial_fit), got {type(initial).__name__}")
    if tuple(stack.shape) != initial.theta.shape[:2]:
        raise ValueError(f"stack tiles are {stack.shape}, the initial fit is {initial.theta.shape[:2]}")
    priors = initial.priors.loosened(2.0) if priors is None else priors
    theta, report = _lm.levenberg_marquardt(stack, initial.theta, eye=eye, light=light, model=model,
                                            metadata=metadata, priors=priors, noise=noise, iterations=iterations,
                                            progress=progress)
    uncertainty = confidence(stack, theta, eye=eye, light=light, model=model, metadata=metadata, priors=priors,
                             noise=noise)
    fit = TileFit(parameters.decode(theta, model=model, metadata=metadata), theta,
                  {**report.as_dict(), "confidence": uncertainty.summary()}, priors)
    return fit, uncertainty
