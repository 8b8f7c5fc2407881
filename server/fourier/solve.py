"""The rig solver's front door: measurements and a calibrated rig in, GGX maps and confidence out.

Pipeline (the thesis, 5.2 and 5.3):

1. **Checks.** DC must be measured; saturated measurements are dropped
   (more than ``max_saturated`` of them is an error); per-texel noise weights
   :math:`W = 1 / \\sqrt{\\sigma^2 + (\\epsilon |z_{DC}|)^2}` (``model_error``
   epsilon: the Gaussian model's own accuracy, a few per cent, bounds how
   much any one measurement is trusted).
2. **Pyramid.** Measurements and texel positions are averaged 2 x 2 down to
   at most ``coarse_size`` texels per side.
3. **Initialisation read off the data** at the coarsest level: for each
   texel, every (roughness, normal tilt) pair of a small grid is tried on the
   low frequencies, with the albedos that fit best for it (per channel a
   two-unknown non-negative linear least-squares problem, in closed form);
   the best pair wins.
4. **Levenberg-Marquardt** (:mod:`server.fourier._lm`) at each level, in
   *frequency stages*: first only frequencies up to ``stages[0]`` (infinity
   norm), then more (``stages`` at the coarsest level, ``fine_stages`` at the
   intermediate ones, ``final_stages`` at the finest). Each texel is frozen
   once it settles, so a stage ends when every texel has (converged) or at
   its iteration budget. The phase of a glossy texel's response moves by
   :math:`|\\omega|` times the shift of its mirror point, so a normal off by
   half a degree already wraps the phase of frequency 40; adding frequencies
   gradually keeps every stage inside the basin of the next.
5. **Guided upsampling** to the next level's grid: near coarse-level edges
   each texel takes the best-fitting parameters among the bilinear
   interpolation and its 3 x 3 coarse neighbours (albedos re-fitted, held
   to the candidate's by the texel's prior precisions), then 4 again.
6. **Output**: an isotropic GGX :class:`~server.material.SVBRDF` and a
   confidence map in [0, 1] from the per-texel Laplace covariance of
   :func:`server.lm.block_covariance` (the texel's own data and pointwise
   priors, scaled by its reduced chi-square where that exceeds 1): the
   posterior standard deviations of the albedos, slopes and, where the
   specular albedo is not negligible, roughness,
   ``1 / sqrt(1 + sum_c (std_c / tol_c)^2)``.
"""

from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np
from threadpoolctl import threadpool_limits

from server.material import SVBRDF
from server.methods import FitResult

from . import _lm, model
from ._priors import Priors, edge_weights, prior_system
from .data import Measurements, RigDataError, check_frequencies, check_saturation
from .model import DIFFUSE, KURTOSIS, PARAMS, ROUGHNESS, SLOPES, SPECULAR
from .rig import Rig

STATUS_MESSAGES = {
    0: "converged",
    1: "stopped at the iteration budget",
}
"""Meaning of the solve's ``info["status"]``, which the finest level's last stage decides: 0, every texel
settled (its chi-square fell by less than :data:`server.fourier._lm.SETTLED` in a round of iterations);
1, some were still improving when that stage's iterations ran out (``info["message"]`` says how much)."""

DEFAULT_STAGES = ((4, 20), (10, 20), (None, 40))
"""(max frequency in infinity norm or None for all, LM iteration budget) per stage at the coarsest level.
Texels freeze as they settle (:func:`server.fourier._lm.levenberg_marquardt`), so the budgets are
generous: the few slow texels use them, the others stop after a few iterations."""

DEFAULT_FINE_STAGES = ((None, 60),)
"""Stages at the intermediate levels (their start, upsampled from a converged level, is close enough
for every frequency at once)."""

DEFAULT_FINAL_STAGES = ((None, 200),)
"""Stages at the finest level; with these budgets the simulator's samples converge (status 0)."""

CONFIDENCE_TOLERANCES = {"diffuse": 0.02, "specular": 0.02, "slope": 0.035, "roughness": 0.05}
"""Posterior standard deviations that bring the confidence to 1/sqrt(2), per quantity."""

