"""Levenberg-Marquardt over all texels at once, with per-texel damping.

The objective is :math:`\\Phi(u) = \\sum_i \\lVert W_i (M(u_i) - z_i) \\rVert^2 + P(u)`,
the data term per texel (P = 10 unknowns, 2 x 3 x J real residuals) plus the
quadratic priors of :mod:`server.fourier._priors`, which couple neighbours.
One iteration (the thesis, eq. 3.37):

1. Per texel, in chunks: the Jacobian (:func:`server.fourier.model.predict_jacobian`),
   the Gauss-Newton block :math:`H_i = \\mathrm{Re}(J_i^H W_i^2 J_i)` (P x P) and
   gradient :math:`g_i = \\mathrm{Re}(J_i^H W_i^2 r_i)`.
2. The step solves :math:`(H + Q + \\Lambda D)\\, \\delta = -(g + \\nabla P / 2)`
   where H is block diagonal, Q the sparse prior Hessian (applied matrix-free),
   D = diag(H + Q) and :math:`\\Lambda` holds one damping factor per texel; the
   solve is preconditioned conjugate gradients with the exact inverse of each
   texel's P x P diagonal block (block Jacobi), so the step itself is smooth
   where the priors say so.
3. Candidates are clipped to the parameter bounds. Each texel keeps its step
   if its own share of the objective (its data term, its pointwise prior,
   half of each smoothness pair and a quarter of each curl cell it touches,
   neighbours at their candidate values) decreased; its damping then shrinks
   by 3, otherwise grows by 4 and it keeps its old value. Per-texel damping
   lets easy texels converge fast without waiting for hard ones.

The loop stops when the objective's relative decrease falls below ``tol``,
when no texel accepts a step with maximal damping, or after ``max_iter``.
"""

from __future__ import annotations

import numpy as np

from . import model
from .model import BOUNDS


def data_terms(prep, u, z, weight, *, free, chunk=4096, jacobian=True):
    """Per-texel data cost (N,), and with ``jacobian`` the blocks H (N, P, P) and gradients g (N, P)."""
    count = len(u)
    p = u.shape[1]
    cost = np.empty(count)
    hess = np.empty((count, p, p)) if jacobian else None
    grad = np.empty((count, p)) if jacobian else None
    for start in range(0, count, chunk):
        sl = slice(start, min(count, start + chunk))
        if jacobian:
            pred, jac = model.predict_jacobian(prep, u[sl], index=sl, free=free)
        else:
            pred = model.predict(prep, u[sl], index=sl)
        w = weight[sl]
        r = (pred - z[sl]) * w
        cost[sl] = np.sum(r.real ** 2 + r.imag ** 2, axis=(1, 2))
        if jacobian:
            # real views: (n, P, J, 3) complex -> (n, P, 2 J 3) float with Re, Im interleaved, like r's view
            jw = (np.moveaxis(jac, -1, 1) * w[:, None]).view(np.float64).reshape(len(r), p, -1)
            rv = np.ascontiguousarray(r).view(np.float64).reshape(len(r), -1, 1)
            hess[sl] = np.matmul(jw, np.swapaxes(jw, 1, 2))
            grad[sl] = np.matmul(jw, rv)[..., 0]
    return cost, hess, grad


def _pcg(apply, rhs, precond, *, max_iter, rtol):
    """Preconditioned conjugate gradients for a symmetric positive definite operator on (H, W, P) arrays."""
    x = np.zeros_like(rhs)
    r = rhs.copy()
    zz = precond(r)
    p = zz.copy()
    rz = np.sum(r * zz)
    norm0 = np.sqrt(np.sum(rhs * rhs))
    if norm0 == 0:
        return x, 0
    for it in range(1, max_iter + 1):
        ap = apply(p)
        denom = np.sum(p * ap)
        if denom <= 0:
            break
        step = rz / denom
        x += step * p
        r -= step * ap
        if np.sqrt(np.sum(r * r)) < rtol * norm0:
            return x, it
        zz = precond(r)
        rz_new = np.sum(r * zz)
        p = zz + (rz_new / rz) * p
        rz = rz_new
    return x, max_iter


