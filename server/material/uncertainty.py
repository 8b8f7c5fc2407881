"""The noise model of photometric fits, and the confidence of their answers.

Noise
-----
An observation o (linear radiance, in the photo's own units) has the
standard deviation ``sigma_0 + kappa o`` (:class:`Noise`): sensor noise plus
a relative part for JPEG, misregistration and model error. Residuals are
divided by it (standard deviations) and go through a Cauchy loss of scale c
(in standard deviations) against false matches and outliers
(:mod:`server.lm`).

Confidence
----------
The objective of a fit is a negative log posterior, and its Gauss-Newton
matrix at the optimum is the precision of a Laplace (Gaussian)
approximation (the thesis, 7.1; :func:`server.lm.block_covariance`). Its
diagonal sub-blocks are the marginal covariances of each quantity (their
trade-offs with the texel's other parameters included), propagated to the
quantities a user sees:

- the normal angle's standard deviation (degrees), through
  ``n = (p, q, 1) / |.|`` (:func:`normal_angle_std_deg`);
- the diffuse albedo's standard deviation relative to the texel's whole
  albedo (:func:`diffuse_relative_std`): for a dielectric (F0 ~ 0.04) about
  the relative error of ``rho_d``; for a metal, whose residual diffuse is a
  few thousandths beside F0 ~ 0.9, the photos leave ``log rho_d`` free, yet
  the texel's appearance hardly depends on it;
- the roughness's standard deviation,

and summarised (:func:`summary_confidence`) as

.. math:: c = \\exp\\!\\Big(-\\tfrac12 \\sum_k (\\sigma_k / \\tau_k)^2\\Big)

with tolerances :data:`TOLERANCES` (10 degrees, 20 %, 0.2): c is about 1 where
the data pins the answer down, and falls toward 0 where it is a guess.

Examples
--------
>>> import numpy as np
>>> float(summary_confidence(np.array(10.0), np.array(0.0), np.array(0.0)))   # one tolerance: exp(-1/2)
0.6065306597126334
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["Noise", "TOLERANCES", "normal_angle_std_deg", "diffuse_relative_std", "summary_confidence",
           "GUESS_LEVEL"]

TOLERANCES = {"normal_deg": 10.0, "diffuse_rel": 0.2, "roughness": 0.2}
"""Standard deviations at which each quantity counts one unit against the confidence."""


@dataclasses.dataclass(frozen=True)
class Noise:
    """Observation noise ``sigma0 + kappa * o`` (linear radiance) and the Cauchy scale (module docstring).

    Attributes
    ----------
    sigma0 : float
        Absolute part, in the observations' linear units.
    kappa : float
        Relative part.
    cauchy : float or None
        Scale of the Cauchy loss in standard deviations; None for least squares.
    """

    sigma0: float = 0.01
    kappa: float = 0.1
    cauchy: float | None = 2.5

    def as_dict(self):
        """The fields, JSON-ready."""
        return dataclasses.asdict(self)


def normal_angle_std_deg(p, q, cov_slope):
    """Standard deviation (degrees) of the normal ``(p, q, 1) / |.|``.

    Parameters
    ----------
    p, q : (...) ndarray
        Slopes (:mod:`server.material.parameters`).
    cov_slope : (..., 2, 2) ndarray
        Their covariance.

    Returns
    -------
    (...) ndarray
        ``sqrt(trace(cov n))`` in degrees, the covariance of the unit normal propagated linearly.
    """
    m = np.stack([p, q, np.ones_like(p)], axis=-1)
    norm = np.linalg.norm(m, axis=-1, keepdims=True)
    unit = m / norm
    jac = (np.eye(3) - unit[..., :, None] * unit[..., None, :])[..., :, :2] / norm[..., None]   # dn/d(p, q)
    cov_n = jac @ cov_slope @ np.swapaxes(jac, -1, -2)
    return np.degrees(np.sqrt(np.maximum(np.trace(cov_n, axis1=-2, axis2=-1), 0.0)))


def diffuse_relative_std(diffuse, specular, cov_log_diffuse):
    """Standard deviation of the diffuse albedo relative to the whole albedo (module docstring).

    Parameters
    ----------
    diffuse, specular : (..., 3) ndarray
        ``rho_d`` and F0.
    cov_log_diffuse : (..., 3, 3) ndarray
        Covariance of ``log rho_d``.

    Returns
    -------
    (...) ndarray
        ``sqrt(mean_c rho_d,c^2 var(log rho_d,c)) / (mean rho_d + mean F0)``.
    """
    variance = np.maximum(np.diagonal(cov_log_diffuse, axis1=-2, axis2=-1), 0.0) * diffuse ** 2
    return np.sqrt(np.mean(variance, axis=-1)) / (diffuse.mean(axis=-1) + specular.mean(axis=-1))


GUESS_LEVEL = 0.5
"""Confidence below which a texel's maps count as a guess (the phone page's tint, a method's ``guess_fraction``)."""


def summary_confidence(normal_std_deg, diffuse_rel_std, roughness_std):
    """``exp(-1/2 sum (sigma_k / tau_k)**2)`` in [0, 1] with :data:`TOLERANCES` (module docstring)."""
    return np.exp(-0.5 * ((normal_std_deg / TOLERANCES["normal_deg"]) ** 2
                          + (diffuse_rel_std / TOLERANCES["diffuse_rel"]) ** 2
                          + (roughness_std / TOLERANCES["roughness"]) ** 2))
