"""Step 4: the final reflectance fit on the refined stack, and the confidence of its answer.

The refined tiles (step 3) are crisp and share the master tile's structure,
so the same Levenberg-Marquardt fit as step 2 (:mod:`server.twoshot._lm`),
started from step 2's solution and with looser smoothness priors, recovers
detail the initial fit smoothed away.

Confidence (the thesis, 7.1): the objective is a negative log posterior, and
its Gauss-Newton matrix at the optimum is the precision of a Laplace
(Gaussian) approximation. Per pixel we take the covariance of
:func:`server.twoshot._lm.covariance`, i.e. :func:`server.lm.block_covariance`:
the inverse of the block of the pixel's own data term and pointwise priors
(the smoothness priors, which would make every pixel look certain given its
neighbours, are left out), scaled by the pixel's reduced chi-square where
that exceeds 1. Its diagonal sub-blocks are the marginal covariances of each
quantity (their trade-offs with the pixel's other parameters included),
propagated to the quantities a user sees:

- normal angle standard deviation (degrees), through ``n = (p, q, 1) / |.|``;
- diffuse albedo standard deviation relative to the pixel's whole albedo,
  ``sqrt(mean_c rho_d,c^2 var(log rho_d,c)) / (mean rho_d + mean F0)``: for
  a dielectric (F0 ~ 0.04) about the relative error of ``rho_d``; for a metal,
  whose residual diffuse is a few thousandths beside F0 ~ 0.9, the photos
  leave ``log rho_d`` free (standard deviations of 9 to 30 on the synthetic
  brushed metals), yet the pixel's appearance hardly depends on it;
- roughness standard deviation.

and summarised as

.. math:: c = \\exp\\!\\Big(-\\tfrac12 \\sum_k (\\sigma_k / \\tau_k)^2\\Big)

with tolerances :data:`TOLERANCES` (10 degrees, 20 %, 0.2): c is about 1 where
the data pins the answer down, and falls toward 0 where it is a guess
(pixels seen only away from the highlight, or fed by poor matches).
"""

from __future__ import annotations

import typing

import numpy as np

from server.material.microfacet import roughness_logit_slope

from . import _lm
from .initial_fit import TileFit

__all__ = ["TOLERANCES", "Confidence", "final_fit", "confidence", "normal_angle_std_deg", "summary_confidence"]

TOLERANCES = {"normal_deg": 10.0, "diffuse_rel": 0.2, "roughness": 0.2}
"""Standard deviations at which each quantity counts one unit against the confidence."""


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


def normal_angle_std_deg(p, q, cov_slope):
    """Standard deviation (degrees) of the normal ``(p, q, 1) / |.|`` for slope covariances (..., 2, 2)."""
    m = np.stack([p, q, np.ones_like(p)], axis=-1)
    norm = np.linalg.norm(m, axis=-1, keepdims=True)
    unit = m / norm
    jac = (np.eye(3) - unit[..., :, None] * unit[..., None, :])[..., :, :2] / norm[..., None]   # dn/d(p, q)
    cov_n = jac @ cov_slope @ np.swapaxes(jac, -1, -2)
    return np.degrees(np.sqrt(np.maximum(np.trace(cov_n, axis1=-2, axis2=-1), 0.0)))


def summary_confidence(normal_std_deg, diffuse_rel_std, roughness_std):
    """``exp(-1/2 sum (sigma_k / tau_k)**2)`` with :data:`TOLERANCES` (the module docstring)."""
    return np.exp(-0.5 * ((normal_std_deg / TOLERANCES["normal_deg"]) ** 2
                          + (diffuse_rel_std / TOLERANCES["diffuse_rel"]) ** 2
                          + (roughness_std / TOLERANCES["roughness"]) ** 2))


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
    cov_slope, cov_diffuse, cov_z = (cov[..., _lm.GROUPS[g], _lm.GROUPS[g]] for g in ("slope", "diffuse", "roughness"))
    normal_std = normal_angle_std_deg(theta[..., 7], theta[..., 8], cov_slope)
    rho_d, f0 = np.exp(theta[..., 0:3]), np.exp(theta[..., 3:6])
    var_diffuse = np.maximum(np.diagonal(cov_diffuse, axis1=-2, axis2=-1), 0.0) * rho_d**2
    diffuse_std = np.sqrt(np.mean(var_diffuse, axis=-1)) / (rho_d.mean(axis=-1) + f0.mean(axis=-1))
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
    fit = TileFit(_lm.decode(theta, model=model, metadata=metadata), theta,
                  {**report.as_dict(), "confidence": uncertainty.summary()}, priors)
    return fit, uncertainty
