"""The one-shot optimisation: the objective of one level and L-BFGS with an early stop."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from server.material import render, render_with_vjp
from server.oneshot._data import ColourTerm, TileTransform, make_descriptor
from server.oneshot._maps import Layout
from server.oneshot._precondition import make_preconditioner
from server.oneshot._priors import StationarityPrior

SPECULAR = {"rgb": 3, "grey": 1}

START_CHROMA = 0.3
"""Share of the starting noise of the diffuse channels that differs between them."""
START_TILE_NOISE = 0.1
"""Share of the starting noise on the albedos of a start tile cut from the photo."""
GREY_DIELECTRIC_WEIGHT = 0.5
"""Weight of the pull of an RGB specular toward grey on the start tile's dielectric texels (:class:`Objective`)."""


@dataclasses.dataclass
class _Level:
    """One scale of the coarse-to-fine fit."""

    factor: int
    size: int
    points: np.ndarray        # (K * S, S, 3)
    photo_tiles: np.ndarray   # (K, S, S, 3)
    layout: Layout
    precond: object
    transform: TileTransform
    descriptor: object
    colour: ColourTerm | None
    prior: StationarityPrior | None
    dielectric: np.ndarray | None = None     # (S, S) share of dielectric texels of the start tile, RGB specular only


def _block_mean(a, factor):
    """Average of factor x factor blocks over axes 1 and 2 of (K, S, S, C)."""
    if factor == 1:
        return a
    k, rows, cols, c = a.shape
    return a.reshape(k, rows // factor, factor, cols // factor, factor, c).mean(axis=(2, 4))


def tile_shifts(count, size):
    """(K, 2) circular shifts (rows, cols) of the solution tile in each photo tile's rendering.

    The k-th rendering shows the periodic tile rolled by about ``(0.618 k, 0.382 k)`` tiles, so
    that its wrap-around seams fall inside some renderings: the descriptor sees them, and the tile
    comes out seamless (the Gram statistics do not care where the tile starts).
    """
    k = np.arange(count)[:, None]
    return (np.round(np.mod(k * np.array([0.618034, 0.381966]), 1.0) * size).astype(int)) % size


def _stack(svbrdf, shifts):
    """The tile's maps, rolled by each shift, stacked down the rows (one block per photo tile)."""
    return svbrdf.replace(**{name: np.concatenate([np.roll(value, tuple(shift), axis=(0, 1)) for shift in shifts])
                             for name, value in svbrdf.maps().items()})


def _fold(grad, shifts):
    """The adjoint of :func:`_stack`: the blocks of a stacked gradient rolled back and summed."""
    blocks = grad.reshape((len(shifts), grad.shape[0] // len(shifts)) + grad.shape[1:])
    return sum(np.roll(block, tuple(-shift), axis=(0, 1)) for block, shift in zip(blocks, shifts))


class Objective:
    """Total loss and gradient in the preconditioned variables at one level, with timings.

    The loss is the descriptor's data term, the colour term, the stationarity
    priors and, with an RGB specular and a start tile whose materials were
    decided (:mod:`server.oneshot._start_tile`), the pull toward grey of the
    dielectric texels' specular: :data:`GREY_DIELECTRIC_WEIGHT` times the mean
    over texels of ``w * sum_c (log s_c - mean_c log s_c)^2``, w the share of
    dielectric texels there (a metal's F0 is coloured, a dielectric's is not).
    """

    def __init__(self, level, problem, *, model, prior_weight, colour_weight):
        self.level = level
        self.problem = problem
        self.model = model
        self.prior_weight = prior_weight
        self.colour_weight = colour_weight
        self.count = len(problem.origins)
        self.shifts = tile_shifts(self.count, level.size)
        self.timings = {"descriptor_s": 0.0, "render_s": 0.0, "colour_s": 0.0, "prior_s": 0.0, "objective_s": 0.0,
                        "evaluations": 0}
        self.last = {}
        self._cache = (None, None)

    def maps(self, x):
        u = self.level.precond.forward(np.asarray(x, np.float64))
        svbrdf, prior_channels = self.level.layout.svbrdf(u, model=self.model)
        return u, svbrdf, prior_channels

    def render_tiles(self, svbrdf):
        """(K, S, S, 3) linear renderings of the tile under every photo tile's lighting."""
        size = self.level.size
        rad = render(_stack(svbrdf, self.shifts), self.level.points, self.problem.eye, self.problem.light,
                     model=self.model, dtype=np.float64)
        return rad.reshape(self.count, size, size, 3)

    def render_with_vjp(self, svbrdf):
        """``render_tiles`` and a function from d loss / d renderings (K * S, S, 3) to tile-shaped map gradients."""
        size = self.level.size
        rad, vjp = render_with_vjp(_stack(svbrdf, self.shifts), self.level.points, self.problem.eye,
                                   self.problem.light, model=self.model, dtype=np.float64)

        def tile_vjp(grad_rad):
            return {name: _fold(g, self.shifts) for name, g in vjp(grad_rad).items()}

        return rad.reshape(self.count, size, size, 3), tile_vjp

    def __call__(self, x):
        if self._cache[0] is not None and np.array_equal(self._cache[0], x):
            return self._cache[1]
        start = time.perf_counter()
        value = self._evaluate(x)
        self.timings["objective_s"] += time.perf_counter() - start
        self._cache = (np.array(x, copy=True), value)
        return value

    def _evaluate(self, x):
        level = self.level
        u, svbrdf, prior_channels = self.maps(x)
        start = time.perf_counter()
        rad, tile_vjp = self.render_with_vjp(svbrdf)
        self.timings["render_s"] += time.perf_counter() - start
        start = time.perf_counter()
        losses, grad_t = level.descriptor(level.transform(rad))
        self.timings["descriptor_s"] += time.perf_counter() - start
        start = time.perf_counter()
        grad_rad = level.transform.backward(rad, grad_t)
        colour, colour_parts = 0.0, {}
        if level.colour is not None and self.colour_weight > 0:
            colour_start = time.perf_counter()
            colour_losses, colour_grad, colour_parts = level.colour(rad)
            colour = self.colour_weight * float(np.sum(colour_losses))
            grad_rad = grad_rad + self.colour_weight * colour_grad
            self.timings["colour_s"] += time.perf_counter() - colour_start
        grads = tile_vjp(grad_rad.reshape(-1, level.size, 3))
        self.timings["render_s"] += time.perf_counter() - start
        start = time.perf_counter()
        if level.prior is not None and self.prior_weight > 0:
            prior, prior_grad, terms = level.prior(prior_channels)
            prior, prior_grad = self.prior_weight * prior, self.prior_weight * prior_grad
        else:
            prior, prior_grad, terms = 0.0, np.zeros_like(prior_channels), {}
        g_u = level.layout.backward(u, svbrdf, grads, prior_grad)
        if level.dielectric is not None:
            first = level.layout.groups.index("specular")
            departure = u[first:first + 3] - u[first:first + 3].mean(axis=0)
            scale = GREY_DIELECTRIC_WEIGHT / level.dielectric.size
            prior += scale * float(np.sum(level.dielectric * departure ** 2))
            g_u[first:first + 3] += 2.0 * scale * level.dielectric * departure
        g_x = level.precond.adjoint(g_u)
        self.timings["prior_s"] += time.perf_counter() - start
        self.timings["evaluations"] += 1
        data = float(np.sum(losses))
        self.last = {"data": data, "colour": colour, "prior": float(prior), "terms": terms,
                     "colour_terms": {k: self.colour_weight * v for k, v in colour_parts.items()}}
        return data + colour + prior, g_x


def _upsample(u, factor, layout):
    """Fourier (periodic) upsampling of a channel stack; heights scale with the texel size."""
    from scipy.signal import resample

    if factor == 1:
        return u
    size = u.shape[-1] * factor
    out = resample(resample(u, size, axis=1), size, axis=2)
    out[layout.groups.index("height")] *= factor
    return out


def _make_level(problem, factor, settings, extra):
    size = problem.tile // factor
    points = _block_mean(problem.tile_points(), factor).reshape(-1, size, 3)
    photo_tiles = _block_mean(problem.photo_tiles().astype(np.float64), factor)
    layout = Layout(size, SPECULAR[problem.specular], anisotropic=problem.homogeneous.is_anisotropic)
    scales = [settings["step_scales"][g] for g in layout.groups]
    heights = [g == "height" for g in layout.groups]
    photo = problem.photo
    if factor > 1:
        import cv2

        photo = cv2.resize(photo, (photo.shape[1] // factor, photo.shape[0] // factor), interpolation=cv2.INTER_AREA)
    precond = make_preconditioner(settings["preconditioner"], size, scales, heights, photo=photo,
                                  low_cut=settings["low_cut"], spectrum_power=settings["spectrum_power"])
    transform = TileTransform(photo_tiles)
    descriptor_options = {} if settings["descriptor"] == "spectrum" else extra
    descriptor = make_descriptor(settings["descriptor"], transform(photo_tiles), **descriptor_options)
    prior = (StationarityPrior(size, cutoff=settings["prior_cutoff"], term_weights=settings["prior_terms"])
             if settings["prior_weight"] > 0 else None)
    colour = ColourTerm(photo_tiles, transform.gain) if settings["colour_weight"] > 0 else None
    dielectric = None
    if layout.specular_channels == 3 and problem.materials is not None and problem.materials.has_metal:
        share = 1.0 - problem.materials.metal_texels.astype(np.float64)
        dielectric = _block_mean(share[None, ..., None], factor)[0, ..., 0]
    return _Level(factor, size, points, photo_tiles, layout, precond, transform, descriptor, colour, prior,
                  dielectric)


def _start(level, problem, rng, noise):
    """Variables of the start tile (or the homogeneous fit) plus stationary noise shaped by the preconditioner.

    The start tile cut from the photo (``problem.start``, block-averaged to the level's size) gets
    :data:`START_TILE_NOISE` of the noise on its albedos and the whole of it on the other channels; the
    homogeneous fit gets it all. The noise of the three diffuse channels is mostly shared (chroma at
    :data:`START_CHROMA` of it): textures vary more in brightness than in hue.
    """
    wiggle = noise * level.precond.forward(rng.standard_normal(level.precond.n_vars))
    common = wiggle[0:3].mean(axis=0)
    wiggle[0:3] = common + START_CHROMA * (wiggle[0:3] - common)
    if problem.start is None:
        return level.precond.inverse(level.layout.channels_of(problem.homogeneous) + wiggle)
    factor = problem.tile // level.size
    start = problem.start.replace(**{name: _block_mean(value.reshape((1,) + value.shape[:2] + (-1,)), factor)[0]
                                     .reshape((level.size, level.size) + value.shape[2:])
                                     for name, value in problem.start.maps().items()})
    albedos = [g in ("diffuse", "specular") for g in level.layout.groups]
    wiggle[albedos] *= START_TILE_NOISE
    return level.precond.inverse(level.layout.channels_of(start) + wiggle)


def decrease_rate(losses, patience):
    """Relative loss decrease per iteration over the last ``patience`` iterations (fewer at the start).

    The early stop of :func:`_minimise` is this rate falling below ``rel_tol``; inf before two losses.
    """
    if len(losses) < 2:
        return np.inf
    span = min(patience, len(losses) - 1)
    before, now = losses[-1 - span], losses[-1]
    return (before - now) / (span * max(abs(now), 1e-300))


def plateau_share(losses, patience, rel_tol):
    """How far a level's fit has come toward its early stop, in [0, 1], from its loss history.

    The log of the :func:`decrease_rate` between its first value and ``rel_tol`` (where the fit
    stops), so the share advances as the loss flattens: the fit's progress when it ends on a
    plateau, long before its iteration cap or time budget.
    """
    first, now = decrease_rate(losses[:2], patience), decrease_rate(losses, patience)
    if not np.isfinite(first) or first <= rel_tol:
        return 0.0 if not np.isfinite(first) else 1.0
    if now <= rel_tol:                    # the stop, once a whole window is seen
        return 1.0 if len(losses) > patience else 0.0
    return float(np.clip(np.log(first / now) / np.log(first / rel_tol), 0.0, 1.0))


def _minimise(objective, x0, *, iterations, patience, rel_tol, deadline, report):
    """L-BFGS (scipy) with an early stop; returns (x, history, reason, seconds of the iterations)."""
    from scipy.optimize import minimize

    history = []
    state = {"reason": "iterations"}
    f0, _ = objective(x0)
    history.append((f0, objective.last["data"], objective.last["prior"], objective.last["colour"]))
    report(0, f0)

    def callback(intermediate_result):
        history.append((float(intermediate_result.fun), objective.last["data"], objective.last["prior"],
                        objective.last["colour"]))
        report(len(history) - 1, history[-1][0])
        if len(history) > patience and decrease_rate([h[0] for h in history], patience) < rel_tol:
            state["reason"] = "converged"
            raise StopIteration
        if deadline is not None and time.perf_counter() > deadline:
            state["reason"] = "time limit"
            raise StopIteration

    if iterations == 0:
        return x0, history, "no iterations", 0.0
    started = time.perf_counter()
    result = minimize(objective, x0, jac=True, method="L-BFGS-B", callback=callback,
                      options={"maxiter": iterations, "maxfun": 2 * iterations + 10, "maxcor": 20,
                               "ftol": 0.0, "gtol": 0.0})
    if state["reason"] == "iterations" and not result.success and result.nit < iterations:
        state["reason"] = str(result.message)
    return result.x, history, state["reason"], time.perf_counter() - started


def _level_deadline(deadline, costs):
    """This level's deadline: its share, by cost, of the time left (later levels get what it leaves)."""
    if deadline is None:
        return None
    now = time.perf_counter()
    return now + max(deadline - now, 0.0) * float(costs[0] / costs.sum())
