"""The unknowns texels share: exposures, vignetting and the flash offset; each material's specular and roughness.

Shared unknowns ``y``: ``log eps_i`` of photos 2..N (the first photo's
exposure is 1: the scene's overall scale is unknown, albedos are relative);
the vignetting ``k`` of the lens, the same for every photo (one phone),
where the observations know their pixels' radii
(:mod:`~server.multiflash._fit_model`; a texel seen near the centre of one
photo and near the corner of another pins it, and a fit without it reads
the photos' fall-off toward their corners as a wide specular lobe); and,
when the flash positions are not given, the flash offset ``o`` in
camera axes (x, y; its z stays the nominal one), the same for every photo:
photo i's flash is at ``eye_i + R_i^T o``.

**A Gauss-Newton step on the total cost** (:func:`shared_step`). Alternating
closed-form exposures with the per-texel fit converges slowly (a wrong
exposure is shared out between the photo and the maps, which take a 1/N
part of it each round), so the step is Gauss-Newton for ``y`` and every
texel's diffuse ``x = (d0, d1, d2)`` jointly, the texels eliminated (Schur
complement): with per-texel blocks ``H_xx``, couplings ``H_xy``, gradients
``g_x`` (the data under the Cauchy IRLS weights plus the pointwise prior)
and the sums ``H_yy``, ``g_y``,

.. math::

    S = H_{yy} - \\sum_t H_{xy,t}^T H_{xx,t}^{-1} H_{xy,t}, \\qquad
    (S + \\mu\\, \\mathrm{diag} S)\\, \\delta y = -\\Big(g_y - \\sum_t H_{xy,t}^T H_{xx,t}^{-1} g_{x,t}\\Big),

    \\delta x_t = -H_{xx,t}^{-1} (g_{x,t} + H_{xy,t}\\, \\delta y).

The texels' specular, roughness and slopes are held (the per-texel fit
moves them between steps): a flash offset moves every photo's light by about
the same world vector, which a tilt of every texel's normal would explain
as well, locally, and a texel's poorly known specular lobe would partly
absorb; the sample is flat (the fit removes slow heights from the normals,
:func:`server.material.heights.integrable_slopes`), so the offset is what
the flattened normals leave unexplained, while the diffuse, nearly linear,
follows the exposures exactly. ``de/d log eps_i`` is the scaled rendering
itself, ``de/dk`` that times ``-rho**2 / v``; ``de/do`` is a central difference of the renderer in the flash
position (step :data:`OFFSET_STEP` of the camera distance). The step is
kept when the total cost falls, else ``mu`` grows tenfold (at most four
tries). The offset stays within :data:`OFFSET_RANGE` of the mean camera
distance, the vignetting within :data:`VIGNETTING_RANGE`.

**A cluster's specular and roughness** (:func:`cluster_step`) are fitted the
same way to all its texels' observations at once: every texel of cluster c
takes the cluster's ``(s0, z)``, its other unknowns (diffuse, slopes,
anisotropy) are eliminated, and the reduced 2 x 2 systems are summed per
cluster, ``S_c = sum_{t in c} (H_yy - H_xy^T H_xx^-1 H_xy)_t``; each cluster
keeps its damped step when its own cost falls (per-cluster damping, as
:mod:`server.lm`'s per-block rule). The Cauchy loss makes this a robust
estimate: texels the cluster's lobe does not explain weigh little.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server import lm
from server.material import parameters

__all__ = ["OFFSET_RANGE", "OFFSET_STEP", "VIGNETTING_RANGE", "SharedState", "total_cost", "shared_step",
           "cluster_step"]

OFFSET_RANGE = 0.05
"""Largest flash offset along each camera axis, as a fraction of the mean camera distance."""
OFFSET_STEP = 1e-4
"""Finite-difference step of the flash offset, as a fraction of the mean camera distance."""
VIGNETTING_RANGE = (-0.3, 0.7)
"""Range of the vignetting ``k`` (``v = 1 - k rho**2``; phones' corrected JPEGs: near 0, an uncorrected lens: 0.3 to
0.6, an over-correcting one below 0)."""
_TRIES = 4


@dataclasses.dataclass
class SharedState:
    """Exposures and flash positions of the photos.

    Attributes
    ----------
    exposures : (N,) ndarray
        ``eps_i``, the first 1.
    eyes : (N, 3) ndarray
    rotations : (N, 3, 3) ndarray
        World to camera.
    offset : (3,) ndarray or None
        Flash offset in camera axes (world units); None when the flash positions are given.
    given : (N, 3) ndarray
        The flash positions as given (used when ``offset`` is None).
    vignetting : float or None
        ``k``; None when it is not fitted (held at 0).
    """

    exposures: np.ndarray
    eyes: np.ndarray
    rotations: np.ndarray
    offset: np.ndarray | None
    given: np.ndarray
    vignetting: float | None = None

    @property
    def distance(self):
        """Mean camera distance to the map's centre."""
        return float(np.mean(np.linalg.norm(self.eyes, axis=1)))

    def lights(self):
        """Flash positions (N, 3): ``eye + R^T offset``, or as given."""
        if self.offset is None:
            return self.given.copy()
        return self.eyes + np.einsum("nki,k->ni", self.rotations, self.offset)

    def clip_offset(self):
        """Keep the offset's x and y within :data:`OFFSET_RANGE` (in place); True where a limit was hit."""
        limit = OFFSET_RANGE * self.distance
        hit = bool(np.any(np.abs(self.offset[:2]) >= limit))
        self.offset[:2] = np.clip(self.offset[:2], -limit, limit)
        return hit

    def vignetting_at_limit(self):
        """True where the fitted vignetting sits on an end of :data:`VIGNETTING_RANGE`."""
        return self.vignetting is not None and not VIGNETTING_RANGE[0] < self.vignetting < VIGNETTING_RANGE[1]


