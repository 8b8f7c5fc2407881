"""Priors of the rig solver (the thesis, 5.3): pointwise, data-weighted smoothness, normal curl.

All three are quadratic in the parameters (as :mod:`server.fourier.model`
parametrises them), so they enter Levenberg-Marquardt exactly: a constant
Hessian operator ``apply`` (matrix-free, on (H, W, P) arrays), its diagonal
``diagonal`` for the preconditioner, and per-texel cost shares ``local_cost``
for step acceptance.

- Pointwise: :math:`\\sum_c ((u_c - \\mu_c) / s_c)^2` per texel, over the parameters that have one.
- Smoothness: :math:`\\sum_{(i, j)} w_{ij} \\sum_c ((u_{i,c} - u_{j,c}) / t_c)^2`
  over 4-neighbour pairs, with data-driven weights
  :math:`w_{ij} = \\exp(-(\\Delta_{ij} / \\text{edge\\_scale})^2)`, where
  :math:`\\Delta_{ij}` compares the two texels' DC colours and magnitude
  profiles (:func:`edge_weights`): likely material edges (large differences in the data)
  are allowed to jump, uniform regions are held together.
- Curl: the slopes q are minus the gradient of a height field when the normal
  map is integrable, so :math:`\\partial q_2 / \\partial x - \\partial q_1 / \\partial y`
  (x = col, y = -row) vanishes; we penalise its 2 x 2-cell discretisation,
  :math:`\\sum (\\text{curl} / \\text{curl\\_sigma})^2`.

Defaults: which terms are on, and why
-------------------------------------
The data cannot tell every parameter apart, so a prior's *pull* (its
gradient at the truth) moves the solution along the data's flat directions,
and the model-error floor of the weights (:func:`server.fourier.solve.solve`,
``model_error``) keeps the data from outweighing it. Measured on the
simulator (docs/fourier.md, "Where the diffuse error came from"):

- Under this rig the diffuse albedo of a dull texel is nearly
  interchangeable with the specular albedo of a broad lobe (their
  correlation is -0.86 per texel for paper, F0 0.03 at roughness 0.7) and
  with the normal's tilt toward the monitor (correlation 0.99 for a
  Lambertian texel). A pointwise albedo prior therefore pulls the albedos
  of such texels by a large fraction of its offset from the truth: the old
  ``diffuse=(0.3, 1.0)`` and ``specular=(0.04, 0.5)`` moved the diffuse
  albedo of flat paper (0.8) by -0.07 under the benchmark's noise and that
  of gold foil (0.02) by +0.03 without noise. The bounds [0, 1] already keep albedos physical, so the
  albedos have no pointwise term by default (``None``).
- Slope smoothness says that normals vary slowly; bumpy surfaces do not,
  and where the data fixes the normal only weakly (diffuse texels) it
  flattens the bumps; the fit then explains the lost shading with the
  albedos (paper with 0.12 slope bumps, 64 x 64 through the pyramid: diffuse
  error -0.031 without it +0.002 and normals 2.5 / 0.9 degrees noise-free;
  -0.087 / -0.002 and 4.7 / 3.5 degrees with the benchmark's noise). It is off
  by default (``smooth_slope=None``); the curl prior, which every height
  field satisfies, stays on and ties the poorly measured tilt toward the
  monitor to the well measured sideways tilt of the neighbours.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .model import DIFFUSE, KURTOSIS, PARAMS, ROUGHNESS, SLOPES, SPECULAR


@dataclasses.dataclass(frozen=True)
class Priors:
    """Prior settings (parameter units; see :mod:`server.fourier.model` for the parameters).

    Parameters
    ----------
    diffuse, specular, roughness, slope, log_kurtosis : (float, float) or None
        Pointwise (preferred value, spread); None for no pointwise term
        (the default for the albedos, see the module notes).
    smooth_diffuse, smooth_specular, smooth_roughness, smooth_slope, smooth_kurtosis : float or None
        Change between neighbouring texels that costs as much as one noise
        standard deviation of the data; None for no smoothness term (the
        default for the slopes, see the module notes).
    edge_scale : float
        Relative data difference at which the smoothness weight drops to 1/e.
    curl_sigma : float
        Curl (slope units per texel) costing one unit.
    smoothness : float
        Multiplier of the smoothness and curl terms (0 switches them off).
    """

    diffuse: tuple | None = None
    specular: tuple | None = None
    roughness: tuple = (0.4, 0.6)
    slope: tuple = (0.0, 0.6)
    log_kurtosis: tuple = (0.0, 0.25)
    smooth_diffuse: float = 0.03
    smooth_specular: float = 0.02
    smooth_roughness: float = 0.02
    smooth_slope: float | None = None
    smooth_kurtosis: float = 0.05
    edge_scale: float = 0.15
    curl_sigma: float = 0.05
    smoothness: float = 1.0

    def __post_init__(self):
        for name in ("diffuse", "specular", "roughness", "slope", "log_kurtosis"):
            value = getattr(self, name)
            if value is None:
                continue
            try:
                mean, spread = value
                ok = bool(np.isfinite(mean) and spread > 0)
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ValueError(f"{name} prior must be None or (finite mean, positive spread), got {value!r}")
        for name in ("smooth_diffuse", "smooth_specular", "smooth_roughness", "smooth_slope", "smooth_kurtosis"):
            value = getattr(self, name)
            if value is not None and not _positive(value):
                raise ValueError(f"{name} must be None or positive, got {value!r}")
        for name in ("edge_scale", "curl_sigma"):
            if not _positive(getattr(self, name)):
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not (_positive(self.smoothness) or self.smoothness == 0):
            raise ValueError(f"smoothness must be non-negative, got {self.smoothness!r}")

    def pointwise(self):
        """(P,) means and (P,) precisions 1 / s_c^2 (0 where the term is None)."""
        mean = np.zeros(len(PARAMS))
        precision = np.zeros(len(PARAMS))
        for sl, value in ((DIFFUSE, self.diffuse), (SPECULAR, self.specular), (ROUGHNESS, self.roughness),
                          (SLOPES, self.slope), (KURTOSIS, self.log_kurtosis)):
            if value is not None:
                mean[sl], precision[sl] = value[0], 1.0 / value[1] ** 2
        return mean, precision

    def smooth_weights(self):
        """(P,) smoothness precisions 1 / t_c^2 times ``smoothness`` (0 where the term is None)."""
        precision = np.zeros(len(PARAMS))
        for sl, t in ((DIFFUSE, self.smooth_diffuse), (SPECULAR, self.smooth_specular),
                      (ROUGHNESS, self.smooth_roughness), (SLOPES, self.smooth_slope),
                      (KURTOSIS, self.smooth_kurtosis)):
            if t is not None:
                precision[sl] = 1.0 / t ** 2
        return self.smoothness * precision


def _positive(value):
    """Whether ``value`` is a number above 0 (False for None and other non-numbers)."""
    try:
        return bool(value > 0)
    except TypeError:
        return False


def edge_weights(z, *, edge_scale):
    """Smoothness weights of horizontal (H, W-1) and vertical (H-1, W) neighbour pairs.

    Parameters
    ----------
    z : (H, W, J, 3) complex ndarray
        Measurements; frequency 0 must come first. The weights compare the DC
        colour (relative to the pair's brightness) and the magnitude profile
        |z(omega)| / |z(0)| (the lobe's width, i.e. glossiness); both ignore
        the phase, which mostly carries normal detail, so a bumpy but uniform
        material stays one region.
    edge_scale : float
        Feature difference at which the weight is 1/e.
    """
    dc = np.abs(z[:, :, 0])                                                      # (H, W, 3)
    bright = dc.mean(-1)
    floor = 1e-3 * max(float(bright.mean()), 1e-30)
    profile = np.abs(z[:, :, 1:]).mean(-1) / (bright[..., None] + floor)         # (H, W, J-1)

    def weight(sl_a, sl_b):
        ref = 0.5 * (bright[sl_a] + bright[sl_b])[..., None] + floor
        colour = (dc[sl_a] - dc[sl_b]) / ref
        diff = np.sum(colour ** 2, -1) + np.mean((profile[sl_a] - profile[sl_b]) ** 2, -1)
        return np.exp(-diff / edge_scale ** 2)

    wh = weight((slice(None), slice(1, None)), (slice(None), slice(None, -1)))
    wv = weight((slice(1, None),), (slice(None, -1),))
    return wh, wv


class PriorOperator:
    """The quadratic prior terms on an (H, W, P) parameter grid."""

    def __init__(self, priors, shape, wh, wv, *, free):
        self.mean, precision = priors.pointwise()
        self.point = np.where(free, precision, 0.0)
        self.smooth = np.where(free, priors.smooth_weights(), 0.0)
        self.curl = priors.smoothness / priors.curl_sigma ** 2 if free[7] and free[8] else 0.0
        self.wh, self.wv = wh, wv
        rows, cols = shape
        deg = np.zeros(shape)
        deg[:, 1:] += wh
        deg[:, :-1] += wh
        deg[1:] += wv
        deg[:-1] += wv
        cells = np.zeros(shape)
        cells[1:, 1:] += 1
        cells[:-1, :-1] += 1
        cells[1:, :-1] += 1
        cells[:-1, 1:] += 1
        diag = self.point[None, None] + deg[..., None] * self.smooth[None, None]
        diag = np.broadcast_to(diag, (rows, cols, len(self.point))).copy()
        diag[..., 7] += 0.25 * self.curl * cells
        diag[..., 8] += 0.25 * self.curl * cells
        self._diag = diag

    def diagonal(self):
        """(H, W, P) diagonal of the prior Hessian (half of the second derivative of the cost)."""
        return self._diag

    def apply(self, v):
        """Hessian-vector product (H, W, P) of the quadratic prior (without the pointwise offsets)."""
        out = v * self.point
        dh = (v[:, 1:] - v[:, :-1]) * self.wh[..., None] * self.smooth
        dv = (v[1:] - v[:-1]) * self.wv[..., None] * self.smooth
        out[:, 1:] += dh
        out[:, :-1] -= dh
        out[1:] += dv
        out[:-1] -= dv
        if self.curl:
            c = self.curl * _curl(v[..., 7], v[..., 8])
            g1, g2 = _curl_adjoint(c, v.shape[:2])
            out[..., 7] += g1
            out[..., 8] += g2
        return out

    def gradient(self, u):
        """Half the gradient of the prior cost at u: ``apply(u)`` with the pointwise means."""
        return self.apply(u) - self.point * self.mean

    def local_cost(self, u):
        """(H, W) per-texel share of the prior cost (edges and cells split between their texels)."""
        cost = np.sum(self.point * (u - self.mean) ** 2, axis=-1)
        eh = np.sum((u[:, 1:] - u[:, :-1]) ** 2 * self.smooth, axis=-1) * self.wh
        ev = np.sum((u[1:] - u[:-1]) ** 2 * self.smooth, axis=-1) * self.wv
        cost[:, 1:] += 0.5 * eh
        cost[:, :-1] += 0.5 * eh
        cost[1:] += 0.5 * ev
        cost[:-1] += 0.5 * ev
        if self.curl:
            c2 = 0.25 * self.curl * _curl(u[..., 7], u[..., 8]) ** 2
            cost[1:, 1:] += c2
            cost[:-1, :-1] += c2
            cost[1:, :-1] += c2
            cost[:-1, 1:] += c2
        return cost


def _curl(q1, q2):
    """Curl dq2/dx - dq1/dy = dq2/dcol + dq1/drow on the (H-1, W-1) cell grid."""
    d2 = 0.5 * ((q2[:-1, 1:] - q2[:-1, :-1]) + (q2[1:, 1:] - q2[1:, :-1]))
    d1 = 0.5 * ((q1[1:, :-1] - q1[:-1, :-1]) + (q1[1:, 1:] - q1[:-1, 1:]))
    return d2 + d1


def _curl_adjoint(c, shape):
    """Adjoint of :func:`_curl`: cell values (H-1, W-1) to texel gradients for q1 and q2."""
    g1, g2 = np.zeros(shape), np.zeros(shape)
    h = 0.5 * c
    g2[:-1, 1:] += h
    g2[:-1, :-1] -= h
    g2[1:, 1:] += h
    g2[1:, :-1] -= h
    g1[1:, :-1] += h
    g1[:-1, :-1] -= h
    g1[1:, 1:] += h
    g1[:-1, 1:] -= h
    return g1, g2
