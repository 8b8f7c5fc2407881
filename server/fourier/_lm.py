"""The rig's data term as residual blocks of :mod:`server.lm` (per-texel damping), and its covariance.

The objective is :math:`\\Phi(u) = \\sum_i \\lVert W_i (M(u_i) - z_i) \\rVert^2 + P(u)`,
the data term per texel (P = 10 unknowns, 2 x 3 x J real residuals: the
real and imaginary parts of the weighted complex residuals) plus the
quadratic priors of :mod:`server.fourier._priors`, which couple neighbours.
It is twice the objective ``E`` of :mod:`server.lm`, which minimises it
with its per-block damping rule (the thesis, eq. 3.37): per texel, the
Jacobian (:func:`server.fourier.model.predict_jacobian`) in chunks; each
texel keeps its step if its own share of :math:`\\Phi` decreased, so easy
texels converge fast without waiting for hard ones; once a texel has settled
(:data:`SETTLED`) it is frozen and the rounds that follow solve only for the
others (:func:`levenberg_marquardt`), so the cost follows the texels still
moving. Candidates are clipped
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
            # (n, J, 3, P) complex64 -> (n, P, 2 J 3) float32 with Re, Im interleaved like e, seen as (n, 2 J 3, P)
            jw = np.ascontiguousarray(np.moveaxis(jac, -1, 1) * w[:, None].astype(np.float32))
            jw = jw.view(np.float32).reshape(n, p, -1)
            yield sl, e, np.swapaxes(jw, 1, 2)

    return residuals


SETTLED = 0.05
"""Decrease of a texel's share of :math:`\\Phi` (its data chi-square and its share of the priors) over a
round of iterations below which it counts as settled: near a minimum a Gauss-Newton step lowers the
chi-square by the squared distance to it in posterior standard deviations, so a settled texel is within
about sqrt(0.05) = 0.22 of its standard deviations of where further iterations would take it."""


def levenberg_marquardt(prep, z, weight, u0, prior, *, free, max_iter=20, round_iter=2, settle=SETTLED, cg_iter=40,
                        chunk=4096, lambda0=1e-2, callback=None):
    """Minimise :math:`\\Phi` from ``u0`` (H, W, P), freezing texels as they settle.

    The iterations run in rounds of ``round_iter``; after each round, texels
    whose share of the objective fell by less than :data:`SETTLED` (and whose
    damping did not grow twice, i.e. not stalled on rejected steps) are frozen, and
    the next round solves only for the others, with the frozen texels'
    prior terms as constants. Easy texels (most of a level started from a good
    upsampled guess) then cost one round instead of the whole budget.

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
    max_iter : int
        Iteration budget (of the texels that stay active longest).
    round_iter : int
        Iterations between settling checks.
    cg_iter, lambda0
        CG iterations per step, starting damping (each texel's then carries over from round to round).
    chunk : int
        Texels per Jacobian evaluation.
    callback : callable, optional
        ``callback(iteration, cost, accepted_fraction)`` (1-based iteration;
        cost and fraction of the texels active in that round).

    Returns
    -------
    u : (H, W, P) ndarray
    info : dict
        ``status`` ("converged": every texel settled, or those left could not improve at the
        largest damping; "budget": the budget ran out first), ``iterations``,
        ``active`` (texels solved for in each round), ``unsettled`` (texels still active at the end),
        ``max_decrease`` (the largest decrease of a texel's share of :math:`\\Phi` in the last round),
        ``cost`` (:math:`\\Phi` of the active texels at the start and after every iteration
        of each round, one list per round) and ``accepted_steps``.
    """
    shape = u0.shape[:2]
    count, npar = shape[0] * shape[1], u0.shape[2]
    z = z.reshape(count, *z.shape[2:])
    weight = weight.reshape(count, *weight.shape[2:])
    x = u0.reshape(count, npar).copy()
    idx = np.arange(count)                        # the active texels
    sub_prep, sub_prior = prep, prior
    columns = None                                # sub_prior's matrix in CSC form, once it is needed
    damping = np.full(count, float(lambda0))
    data = None                                   # per-texel data cost (E units) of the active texels
    info = {"status": "budget", "iterations": 0, "active": [], "cost": [], "accepted_steps": 0,
            "max_decrease": 0.0}
    while info["iterations"] < max_iter:
        residuals = _residuals(sub_prep, z[idx], weight[idx], free, chunk)
        if data is None:
            data = lm.normal_equations(residuals, x[idx], jacobian=False)[0]
        before = data + sub_prior.local_cost(x[idx])
        base = info["iterations"]
        report = None if callback is None else (
            lambda it, cost, accepted, base=base: callback(base + it, 2.0 * cost, accepted))
        result = lm.levenberg_marquardt(residuals, x[idx], prior=sub_prior, damping="per_block",
                                        damping0=damping[idx], project=lambda v: np.clip(v, BOUNDS[:, 0], BOUNDS[:, 1]),
                                        max_iter=min(int(round_iter), int(max_iter) - base), tol=0.0,
                                        cg_maxiter=cg_iter, cg_rtol=1e-3, callback=report)
        x[idx] = result.x
        grew = result.damping >= 4 * damping[idx]
        damping[idx] = result.damping
        data = result.data_cost
        decrease = 2.0 * (before - data - sub_prior.local_cost(result.x))
        info["iterations"] += result.iterations
        info["active"].append(int(idx.size))
        info["cost"].append([2.0 * c for c in result.cost])
        info["accepted_steps"] += int(result.accepted)
        info["max_decrease"] = float(decrease.max())
        # settled: a decrease below ``settle`` times the reduced chi-square (the model error inflates every
        # texel's chi-square alike); texels that cannot improve at the largest damping (status 2) are settled too
        dof = max(weight.shape[1] * weight.shape[2] * 2 - int(np.count_nonzero(free)), 1)
        moving = ((decrease >= settle * np.maximum(1.0, 2.0 * data / dof)) | grew) & (result.status != 2)
        if not moving.any():
            info["status"] = "converged"
            idx = idx[:0]
            break
        if not moving.all():
            columns = sub_prior.matrix.tocsc() if columns is None else columns
            columns, target = _restricted_prior(columns, sub_prior.target, x[idx], moving, npar)
            sub_prior = lm.PriorSystem(columns, target, (int(moving.sum()), npar))
            idx, data = idx[moving], data[moving]
            sub_prep = prep.take(idx)
    info["unsettled"] = int(idx.size)
    return x.reshape(u0.shape), info


def _restricted_prior(columns, target, x, keep, npar):
    """Prior rows (CSC) and targets on the blocks ``keep`` of ``x`` (N, P), the others held at their values.

    Their terms are folded into the targets; rows touching no kept block are constant and dropped.
    """
    mask = np.repeat(keep, npar)
    inner, rest = columns[:, mask], columns[:, ~mask]
    shifted = target - rest @ x[~keep].ravel()
    rows = np.flatnonzero(np.diff(inner.tocsr().indptr) > 0)
    return inner[rows].tocsc(), shifted[rows]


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