_INIT_ROUGHNESS = (0.06, 0.1, 0.15, 0.22, 0.32, 0.45, 0.65, 0.9)
_INIT_SLOPES = np.linspace(-0.24, 0.24, 7)


@threadpool_limits.wrap(limits=1, user_api="blas")
def solve(measurements, rig, *, priors=None, coarse_size=32, stages=DEFAULT_STAGES, fine_stages=DEFAULT_FINE_STAGES,
          final_stages=DEFAULT_FINAL_STAGES, fit_kurtosis=False, model_error=0.02, max_saturated=0.25, chunk=4096, progress=None):
    """Recover per-texel GGX maps from rig measurements.

    Parameters
    ----------
    measurements : Measurements
        Rectified complex measurements (must include DC).
    rig : Rig
        The calibrated geometry and emission of the rig that took them.
    priors : Priors, optional
        Default ``Priors()``.
    coarse_size : int
        Largest side of the coarsest pyramid level (>= 4).
    stages, fine_stages, final_stages : sequence of (int or None, int)
        Frequency stages (max |omega| in infinity norm, LM iterations) at the
        coarsest, the intermediate and the finest level (a single-level solve
        uses ``stages``).
    fit_kurtosis : bool
        Fit the kurtosis per texel (else fixed at GGX's).
    model_error : float
        Relative accuracy assumed for the model (see the module notes), >= 0.
    max_saturated : float
        Largest tolerated fraction of saturated measurements.
    chunk : int
        Texels per vectorised Jacobian block (memory ~ chunk x 60 kB).
    progress : callable, optional
        ``progress(fraction, text)`` after every LM iteration.

    Returns
    -------
    server.methods.FitResult
        ``svbrdf``: isotropic GGX maps (diffuse, specular F0, roughness,
        normal) of the texel grid; ``extra_images``: ``confidence`` (H, W) in
        [0, 1] (see the module notes) and, with ``fit_kurtosis``,
        ``kurtosis``: the fitted width ratio of the wide slope Gaussian to
        GGX's, halved (0.5 = GGX tails); ``info``: timings, iterations and
        costs per level and stage, settings, ``status`` (a key of
        :data:`STATUS_MESSAGES`), ``message``, the confidence's mean and
        median, warnings.

    Raises
    ------
    RigDataError
        For missing DC, too many saturated measurements or bad arrays (a ValueError).
    ValueError
        For bad options.

    Notes
    -----
    BLAS runs single-threaded inside the solve: its calls here are small
    (per-texel 10 x 10 blocks, vectors of a few MB), and a second BLAS
    thread spinning between them cost more than it gave (the 128 x 128 mix:
    44 s of CPU with two threads, 25 s with one, on this 2-core machine).
    """
    start = time.perf_counter()
    if not isinstance(measurements, Measurements):
        raise ValueError(f"measurements must be Measurements, got {type(measurements).__name__}")
    if not isinstance(rig, Rig):
        raise ValueError(f"rig must be a Rig, got {type(rig).__name__}")
    priors = Priors() if priors is None else priors
    if not isinstance(priors, Priors):
        raise ValueError(f"priors must be Priors, got {type(priors).__name__}")
    if int(coarse_size) < 4:
        raise ValueError(f"coarse_size must be at least 4, got {coarse_size!r}")
    if not model_error >= 0:
        raise ValueError(f"model_error must be non-negative, got {model_error!r}")
    stages, fine_stages = _check_stages("stages", stages), _check_stages("fine_stages", fine_stages)
    final_stages = _check_stages("final_stages", final_stages)
    check_frequencies(measurements)
    saturated = check_saturation(measurements, max_fraction=max_saturated)
    if min(measurements.shape) < 2:
        raise RigDataError("bad_array", f"the texel grid must be at least 2 x 2, got {measurements.shape}")
    free = np.ones(len(PARAMS), bool)
    free[KURTOSIS] = bool(fit_kurtosis)

    levels = [measurements]
    while max(levels[-1].shape) > coarse_size and min(levels[-1].shape) >= 4:
        levels.append(_downsample(levels[-1]))
    levels = levels[::-1]
    plan = [stages] + [fine_stages] * max(0, len(levels) - 2) + ([final_stages] if len(levels) > 1 else [])
    n_total = sum(len(st) for st in plan)
    done = [0]
    info = {"levels": [], "settings": {"coarse_size": int(coarse_size), "stages": _jsonable_stages(stages),
                                       "fine_stages": _jsonable_stages(fine_stages),
                                       "final_stages": _jsonable_stages(final_stages), "fit_kurtosis": bool(fit_kurtosis),
                                       "model_error": float(model_error), "priors": dataclasses.asdict(priors)},
            "saturated_fraction": saturated, "warnings": []}
    u = None
    for depth, meas in enumerate(levels):
        t0 = time.perf_counter()
        prep_all = model.prepare(rig, meas.points, meas.frequencies)
        weight_all = _weights(meas, model_error)
        wh, wv = edge_weights(meas.z[:, :, _dc_first(meas.frequencies, 10)], edge_scale=priors.edge_scale)
        prior = prior_system(priors, meas.shape, wh, wv, free=free)
        level_info = {"shape": list(meas.shape), "stages": [], "prepare_s": time.perf_counter() - t0}
        if u is None:
            t_init = time.perf_counter()
            u = _initialise(prep_all, meas, weight_all)
            level_info["init_s"] = time.perf_counter() - t_init
        else:
            t_init = time.perf_counter()
            u = _guided_upsample(u, prep_all, meas, weight_all, prior.diagonal.reshape(meas.shape + (len(PARAMS),)))
            level_info["init_s"] = time.perf_counter() - t_init
        for cap, iters in plan[depth]:
            idx = _frequency_subset(meas.frequencies, cap)
            prep = _subset(prep_all, idx)

            def callback(it, cost, accepted, cap=cap, iters=iters):
                if progress is not None:
                    frac = (done[0] + it / iters) / n_total
                    progress(min(frac, 1.0), f"level {meas.shape[0]}x{meas.shape[1]}, frequencies <= "
                                             f"{'all' if cap is None else cap}: iteration {it}, "
                                             f"cost {cost:.4g}, {100 * accepted:.0f}% steps accepted")

            ts = time.perf_counter()
            u, lm_info = _lm.levenberg_marquardt(prep, meas.z[:, :, idx], weight_all[:, :, idx], u, prior,
                                                 free=free, max_iter=int(iters), chunk=chunk, callback=callback)
            done[0] += 1
            level_info["stages"].append({"max_frequency": cap, "frequencies": int(len(idx)),
                                         "time_s": time.perf_counter() - ts, **lm_info})
        ts = time.perf_counter()
        u, level_info["restarted"], rerun = _restart(prep_all, meas, weight_all, u, prior, free=free,
                                                     stage=plan[depth][-1], chunk=chunk)
        level_info["restart_s"] = time.perf_counter() - ts
        lm_info = lm_info if rerun is None else rerun
        level_info["time_s"] = time.perf_counter() - t0
        info["levels"].append(level_info)

    t_conf = time.perf_counter()
    cov = _lm.covariance_blocks(prep_all, u, meas.z, weight_all, prior, free=free, chunk=chunk)
    confidence = _confidence(u, cov, meas)
    info["confidence_s"] = time.perf_counter() - t_conf
    info["time_s"] = time.perf_counter() - start
    svbrdf = to_svbrdf(u)
    svbrdf.metadata.update(method="fourier", **rig.result_conventions())
    images = {"confidence": confidence}
    if fit_kurtosis:
        images["kurtosis"] = np.clip(np.exp(u[..., KURTOSIS]) / 2, 0, 1).astype(np.float32)
    status, message = _status(lm_info, meas.shape)
    info.update(status=status, message=message,
                confidence={"mean": float(confidence.mean()), "median": float(np.median(confidence))})
    return FitResult(svbrdf, extra_images=images, info=info)