def total_cost(problem, x, weight, target):
    """Data cost plus pointwise prior cost of unknowns ``x`` (n, P) (:mod:`server.lm`'s E)."""
    loss, scale = problem.loss
    data, _, _ = lm.normal_equations(problem.residuals, x, loss=loss, loss_scale=scale, jacobian=False)
    return float(data.sum() + 0.5 * np.sum((weight * (x - target)) ** 2))


def _normal_blocks(problem, x, weight, target, state, fit_offset):
    """``H_xx`` (n, P, P), ``H_xy`` (n, P, S), ``g_x`` (n, P), ``H_yy`` (S, S), ``g_y`` (S,) (module docstring)."""
    count = len(problem.eyes)
    vignetting = state.vignetting is not None and problem.lens is not None
    size = count - 1 + int(vignetting) + (2 if fit_offset else 0)
    theta = problem.theta(x)
    n, p = x.shape
    hxx, hxy, gx = np.zeros((n, p, p)), np.zeros((n, p, size)), np.zeros((n, p))
    hyy, gy = np.zeros((size, size)), np.zeros(size)
    _, cauchy = problem.loss
    step = OFFSET_STEP * state.distance
    for i in range(count):
        index, e, jac, active = problem.photo(i, theta, jacobian=True)
        jy = np.zeros(e.shape + (size,))
        if i > 0:
            jy[..., i - 1] = active
        if vignetting:
            rho2 = problem.radii[i][index] ** 2
            jy[..., count - 1] = -active * (rho2 / problem.lens[i][index])[:, None]
        if fit_offset:
            jy[..., size - 2:] = problem.offset_derivative(i, theta, state.rotations[i], step)
        w = np.ones_like(e) if problem.noise.cauchy is None else 1.0 / (1.0 + e * e / cauchy ** 2)
        jw, jyw = jac * w[..., None], jy * w[..., None]
        hxx[index] += np.einsum("mkp,mkq->mpq", jw, jac)
        hxy[index] += np.einsum("mkp,mks->mps", jw, jy)
        gx[index] += np.einsum("mkp,mk->mp", jw, e)
        hyy += np.einsum("mks,mkt->st", jyw, jy)
        gy += np.einsum("mks,mk->s", jyw, e)
    w2 = weight ** 2
    hxx[:, np.arange(p), np.arange(p)] += w2
    gx += w2 * (x - target)
    return hxx, hxy, gx, hyy, gy