def levenberg_marquardt(prep, z, weight, u0, prior, *, free, max_iter=20, tol=1e-4, cg_iter=40, chunk=4096,
                        lambda0=1e-2, callback=None):
    """Minimise data + prior cost from ``u0`` (H, W, P); returns (u, info dict)."""
    shape = u0.shape[:2]
    count = shape[0] * shape[1]
    npar = u0.shape[2]
    zf = z.reshape(count, *z.shape[2:])
    wf = weight.reshape(count, *weight.shape[2:])
    lo, hi = BOUNDS[:, 0], BOUNDS[:, 1]
    u = np.clip(u0, lo, hi)
    lam = np.full(shape, float(lambda0))
    frozen = ~np.asarray(free, bool)
    history = []
    accepted_total = 0
    status = 1
    for it in range(max_iter):
        data, hess, grad = data_terms(prep, u.reshape(count, npar), zf, wf, free=free, chunk=chunk)
        local_old = data.reshape(shape) + prior.local_cost(u)
        total = float(local_old.sum())
        history.append(total)
        if it > 0 and abs(history[-2] - total) <= tol * max(abs(history[-2]), 1e-30):
            status = 0
            break
        hess = hess.reshape(shape + (npar, npar))
        g = grad.reshape(shape + (npar,)) + prior.gradient(u)
        g[..., frozen] = 0.0
        pdiag = prior.diagonal()
        hdiag = np.diagonal(hess, axis1=-2, axis2=-1) + pdiag
        damp = lam[..., None] * np.maximum(hdiag, 1e-9 * max(float(hdiag.max()), 1e-30))
        block = hess.copy()
        idx = np.arange(npar)
        block[..., idx, idx] += pdiag + damp
        block[..., frozen, :] = 0.0
        block[..., :, frozen] = 0.0
        block[..., frozen, frozen] = 1.0
        inv = np.linalg.inv(block)

        def apply(v, hess=hess, damp=damp):
            out = np.einsum("...pq,...q->...p", hess, v) + prior.apply(v) + damp * v
            out[..., frozen] = v[..., frozen]
            return out

        step, _ = _pcg(apply, -g, lambda r, inv=inv: np.einsum("...pq,...q->...p", inv, r),
                       max_iter=cg_iter, rtol=1e-3)
        step[..., frozen] = 0.0
        cand = np.clip(u + step, lo, hi)
        data_new, _, _ = data_terms(prep, cand.reshape(count, npar), zf, wf, free=free, chunk=chunk,
                                    jacobian=False)
        local_new = data_new.reshape(shape) + prior.local_cost(cand)
        better = local_new < local_old
        u = np.where(better[..., None], cand, u)
        lam = np.where(better, np.maximum(lam / 3.0, 1e-7), np.minimum(lam * 4.0, 1e7))
        accepted_total += int(better.sum())
        if callback is not None:
            callback(it, total, float(better.mean()))
        if not better.any() and lam.min() >= 1e7:
            status = 2
            break
    else:
        data, _, _ = data_terms(prep, u.reshape(count, npar), zf, wf, free=free, chunk=chunk, jacobian=False)
        history.append(float((data.reshape(shape) + prior.local_cost(u)).sum()))
    return u, {"status": status, "iterations": len(history) - 1 if status == 1 else it, "cost": history,
               "accepted_steps": accepted_total}


def covariance_blocks(prep, u, z, weight, prior, *, free, chunk=4096):
    """Per-texel posterior covariances (H, W, P, P) from the normal equations, and the per-texel data cost.

    The block of texel i is :math:`(H_i + \\mathrm{diag}(Q)_i)^{-1}`; its coupling
    to the neighbours through Q is dropped (a conservative, local figure).
    """
    shape = u.shape[:2]
    count = shape[0] * shape[1]
    npar = u.shape[2]
    data, hess, _ = data_terms(prep, u.reshape(count, npar), z.reshape(count, *z.shape[2:]),
                               weight.reshape(count, *weight.shape[2:]), free=free, chunk=chunk)
    hess = hess.reshape(shape + (npar, npar))
    idx = np.arange(npar)
    hess[..., idx, idx] += prior.diagonal()
    frozen = ~np.asarray(free, bool)
    hess[..., frozen, :] = 0.0
    hess[..., :, frozen] = 0.0
    hess[..., frozen, frozen] = 1.0
    cov = np.linalg.inv(hess)
    cov[..., frozen, :] = 0.0
    cov[..., :, frozen] = 0.0
    return cov, data.reshape(shape)