def _status(lm_info, shape):
    """(code, plain-words message) of the solve from the finest level's last stage (``_lm`` info)."""
    code = {"converged": 0, "budget": 1}[lm_info["status"]]
    if code == 0:
        return code, STATUS_MESSAGES[code]
    return code, (f"{STATUS_MESSAGES[1]}, change below {lm_info['max_decrease']:.2g} in any texel's chi-square "
                  f"in the last round of iterations ({lm_info['unsettled']} of {shape[0] * shape[1]} texels "
                  f"still above the settling threshold {_lm.SETTLED})")


def to_svbrdf(params):
    """GGX maps of a parameter grid (H, W, P)."""
    u = np.asarray(params, np.float64)
    return SVBRDF(diffuse=np.clip(u[..., DIFFUSE], 0, 1), specular=np.clip(u[..., SPECULAR], 0, 1),
                  roughness=np.clip(u[..., ROUGHNESS], 0, 1), normal=model.normals(u[..., SLOPES]), model="ggx")


def from_svbrdf(svbrdf):
    """The parameter grid (H, W, P) of GGX maps (log kurtosis 0)."""
    n = svbrdf.normal.astype(np.float64)
    n = n / np.maximum(n[..., 2:], 1e-3)
    return np.concatenate([svbrdf.diffuse, svbrdf.specular, svbrdf.roughness[..., None], n[..., :2],
                           np.zeros(svbrdf.shape + (1,))], axis=-1).astype(np.float64)


