"""Block-sparse Levenberg-Marquardt: many small parameter blocks coupled by a sparse quadratic prior.

Problem
-------
Unknowns ``x`` form ``N`` blocks of ``P`` parameters, (N, P), stacked
block-major (index ``i * P + k``). Every data residual depends on one block
only; a linear prior couples them:

.. math::

    E(x) = \\tfrac12 \\sum_i \\sum_j \\rho\\big(e_{ij}(x_i)^2\\big)
         + \\tfrac12 \\lVert R x - b \\rVert^2 ,

with residuals already divided by their noise (``e`` in standard
deviations), the prior rows ``R`` (a sparse (K, N P) matrix) and targets
``b``, and a loss :math:`\\rho` from :data:`LOSSES` (scipy's convention,
``rho(s)`` of the squared residual ``s``): ``"linear"`` ``rho(s) = s``,
``"cauchy"`` ``rho(s) = c**2 log(1 + s / c**2)`` with scale ``c``
(``loss_scale``, in standard deviations), which bounds the pull of a false
observation.

Step
----
Per block, with the Jacobian :math:`J_i = \\partial e_i / \\partial x_i` and
the IRLS weights :math:`w_{ij} = \\rho'(e_{ij}^2)`, the Gauss-Newton block
and the gradient are

.. math::

    H_i = J_i^T W_i J_i, \\qquad g = \\big(J_i^T W_i e_i\\big)_i + R^T (R x - b),

so ``H`` is block diagonal and the prior adds the constant sparse
:math:`Q = R^T R`. The damped step (the thesis, eq. 3.37) solves

.. math:: (H + Q + \\Lambda D)\\, \\delta = -g, \\qquad D = \\mathrm{diag}(H + Q)

(``D`` floored at 1e-9 of its largest entry) by conjugate gradients
(:func:`scipy.sparse.linalg.cg`) preconditioned block by block with the
inverse of :math:`H_i + \\mathrm{diag}(Q)_i + \\Lambda_i D_i` (block Jacobi;
the prior enters through its diagonal, which keeps the preconditioner
independent of the prior's structure). The
candidate ``x + delta`` goes through the caller's projection (bounds, gauge)
and is judged by one of two damping rules (``damping``):

- ``"global"``: one factor :math:`\\lambda`; the step is kept if E
  decreased (then :math:`\\lambda /= 3`), else :math:`\\lambda *= 4` and the
  step is solved again, at most ``max_retries`` times per iteration.
- ``"per_block"``: one factor per block; block i keeps its step if its own
  share of E decreased (its data term, and of every prior row the fraction
  ``1 / n`` for a row touching ``n`` blocks, neighbours at their candidate
  values); its factor then shrinks by 3, otherwise grows by 4 and the block
  keeps its value. Easy blocks converge without waiting for hard ones.

Factors stay in [1e-7, 1e7]. The loop stops when the relative change of E
over an iteration that accepted a step is at most ``tol``, or when no retry of the global rule
lowers E and its least damped step changes E by at most ``tol`` (status
0); after ``max_iter`` iterations (1); or when no step lowers E otherwise
(2: every retry failed, or no block improved with every factor at 1e7); see
:data:`STATUS_MESSAGES`.

Covariance
----------
Near the optimum, ``exp(-E)`` is approximately Gaussian with precision
:math:`H + Q` (the Laplace approximation; with the Cauchy loss, ``H`` uses
the IRLS weights, so down-weighted outliers inform less). Per block,
:func:`block_covariance` keeps what the block's *own* observations and
*own* prior say about it:

.. math::

    A_i = H_i + \\sum_{k \\in U_i} r_k^T r_k, \\qquad
    \\Sigma_i = s_i\\, A_i^{-1}, \\qquad
    s_i = \\max\\!\\Big(1, \\frac{\\sum_j \\rho(e_{ij}^2)}{m_i - p_i}\\Big),

where :math:`U_i` are the prior rows that touch block i only (pointwise
priors), :math:`m_i` the block's residuals that depend on it (non-zero
Jacobian row), :math:`p_i` its parameters with non-zero precision, and
:math:`s_i` its reduced chi-square, never below 1: a block whose residual
exceeds what the noise model predicts (a model failure, a false match) is
less certain, but none is more certain than its noise model says. Prior
rows coupling blocks (smoothness, curl) are left out: given its neighbours a
block would look certain wherever those priors are strong, which says
nothing about its data. :math:`\\Sigma_i` is the full P x P covariance, so
the marginal variance of a parameter (``diag``) includes its trade-offs with
the block's other parameters. Parameters with zero precision (frozen, or
without data and prior) get zero rows and columns.

Examples
--------
Independent blocks with a linear model ``e = x - t`` converge in one step:

>>> import numpy as np
>>> t = np.array([[1.0, 2.0], [3.0, 4.0]])
>>> def residuals(x, jacobian):
...     yield slice(None), x - t, np.broadcast_to(np.eye(2), (2, 2, 2)) if jacobian else None
>>> res = levenberg_marquardt(residuals, np.zeros((2, 2)), damping0=1e-9, cg_rtol=1e-12)
>>> bool(np.allclose(res.x, t)), res.status
(True, 0)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, cg

__all__ = ["LOSSES", "DAMPING", "STATUS_MESSAGES", "LMResult", "PriorSystem", "levenberg_marquardt",
           "normal_equations", "block_covariance"]

LOSSES = ("linear", "cauchy")
"""Robust losses (see the module docstring)."""

DAMPING = ("global", "per_block")
"""Damping rules (see the module docstring)."""

STATUS_MESSAGES = {
    0: "converged: the objective's relative change fell below the tolerance",
    1: "iteration limit reached",
    2: "no step lowered the objective (every retry rejected, or every block rejected at the largest damping)",
}
"""Meaning of :attr:`LMResult.status`."""

_DAMPING_RANGE = (1e-7, 1e7)


@dataclasses.dataclass
class LMResult:
    """What :func:`levenberg_marquardt` returns.

    Attributes
    ----------
    x : (N, P) ndarray
        The solution.
    status : int
        A key of :data:`STATUS_MESSAGES`.
    message : str
    cost : list of float
        E at the start, then after every accepted step (global rule) or every iteration (per-block rule).
    iterations : int
        Steps solved for (retries of the global rule not counted).
    accepted : int
        Accepted steps (global rule) or accepted block steps (per-block rule).
    damping : float or (N,) ndarray
        The final damping factor(s).
    cg_iterations : list of int
        Conjugate-gradient iterations of every step solve.
    covariance : (N, P, P) ndarray or None
        :func:`block_covariance` at ``x`` when asked for.
    chi2 : (N,) ndarray or None
        The per-block scale :math:`s_i` of the covariance, when asked for.
    data_cost : (N,) ndarray or None
        Per-block data cost at ``x`` (:func:`normal_equations`' ``cost``) with the per-block rule
        (which tracks it); None with the global rule.
    """

    x: np.ndarray
    status: int
    message: str
    cost: list
    iterations: int
    accepted: int
    damping: float | np.ndarray
    cg_iterations: list
    covariance: np.ndarray | None = None
    chi2: np.ndarray | None = None
    data_cost: np.ndarray | None = None


class PriorSystem:
    """The quadratic prior ``1/2 |R x - b|^2`` on (N, P) blocks and the structure the solver needs.

    Parameters
    ----------
    matrix : (K, N*P) sparse matrix or None
        Prior rows ``R`` on the block-major stacked parameters; None for no prior.
    target : (K,) array_like or None
        ``b``; default zeros.
    shape : (int, int)
        (N, P).
    """

    def __init__(self, matrix, target, shape):
        count, p = shape
        size = count * p
        matrix = sp.csr_matrix((0, size)) if matrix is None else sp.csr_matrix(matrix, dtype=np.float64)
        if matrix.shape[1] != size:
            raise ValueError(f"prior must have {size} columns (N * P), got {matrix.shape[1]}")
        target = np.zeros(matrix.shape[0]) if target is None else np.asarray(target, np.float64).ravel()
        if target.shape != (matrix.shape[0],):
            raise ValueError(f"prior_target must have {matrix.shape[0]} entries (one per prior row), "
                             f"got {target.shape}")
        self.matrix, self.target, self.shape = matrix, target, (count, p)
        self.hessian = (matrix.T @ matrix).tocsr()
        self.diagonal = self.hessian.diagonal().reshape(count, p)
        coo = matrix.tocoo()
        touches = sp.csr_matrix((np.ones(coo.nnz), (coo.row, coo.col // p)), shape=(matrix.shape[0], count))
        touches.sum_duplicates()
        touches.data[:] = 1.0                        # row k touches block i
        touched = np.diff(touches.indptr)             # blocks per row
        # share[i, k] = 1 / (blocks row k touches) when row k touches block i
        self.share = (sp.diags(1.0 / np.maximum(touched, 1)) @ touches).T.tocsr()
        unary = matrix[touched == 1]
        self.unary_blocks = _diagonal_blocks((unary.T @ unary).tocoo(), count, p)

    def residual(self, x):
        """``R x - b`` (K,) at blocks ``x`` (N, P)."""
        return self.matrix @ x.ravel() - self.target

    def local_cost(self, x):
        """(N,) per-block shares of the prior cost (see the module docstring)."""
        r = self.residual(x)
        return 0.5 * (self.share @ (r * r))


def _diagonal_blocks(coo, count, p):
    """The (count, p, p) diagonal blocks of a sparse (count p)^2 matrix in COO form."""
    same = (coo.row // p) == (coo.col // p)
    out = np.zeros((count, p, p))
    np.add.at(out, (coo.row[same] // p, coo.row[same] % p, coo.col[same] % p), coo.data[same])
    return out


def _loss(loss, scale, s):
    """``rho(s)`` and ``rho'(s)`` of squared residuals ``s``."""
    if loss == "linear":
        return s, None
    u = s / scale ** 2
    return scale ** 2 * np.log1p(u), 1.0 / (1.0 + u)


def normal_equations(residuals, x, *, loss="linear", loss_scale=1.0, jacobian=True, counts=False):
    """Per-block data cost, Gauss-Newton blocks and gradients at ``x``.

    Parameters
    ----------
    residuals : callable
        ``residuals(x, jacobian)`` for blocks ``x`` (N, P): an iterable of
        ``(index, e, J)`` with ``index`` selecting n blocks (a slice or an
        integer array), their residuals ``e`` (n, m) in standard deviations
        and, when ``jacobian``, ``J = de/dx`` (n, m, P) (else None). Pieces
        with the same blocks add up (e.g. one piece per group of images).
    x : (N, P) ndarray
    loss : {"linear", "cauchy"}
    loss_scale : float
        Scale ``c`` of the Cauchy loss (standard deviations).
    jacobian : bool
        Also the blocks and gradients.
    counts : bool
        Also, per block, the residuals with a non-zero Jacobian row.

    Returns
    -------
    cost : (N,) ndarray
        :math:`\\tfrac12 \\sum_j \\rho(e_{ij}^2)`.
    hessian : (N, P, P) ndarray or None
        :math:`J_i^T W_i J_i`.
    gradient : (N, P) ndarray or None
        :math:`J_i^T W_i e_i`.
    count : (N,) ndarray, only with ``counts``
    """
    count, p = x.shape
    cost = np.zeros(count)
    hess = np.zeros((count, p, p)) if jacobian else None
    grad = np.zeros((count, p)) if jacobian else None
    used = np.zeros(count)
    for index, e, jac in residuals(x, jacobian):
        e = np.asarray(e, np.float64)
        rho, weight = _loss(loss, loss_scale, e * e)
        cost[index] += 0.5 * rho.sum(axis=1)
        if jacobian:
            jw = jac if weight is None else jac * weight[..., None]
            hess[index] += np.matmul(np.swapaxes(jw, 1, 2), jac)
            grad[index] += np.einsum("nmp,nm->np", jw, e)
            if counts:
                used[index] += np.count_nonzero(np.any(jac != 0, axis=2), axis=1)
    return (cost, hess, grad, used) if counts else (cost, hess, grad)


def block_covariance(residuals, x, *, prior=None, prior_target=None, loss="linear", loss_scale=1.0):
    """Per-block Laplace covariance of ``x`` (see the module docstring, "Covariance").

    Parameters
    ----------
    residuals, x, loss, loss_scale
        As for :func:`levenberg_marquardt`.
    prior : sparse matrix or PriorSystem, optional
        The prior rows (only those touching one block enter).
    prior_target : array_like, optional
        Targets of a sparse ``prior`` (checked; they do not enter the covariance).

    Returns
    -------
    covariance : (N, P, P) ndarray
        :math:`\\Sigma_i = s_i A_i^{-1}`.
    chi2 : (N,) ndarray
        :math:`s_i`.
    data_cost : (N,) ndarray
        :math:`\\tfrac12 \\sum_j \\rho(e_{ij}^2)` per block.
    """
    x = np.asarray(x, np.float64)
    system = prior if isinstance(prior, PriorSystem) else PriorSystem(prior, prior_target, x.shape)
    cost, hess, _, used = normal_equations(residuals, x, loss=loss, loss_scale=loss_scale, counts=True)
    a = hess + system.unary_blocks
    p = x.shape[1]
    diag = np.einsum("nii->ni", a)
    fixed = ~(diag > 0)
    a[fixed[:, :, None] & np.eye(p, dtype=bool)] = 1.0
    a[fixed[:, :, None] ^ fixed[:, None, :]] = 0.0
    ridge = 1e-9 * np.maximum(diag.max(axis=1), 1e-300)
    cov = np.linalg.inv(a + ridge[:, None, None] * np.eye(p))
    cov[fixed[:, :, None] | fixed[:, None, :]] = 0.0
    dof = np.maximum(used - np.count_nonzero(~fixed, axis=1), 1.0)
    chi2 = np.maximum(1.0, 2.0 * cost / dof)
    return cov * chi2[:, None, None], chi2, cost


def levenberg_marquardt(residuals, x0, *, prior=None, prior_target=None, loss="linear", loss_scale=1.0,
                        damping="global", damping0=1e-2, project=None, max_iter=20, tol=1e-4, max_retries=6,
                        cg_maxiter=30, cg_rtol=1e-2, covariance=False, callback=None):
    """Minimise ``E`` of the module docstring from ``x0``.

    Parameters
    ----------
    residuals : callable
        ``residuals(x, jacobian)``, see :func:`normal_equations`.
    x0 : (N, P) array_like
        Start (projected first).
    prior : (K, N*P) sparse matrix or PriorSystem, optional
        Prior rows ``R``; default none.
    prior_target : (K,) array_like, optional
        ``b`` (ignored with a ``PriorSystem``); default zeros.
    loss : {"linear", "cauchy"}
        Robust loss.
    loss_scale : float
        Scale of the Cauchy loss (standard deviations), > 0.
    damping : {"global", "per_block"}
        Damping rule.
    damping0 : float or (N,) array_like
        Starting damping factor, > 0; with the per-block rule also one per block
        (e.g. the ``damping`` of an earlier call, to continue it).
    project : callable, optional
        ``project(x)`` -> (N, P): maps a candidate onto the feasible set (may work in place).
    max_iter : int
        Most iterations (steps), >= 1.
    tol : float
        Relative change of E that counts as converged, >= 0.
    max_retries : int
        Step solves per iteration of the global rule, >= 1.
    cg_maxiter : int
        Conjugate-gradient iterations per step solve, >= 1.
    cg_rtol : float
        Relative residual at which conjugate gradients stop, > 0.
    covariance : bool
        Also compute :func:`block_covariance` at the solution.
    callback : callable, optional
        ``callback(iteration, cost, accepted_fraction)`` after every iteration
        (``accepted_fraction`` is 0 or 1 for the global rule).

    Returns
    -------
    LMResult

    Raises
    ------
    ValueError
        For a bad ``x0``, prior, loss, damping rule or numeric option.
    """
    x = np.array(x0, np.float64)
    if x.ndim != 2 or 0 in x.shape:
        raise ValueError(f"x0 must be a non-empty (N, P) array, got shape {x.shape}")
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}, got {loss!r}")
    if damping not in DAMPING:
        raise ValueError(f"damping must be one of {DAMPING}, got {damping!r}")
    lam0 = np.asarray(damping0, np.float64)
    if not (lam0.ndim == 0 or (damping == "per_block" and lam0.shape == (len(x),))) or not (
            np.all(np.isfinite(lam0)) and np.all(lam0 > 0)):
        raise ValueError(f"damping0 must be positive (one value, or one per block with the per-block rule), "
                         f"got {damping0!r}")
    for name, value in (("loss_scale", loss_scale), ("cg_rtol", cg_rtol)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be positive, got {value!r}")
    if not tol >= 0:
        raise ValueError(f"tol must be non-negative, got {tol!r}")
    for name, value in (("max_iter", max_iter), ("max_retries", max_retries), ("cg_maxiter", cg_maxiter)):
        if int(value) < 1:
            raise ValueError(f"{name} must be at least 1, got {value!r}")
    system = prior if isinstance(prior, PriorSystem) else PriorSystem(prior, prior_target, x.shape)
    if system.shape != x.shape:
        raise ValueError(f"prior is for blocks {system.shape}, x0 has {x.shape}")
    project = (lambda v: v) if project is None else project
    count, p = x.shape
    per_block = damping == "per_block"
    lo, hi = _DAMPING_RANGE
    lam = np.broadcast_to(lam0, (count,)).copy() if per_block else float(lam0)
    x = np.asarray(project(x), np.float64)

    def total(v):
        r = system.residual(v)
        data, _, _ = normal_equations(residuals, v, loss=loss, loss_scale=loss_scale, jacobian=False)
        return float(data.sum() + 0.5 * r @ r)

    data, hess, grad = normal_equations(residuals, x, loss=loss, loss_scale=loss_scale)
    r = system.residual(x)
    energy = float(data.sum() + 0.5 * r @ r)
    history, cg_counts, accepted, status, it = [energy], [], 0, 1, 0
    for it in range(1, int(max_iter) + 1):
        g = grad + (system.matrix.T @ r).reshape(count, p)
        diag = np.einsum("nii->ni", hess) + system.diagonal
        scale = np.maximum(diag, 1e-9 * max(float(diag.max()), 1e-30))
        if per_block:
            step = _solve(hess, system, lam[:, None] * scale, g, cg_maxiter, cg_rtol, cg_counts)
            cand = np.asarray(project(x + step), np.float64)
            data_new, _, _ = normal_equations(residuals, cand, loss=loss, loss_scale=loss_scale, jacobian=False)
            better = data_new + system.local_cost(cand) < data + system.local_cost(x)
            x = np.where(better[:, None], cand, x)
            data = np.where(better, data_new, data)
            lam = np.clip(np.where(better, lam / 3.0, lam * 4.0), lo, hi)
            accepted += int(better.sum())
            fraction = float(better.mean())
            if not better.any() and lam.min() >= hi:
                status = 2
            r = system.residual(x)
            new = float(data.sum() + 0.5 * r @ r)
        else:
            fraction, first = 0.0, None
            for _ in range(int(max_retries)):
                step = _solve(hess, system, lam * scale, g, cg_maxiter, cg_rtol, cg_counts)
                cand = np.asarray(project(x + step), np.float64)
                new = total(cand)
                first = new if first is None else first
                if new < energy:
                    fraction = 1.0
                    lam = max(lam / 3.0, lo)
                    break
                lam = min(lam * 4.0, hi)
            if fraction:
                x = cand
                accepted += 1
            else:
                # the least damped step not changing E either: x is stationary
                status = 0 if abs(first - energy) <= tol * max(abs(energy), 1e-300) else 2
                new = energy
        if per_block or fraction:
            history.append(new)
        if callback is not None:
            callback(it, new, fraction)
        if status == 2 or not (per_block or fraction):
            break
        if fraction and abs(energy - new) <= tol * max(abs(energy), 1e-300):
            status = 0
            break
        energy = new
        if it == int(max_iter):
            break
        data, hess, grad = normal_equations(residuals, x, loss=loss, loss_scale=loss_scale)
        r = system.residual(x)
    result = LMResult(x, status, STATUS_MESSAGES[status], history, it, accepted, lam, cg_counts,
                      data_cost=data if per_block else None)
    if covariance:
        result.covariance, result.chi2, _ = block_covariance(residuals, x, prior=system, loss=loss,
                                                             loss_scale=loss_scale)
    return result


def _solve(hess, system, damp, grad, maxiter, rtol, counts):
    """The damped step (N, P) by block-Jacobi preconditioned CG; appends its iteration count to ``counts``."""
    count, p = grad.shape
    size = count * p
    damp_flat = damp.ravel()
    diagonal = np.arange(count), np.arange(count + 1)
    data = sp.bsr_matrix((hess, *diagonal), shape=(size, size))
    inv = sp.bsr_matrix((np.linalg.inv(hess + (system.diagonal + damp)[:, :, None] * np.eye(p)), *diagonal),
                        shape=(size, size))

    def apply(v):
        v = v.ravel()
        return data @ v + system.hessian @ v + damp_flat * v

    def precondition(v):
        return inv @ v.ravel()

    done = [0]

    def tick(_):
        done[0] += 1

    step, _ = cg(LinearOperator((size, size), matvec=apply, dtype=np.float64), -grad.ravel(),
                 rtol=rtol, atol=0.0, maxiter=int(maxiter), M=LinearOperator((size, size), matvec=precondition,
                                                                              dtype=np.float64), callback=tick)
    counts.append(done[0])
    return step.reshape(count, p)
