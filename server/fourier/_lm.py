"""The rig's data term as residual blocks of :mod:`server.lm` (per-texel damping), and its covariance.

The objective is :math:`\\Phi(u) = \\sum_i \\lVert W_i (M(u_i) - z_i) \\rVert^2 + P(u)`,
the data term per texel (P = 10 unknowns, 2 x 3 x J real residuals: the
real and imaginary parts of the weighted complex residuals) plus the
quadratic priors of :mod:`server.fourier._priors`, which couple neighbours.
It is twice the objective ``E`` of :mod:`server.lm`, which minimises it
with its per-block damping rule (the thesis, eq. 3.37): per texel, the
Jacobian (:func:`server.fourier.model.predict_jacobian`) in chunks; each
texel keeps its step if its own share of :math:`\\Phi` decreased, so easy
texels converge fast without waiting for hard ones. Candidates are clipped
to :data:`server.fourier.model.BOUNDS`; frozen parameters have zero
Jacobian columns and no prior rows, so their steps are zero.

The reported costs are values of :math:`\\Phi`.
"""

from __future__ import annotations

import numpy as np

from server import lm

from . import model
from .model import BOUNDS


def _residuals(prep, z, weight, free, chunk):
    """The ``residuals(x, jacobian)`` callback of :mod:`server.lm` for measurements z (N, J, 3)."""

    def residuals(x, jacobian):
        count, p = x.shape
        for start in range(0, count, chunk):
            sl = slice(start, min(count, start + chunk))
            if jacobian:
                pred, jac = model.predict_jacobian(prep, x[sl], index=sl, free=free)
            else:
                pred = model.predict(prep, x[sl], index=sl)
            w = weight[sl]
            n = len(w)
            e = np.ascontiguousarray((pred - z[sl]) * w).view(np.float64).reshape(n, -1)
            if not jacobian:
                yield sl, e, None
                continue
            # (n, J, 3, P) complex -> (n, P, 2 J 3) float with Re, Im interleaved like e, seen as (n, 2 J 3, P)
            jw = np.ascontiguousarray(np.moveaxis(jac, -1, 1) * w[:, None]).view(np.float64).reshape(n, p, -1)
            yield sl, e, np.swapaxes(jw, 1, 2)

    return residuals


def levenberg_marquardt(prep, z, weight, u0, prior, *, free, max_iter=20, tol=1e-4, cg_iter=40, chunk=4096,
                        lambda0=1e-2, callback=None):
    """Minimise :math:`\\Phi` from ``u0`` (H, W, P).

    Parameters
    ----------
    prep : model.Prepared
        The rig geometry for these texels and frequencies.
    z, weight : (H, W, J, 3) ndarray
        Measurements and their weights.
    u0 : (H, W, P) ndarray
        Start.
    prior : server.lm.PriorSystem
        The priors (:func:`server.fourier._priors.prior_system`).
    free : (P,) bool ndarray
        Parameters that are fitted.
    max_iter, tol, cg_iter, lambda0
        Iterations, relative decrease that counts as converged, CG iterations
        per step, starting damping.
    chunk : int
        Texels per Jacobian evaluation.
    callback : callable, optional
        ``callback(iteration, cost, accepted_fraction)`` (1-based iteration).

    Returns
    -------
    u : (H, W, P) ndarray
    info : dict
        ``status`` (a key of :data:`server.lm.STATUS_MESSAGES`), ``iterations``,
        ``cost`` (history of :math:`\\Phi`) and ``accepted_steps``.
    """
    shape = u0.shape[:2]
    count, npar = shape[0] * shape[1], u0.shape[2]
    residuals = _residuals(prep, z.reshape(count, *z.shape[2:]), weight.reshape(count, *weight.shape[2:]), free,
                           chunk)
    report = None if callback is None else (lambda it, cost, accepted: callback(it, 2.0 * cost, accepted))
    result = lm.levenberg_marquardt(residuals, u0.reshape(count, npar), prior=prior, damping="per_block",
                                    damping0=lambda0, project=lambda x: np.clip(x, BOUNDS[:, 0], BOUNDS[:, 1]),
                                    max_iter=int(max_iter), tol=tol, cg_maxiter=cg_iter, cg_rtol=1e-3,
                                    callback=report)
    return result.x.reshape(u0.shape), {"status": result.status, "iterations": result.iterations,
                                        "cost": [2.0 * c for c in result.cost], "accepted_steps": result.accepted}


def covariance_blocks(prep, u, z, weight, prior, *, free, chunk=4096):
    """Per-texel posterior covariances (H, W, P, P): :func:`server.lm.block_covariance`.

    Each texel's own data and pointwise priors; smoothness and curl left
    out; scaled by the texel's reduced chi-square where that exceeds 1;
    frozen parameters have zero rows and columns.
    """
    shape = u.shape[:2]
    count, npar = shape[0] * shape[1], u.shape[2]
    residuals = _residuals(prep, z.reshape(count, *z.shape[2:]), weight.reshape(count, *weight.shape[2:]), free,
                           chunk)
    cov, _, _ = lm.block_covariance(residuals, u.reshape(count, npar), prior=prior)
    return cov.reshape(shape + (npar, npar))