def _check_stages(name, stages):
    try:
        out = [(None if cap is None else float(cap), int(iters)) for cap, iters in stages]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of (max frequency or None, iterations)") from None
    if not out or any(it < 1 or (cap is not None and cap < 0) for cap, it in out):
        raise ValueError(f"{name} must be non-empty, with iterations >= 1 and max frequencies >= 0")
    return out


def _jsonable_stages(stages):
    return [[cap, it] for cap, it in stages]


def _frequency_subset(frequencies, cap):
    if cap is None:
        return np.arange(len(frequencies))
    return np.flatnonzero(np.max(np.abs(frequencies), axis=1) <= cap)


def _dc_first(frequencies, cap):
    """Indices of the frequencies up to ``cap``, DC first."""
    idx = _frequency_subset(frequencies, cap)
    return np.concatenate([idx[np.all(frequencies[idx] == 0, 1)], idx[~np.all(frequencies[idx] == 0, 1)]])


def _subset(prep, idx):
    return prep._replace(frequencies=prep.frequencies[idx], kd=prep.kd[:, idx])


def _weights(meas, model_error):
    """Per-measurement weights (H, W, J, 3): validity / sqrt(sigma^2 + (eps |z_DC|)^2)."""
    dc = np.abs(meas.z[:, :, meas.index((0, 0))]).astype(np.float64)             # (H, W, 3)
    sigma = np.ones(dc.shape) if meas.sigma is None else meas.sigma.astype(np.float64)
    w = 1.0 / np.sqrt(sigma ** 2 + (model_error * dc) ** 2)
    w = np.broadcast_to(w[:, :, None, :], meas.z.shape).copy()
    if meas.valid is not None:
        w *= meas.valid[..., None]
    return w


def _area(arr, shape):
    rows, cols = shape
    flat = arr.reshape(arr.shape[0], arr.shape[1], -1).astype(np.float64)
    out = np.stack([cv2.resize(flat[..., c], (cols, rows), interpolation=cv2.INTER_AREA)
                    for c in range(flat.shape[-1])], axis=-1)
    return out.reshape((rows, cols) + arr.shape[2:])


