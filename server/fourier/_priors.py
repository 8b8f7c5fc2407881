"""Priors of the rig solver (the thesis, 5.3): pointwise, data-weighted smoothness, normal curl.

All three are quadratic in the parameters (as :mod:`server.fourier.model`
parametrises them), so they enter Levenberg-Marquardt exactly: a constant
Hessian operator ``apply`` (matrix-free, on (H, W, P) arrays), its diagonal
``diagonal`` for the preconditioner, and per-texel cost shares ``local_cost``
for step acceptance.

- Pointwise: :math:`\\sum_c ((u_c - \\mu_c) / s_c)^2` per texel.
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
    diffuse, specular, roughness, slope, log_kurtosis : (float, float)
        Pointwise (preferred value, spread).
    smooth_diffuse, smooth_specular, smooth_roughness, smooth_slope, smooth_kurtosis : float
        Change between neighbouring texels that costs as much as one noise
        standard deviation of the data.
    edge_scale : float
        Relative data difference at which the smoothness weight drops to 1/e.
    curl_sigma : float
        Curl (slope units per texel) costing one unit.
    smoothness : float
        Multiplier of the smoothness and curl terms (0 switches them off).
    """

    diffuse: tuple = (0.3, 1.0)
    specular: tuple = (0.04, 0.5)
    roughness: tuple = (0.4, 0.6)
    slope: tuple = (0.0, 0.6)
    log_kurtosis: tuple = (0.0, 0.25)
    smooth_diffuse: float = 0.03
    smooth_specular: float = 0.02
    smooth_roughness: float = 0.02
    smooth_slope: float = 0.1
    smooth_kurtosis: float = 0.05
    edge_scale: float = 0.15
    curl_sigma: float = 0.05
    smoothness: float = 1.0

    def __post_init__(self):
        for name in ("diffuse", "specular", "roughness", "slope", "log_kurtosis"):
            mean, spread = getattr(self, name)
            if not (np.isfinite(mean) and spread > 0):
                raise ValueError(f"{name} prior must be (finite mean, positive spread), got {getattr(self, name)!r}")
        for name in ("smooth_diffuse", "smooth_specular", "smooth_roughness", "smooth_slope", "smooth_kurtosis",
                     "edge_scale", "curl_sigma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if not self.smoothness >= 0:
            raise ValueError(f"smoothness must be non-negative, got {self.smoothness!r}")

    def pointwise(self):
        """(P,) means and (P,) spreads."""
        mean = np.zeros(len(PARAMS))
        spread = np.ones(len(PARAMS))
        for sl, (m, s) in ((DIFFUSE, self.diffuse), (SPECULAR, self.specular), (ROUGHNESS, self.roughness),
                           (SLOPES, self.slope), (KURTOSIS, self.log_kurtosis)):
            mean[sl], spread[sl] = m, s
        return mean, spread

    def smooth_weights(self):
        """(P,) smoothness precisions 1 / t_c^2 (times ``smoothness``)."""
        t = np.ones(len(PARAMS))
        for sl, s in ((DIFFUSE, self.smooth_diffuse), (SPECULAR, self.smooth_specular),
                      (ROUGHNESS, self.smooth_roughness), (SLOPES, self.smooth_slope),
                      (KURTOSIS, self.smooth_kurtosis)):
            t[sl] = s
        return self.smoothness / t ** 2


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
        self.mean, spread = priors.pointwise()
        self.point = np.where(free, 1.0 / spread ** 2, 0.0)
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