def shared_step(problem, x, weight, target, state, *, fit_offset):
    """One damped Gauss-Newton step of the shared unknowns and the texels (module docstring).

    Parameters
    ----------
    problem : TexelProblem
        Its ``exposures`` and ``lights`` are updated with ``state``.
    x : (n, P) ndarray
        Unknowns of every texel.
    weight, target : (n, P) ndarray
        The pointwise prior.
    state : SharedState
        Updated in place when the step is kept; its vignetting is fitted
        unless None (or the problem has no radii).
    fit_offset : bool
        Also the flash offset (needs ``state.offset``).

    Returns
    -------
    x : (n, P) ndarray
    cost : (float, float)
        Total cost before and after.
    """
    hxx, hxy, gx, hyy, gy = _normal_blocks(problem, x, weight, target, state, fit_offset)
    index = problem.layout.index
    free = np.array([k for k in range(x.shape[1]) if k not in (index["p"], index["q"])])
    hxx, hxy, gx = hxx[:, free][:, :, free], hxy[:, free], gx[:, free]
    p = len(free)
    diag = np.einsum("npp->np", hxx)
    ridge = 1e-9 * np.maximum(diag.max(axis=1), 1e-12)[:, None] + 1e-12
    inverse = np.linalg.inv(hxx + (ridge[:, :, None] * np.eye(p)))
    ihxy = inverse @ hxy
    igx = np.einsum("npq,nq->np", inverse, gx)
    schur = hyy - np.einsum("nps,npt->st", hxy, ihxy)
    rhs = gy - np.einsum("nps,np->s", hxy, igx)
    before = total_cost(problem, x, weight, target)
    exposures, offset, k = state.exposures.copy(), None if state.offset is None else state.offset.copy(), \
        state.vignetting
    vignetting = k is not None and problem.lens is not None
    count = len(exposures)
    mu = 1e-3
    for _ in range(_TRIES):
        damped = schur + mu * np.diag(np.diag(schur)) + 1e-12 * np.eye(len(rhs))
        dy = -np.linalg.solve(damped, rhs)
        dx = np.zeros_like(x)
        dx[:, free] = -(igx + ihxy @ dy)
        state.exposures = exposures.copy()
        state.exposures[1:] *= np.exp(np.clip(dy[:count - 1], -1.0, 1.0))
        if vignetting:
            state.vignetting = float(np.clip(k + dy[count - 1], *VIGNETTING_RANGE))
            problem.set_vignetting(state.vignetting)
        if fit_offset:
            state.offset = offset.copy()
            state.offset[:2] += dy[len(dy) - 2:]
            state.clip_offset()
        problem.exposures, problem.lights = state.exposures, state.lights()
        candidate = problem.project(x + dx)
        after = total_cost(problem, candidate, weight, target)
        if after < before:
            return candidate, (before, after)
        mu *= 10.0
    state.exposures, state.offset, state.vignetting = exposures, offset, k
    problem.exposures, problem.lights = state.exposures, state.lights()
    if vignetting:
        problem.set_vignetting(k)
    return x, (before, before)


def cluster_step(problem, x, weight, target, labels, values, *, iterations):
    """Each cluster's ``(s0, z)`` fitted to its texels' observations (module docstring).

    Parameters
    ----------
    problem : TexelProblem
    x : (n, P) ndarray
        Unknowns of every texel (their own ``s0`` and ``z`` are ignored).
    weight, target : (n, P) ndarray
        The pointwise prior of the other unknowns (that of ``s0`` and ``z`` is ignored).
    labels : (n,) ndarray of int
        Cluster of every texel.
    values : (K, 2) ndarray
        Start: log F0 level and roughness logit of every cluster.
    iterations : int
        Gauss-Newton steps.

    Returns
    -------
    (K, 2) ndarray
    """
    index = problem.layout.index
    columns = [index["s0"], index["z"]]
    others = np.array([k for k in range(x.shape[1]) if k not in columns])
    loss, scale = problem.loss
    count = len(values)
    values = np.array(values, np.float64)
    mu = np.full(count, 1e-2)
    w2 = (weight ** 2)[:, others]

    def shared(v):
        out = x.copy()
        out[:, columns] = v[labels]
        return problem.project(out)

    def costs(xc, data):
        prior = 0.5 * np.sum(w2 * (xc[:, others] - target[:, others]) ** 2, axis=1)
        return np.bincount(labels, data + prior, minlength=count)

    for _ in range(int(iterations)):
        xc = shared(values)
        data, hess, grad = lm.normal_equations(problem.residuals, xc, loss=loss, loss_scale=scale)
        before = costs(xc, data)
        hxx = hess[:, others][:, :, others]
        hxx[:, np.arange(len(others)), np.arange(len(others))] += w2 + 1e-9
        hxy, hyy = hess[:, others][:, :, columns], hess[:, columns][:, :, columns]
        gx = grad[:, others] + w2 * (xc[:, others] - target[:, others])
        solved = np.linalg.solve(hxx, np.concatenate([hxy, gx[:, :, None]], axis=2))
        reduced = hyy - np.einsum("npa,npb->nab", hxy, solved[:, :, :2])
        rhs = grad[:, columns] - np.einsum("npa,np->na", hxy, solved[:, :, 2])
        system, gradient = np.zeros((count, 2, 2)), np.zeros((count, 2))
        np.add.at(system, labels, reduced)
        np.add.at(gradient, labels, rhs)
        damped = system + (mu[:, None, None] * np.einsum("kaa->ka", system)[:, :, None] + 1e-12) * np.eye(2)
        step = -np.linalg.solve(damped, gradient[:, :, None])[:, :, 0]
        candidate = np.column_stack([np.clip(values[:, 0] + step[:, 0], *parameters.LOG_SPECULAR_RANGE),
                                     np.clip(values[:, 1] + step[:, 1], *parameters.Z_RANGE)])
        xn = shared(candidate)
        after = costs(xn, lm.normal_equations(problem.residuals, xn, loss=loss, loss_scale=scale, jacobian=False)[0])
        better = after < before
        values = np.where(better[:, None], candidate, values)
        mu = np.clip(np.where(better, mu / 3.0, mu * 4.0), 1e-7, 1e7)
    return values