def _downsample(meas):
    """The next pyramid level: 2 x 2 area averages (sigma halves, validity needs every source texel)."""
    rows, cols = meas.shape
    shape = ((rows + 1) // 2, (cols + 1) // 2)
    z = _area(meas.z.real, shape) + 1j * _area(meas.z.imag, shape)
    valid = None if meas.valid is None else _area(meas.valid.astype(np.float64), shape) > 0.999
    sigma = None if meas.sigma is None else _area(meas.sigma, shape) / 2
    return Measurements(z, meas.frequencies, _area(meas.points, shape), sigma, valid)


def _upsample(u, shape):
    rows, cols = shape
    return np.stack([cv2.resize(u[..., c], (cols, rows), interpolation=cv2.INTER_LINEAR)
                     for c in range(u.shape[-1])], axis=-1)


def _guided_upsample(u, prep_all, meas, weight_all, anchor, *, cap=4):
    """Upsample the parameters; near coarse edges each texel takes the best-fitting of its 3 x 3 coarse neighbours.

    Every candidate's albedos are re-fitted in closed form (:func:`_albedo_fit`)
    on the frequencies up to ``cap``, so a texel next to a material edge picks
    the side it belongs to instead of a bilinear blend of both (``cap`` 4, 17
    frequencies, chooses as well as 10, 29 frequencies, at 60% of the cost: on the
    64 x 64 mix with noise, diffuse RMSE 0.054 / 0.053, relighting 0.031 / 0.042,
    now that the level runs to convergence; plain bilinear upsampling: 0.108). The re-fit is
    anchored to the candidate's own albedos with the precisions ``anchor``
    (H, W, P), the diagonal of the prior Hessian: the texel is held as its
    priors would hold it if its neighbours had the candidate's values, so the
    smoothness weights (which the data lowers at likely edges) decide how
    freely it may move. Without the anchor, a texel whose diffuse / specular
    split the data cannot tell apart (a dull, broad lobe) takes a split
    fitted to its own noise, and the non-negativity of the albedos turns that
    noise into a bias (lower diffuse, higher specular) that the fine levels,
    whose steps along such flat valleys are small, do not undo.
    Texels whose coarse neighbourhood is uniform (every parameter within
    :data:`_UNIFORM` of the centre) keep the bilinear value without a test.
    """
    rows, cols = meas.shape
    count = rows * cols
    coarse = u.shape[:2]
    r = np.minimum(np.arange(rows) * coarse[0] // rows, coarse[0] - 1)
    c = np.minimum(np.arange(cols) * coarse[1] // cols, coarse[1] - 1)
    out = _upsample(u, meas.shape).reshape(count, -1)
    padded = np.pad(u, ((1, 1), (1, 1), (0, 0)), mode="edge")
    spread = np.zeros(coarse)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            shifted = padded[1 + dr:1 + dr + coarse[0], 1 + dc:1 + dc + coarse[1]]
            spread = np.maximum(spread, np.max(np.abs(shifted - u) / _UNIFORM, axis=-1))
    todo = np.flatnonzero((spread[r[:, None], c[None, :]] > 1).reshape(-1))
    if todo.size == 0:
        return out.reshape(rows, cols, -1)
    idx = _frequency_subset(meas.frequencies, cap)
    prep = _subset(prep_all, idx)
    z = meas.z[:, :, idx].reshape(count, len(idx), 3)[todo].astype(np.complex128)
    w = weight_all[:, :, idx].reshape(count, len(idx), 3)[todo]
    anchor = anchor.reshape(count, -1)[todo]
    best_params = out[todo].copy()
    best = _candidate_cost(prep, best_params, z, w, anchor, todo)
    tr, tc = np.divmod(todo, cols)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            rr = np.clip(r[tr] + dr, 0, coarse[0] - 1)
            cc = np.clip(c[tc] + dc, 0, coarse[1] - 1)
            cand = u[rr, cc].copy()
            cost = _candidate_cost(prep, cand, z, w, anchor, todo)
            better = cost < best
            best_params[better] = cand[better]
            best = np.where(better, cost, best)
    out[todo] = best_params
    return out.reshape(rows, cols, -1)


_UNIFORM = np.array([0.06] * 6 + [0.06, 0.04, 0.04, 0.1])
"""Per-parameter differences below which a coarse neighbourhood counts as uniform (guided upsampling)."""


def _candidate_cost(prep, cand, z, w, anchor, index=slice(None)):
    """Cost of parameter candidates (N, P) of texels ``index``, albedos re-fitted in place, anchored (N, P)."""
    n = model.normals(cand[:, SLOPES])
    diffuse = np.einsum("njc,nc->nj", prep.kd[index], n)
    spec_a, spec_b = model.specular(prep, cand[:, SLOPES], cand[:, ROUGHNESS], cand[:, KURTOSIS], index=index)
    held = (cand[:, DIFFUSE], cand[:, SPECULAR], anchor[:, DIFFUSE], anchor[:, SPECULAR])
    rho_d, rho_s, cost = _albedo_fit(diffuse, spec_a, spec_b, z, w, anchor=held)
    cand[:, DIFFUSE] = rho_d
    cand[:, SPECULAR] = rho_s
    return cost


def _initialise(prep_all, meas, weight_all, texels=None):
    """Grid search over (roughness, slopes) on frequencies <= 4, albedos by non-negative least squares.

    Returns (H, W, P), or (len(texels), P) for some texels (flat indices).
    """
    idx = _frequency_subset(meas.frequencies, 4)
    prep = _subset(prep_all, idx)
    rows, cols = meas.shape
    z = meas.z[:, :, idx].reshape(rows * cols, len(idx), 3).astype(np.complex128)
    w = weight_all[:, :, idx].reshape(rows * cols, len(idx), 3)
    if texels is not None:
        prep, z, w = prep.take(texels), z[texels], w[texels]
    count = len(z)
    best = np.full(count, np.inf)
    u = np.zeros((count, len(PARAMS)))
    for q1 in _INIT_SLOPES:
        for q2 in _INIT_SLOPES:
            q = np.broadcast_to([q1, q2], (count, 2))
            n = model.normals(q)
            diffuse = np.einsum("njc,nc->nj", prep.kd, n)
            spec_a, spec_b = model.specular(prep, np.broadcast_to(q, (len(_INIT_ROUGHNESS), count, 2)),
                                            np.repeat(np.array(_INIT_ROUGHNESS)[:, None], count, 1),
                                            np.zeros((len(_INIT_ROUGHNESS), count)))
            for k, r in enumerate(_INIT_ROUGHNESS):
                rho_d, rho_s, cost = _albedo_fit(diffuse, spec_a[k], spec_b[k], z, w)
                better = cost < best
                best = np.where(better, cost, best)
                u[better, DIFFUSE] = rho_d[better]
                u[better, SPECULAR] = rho_s[better]
                u[better, ROUGHNESS] = r
                u[better, SLOPES] = [q1, q2]
    return u if texels is not None else u.reshape(rows, cols, len(PARAMS))


RESTART = 10.0
"""A texel whose data chi-square ends above this many times the level's median is started again from
the grid search (:func:`_restart`): a local minimum (e.g. a steep facet that the coarse level averaged
into a bright diffuse texel, upsampled with no specular left to pull it back)."""


def _data_cost(prep, z, w, u, chunk):
    """Per-texel data chi-square (N,) of parameters u (N, P)."""
    out = np.empty(len(u))
    for start in range(0, len(u), chunk):
        sl = slice(start, min(len(u), start + chunk))
        out[sl] = np.sum(np.abs((model.predict(prep, u[sl], index=sl) - z[sl]) * w[sl]) ** 2, axis=(1, 2))
    return out


def _restart(prep_all, meas, weight_all, u, prior, *, free, stage, chunk):
    """Start the level's outliers (:data:`RESTART`) again from the grid search and rerun its last stage.

    A restarted texel keeps its new values only where its chi-square fell. Returns u, the count and the
    rerun's ``_lm`` info (None without restarts).
    """
    count = meas.shape[0] * meas.shape[1]
    z = meas.z.reshape(count, len(meas.frequencies), 3)
    w = weight_all.reshape(z.shape)
    flat = u.reshape(count, -1)
    cost = _data_cost(prep_all, z, w, flat, chunk)
    texels = np.flatnonzero(cost > RESTART * np.median(cost))
    if texels.size == 0:
        return u, 0, None
    start = flat.copy()
    start[texels] = _initialise(prep_all, meas, weight_all, texels)
    idx = _frequency_subset(meas.frequencies, stage[0])
    new, info = _lm.levenberg_marquardt(_subset(prep_all, idx), meas.z[:, :, idx], weight_all[:, :, idx],
                                        start.reshape(u.shape), prior, free=free, max_iter=int(stage[1]), chunk=chunk)
    new = new.reshape(count, -1)
    worse = texels[_data_cost(prep_all.take(texels), z[texels], w[texels], new[texels], chunk) >= cost[texels]]
    new[worse] = flat[worse]
    return new.reshape(u.shape), int(texels.size), info


def _albedo_fit(d, a, b, z, w, *, anchor=None):
    """Per texel and channel, min over x, y in [0, 1] of the albedo cost: x (N, 3), y (N, 3), cost (N,).

    The cost is :math:`|w (x d + y a + b - z)|^2`, plus, with ``anchor`` =
    (x0, y0, px, py) (each (N, 3)), the Gaussian anchor
    :math:`p_x (x - x_0)^2 + p_y (y - y_0)^2`. The two-unknown problem is
    solved in closed form, then on each edge of the non-negative quadrant.
    """
    w2 = w * w
    t = z - b[..., None]
    dd = np.sum(w2 * np.abs(d[..., None]) ** 2, axis=1)
    aa = np.sum(w2 * np.abs(a[..., None]) ** 2, axis=1)
    da = np.sum(w2 * (np.conj(d) * a)[..., None], axis=1).real
    dt = np.sum(w2 * (np.conj(d)[..., None] * t), axis=1).real
    at = np.sum(w2 * (np.conj(a)[..., None] * t), axis=1).real
    tt = np.sum(w2 * np.abs(t) ** 2, axis=1)
    if anchor is not None:
        x0, y0, px, py = anchor
        dd, aa = dd + px, aa + py
        dt, at = dt + px * x0, at + py * y0
        tt = tt + px * x0 * x0 + py * y0 * y0
    det = dd * aa - da * da
    safe = np.where(np.abs(det) > 1e-30, det, 1e-30)
    x = (aa * dt - da * at) / safe
    y = (dd * at - da * dt) / safe
    only_x = np.clip(dt / np.maximum(dd, 1e-30), 0, None)
    only_y = np.clip(at / np.maximum(aa, 1e-30), 0, None)
    x_neg, y_neg = x < 0, y < 0
    x = np.where(x_neg, 0.0, np.where(y_neg, only_x, x))
    y = np.where(y_neg, 0.0, np.where(x_neg, only_y, y))
    x, y = np.clip(x, 0, 1), np.clip(y, 0, 1)
    cost = tt - 2 * x * dt - 2 * y * at + x * x * dd + y * y * aa + 2 * x * y * da
    return x, y, cost.sum(axis=1)


def _confidence(u, cov, meas):
    """Confidence in [0, 1] from the posterior standard deviations of :func:`server.lm.block_covariance`."""
    var = np.diagonal(cov, axis1=-2, axis2=-1)
    tol = CONFIDENCE_TOLERANCES
    ratio = (var[..., DIFFUSE].sum(-1) / tol["diffuse"] ** 2 + var[..., SPECULAR].sum(-1) / tol["specular"] ** 2
             + var[..., SLOPES].sum(-1) / tol["slope"] ** 2)
    specular = u[..., SPECULAR].mean(-1) > 0.02
    ratio = ratio + np.where(specular, var[..., ROUGHNESS] / tol["roughness"] ** 2, 0.0)
    conf = 1.0 / np.sqrt(1.0 + ratio)
    if meas.valid is not None:
        conf = conf * meas.valid.mean(axis=-1)
    return conf.astype(np.float32)
