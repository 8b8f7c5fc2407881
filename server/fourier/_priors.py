"""Priors of the rig solver (the thesis, 5.3): pointwise, data-weighted smoothness, normal curl.

All three are quadratic in the parameters (as :mod:`server.fourier.model`
parametrises them), so they enter Levenberg-Marquardt exactly, as the sparse
prior rows of :mod:`server.lm` (:func:`prior_system`): residuals linear in
the parameters, whose squares sum to the prior cost.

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
  of such texels by a large fraction of its offset from the truth:
  ``diffuse=(0.3, 1.0)`` with ``specular=(0.04, 0.5)`` moves the diffuse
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
import scipy.sparse as sp

from server import lm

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


def prior_system(priors, shape, wh, wv, *, free):
    """The quadratic prior terms on an (H, W, P) parameter grid as sparse rows of :mod:`server.lm`.

    Parameters
    ----------
    priors : Priors
    shape : (int, int)
        (H, W) texels.
    wh, wv : ndarray
        Smoothness weights of horizontal (H, W-1) and vertical (H-1, W) pairs (:func:`edge_weights`).
    free : (P,) bool array_like
        Parameters that are fitted (the others get no prior rows).

    Returns
    -------
    server.lm.PriorSystem
        Rows ``R`` and targets ``b`` with :math:`\\lVert R u - b \\rVert^2` the prior
        cost of the module docstring (texel-major parameters, index ``i * P + c``);
        its ``diagonal`` (H * W, P) is the diagonal of the prior Hessian.
    """
    free = np.asarray(free, bool)
    rows, cols = shape
    npar = len(PARAMS)
    idx = np.arange(rows * cols).reshape(rows, cols) * npar
    mean, precision = priors.pointwise()
    point = np.where(free, precision, 0.0)
    smooth = np.where(free, priors.smooth_weights(), 0.0)
    curl = priors.smoothness / priors.curl_sigma ** 2 if free[7] and free[8] else 0.0
    entries, targets = [], []

    def add(terms, target):
        """One row per element of the terms' index arrays: sum of coefficient x parameter."""
        m = terms[0][0].size
        start = sum(len(t) for t in targets)
        r = np.arange(start, start + m)
        for col, val in terms:
            entries.append((r, col.ravel(), np.broadcast_to(val, np.shape(col)).ravel()))
        targets.append(np.broadcast_to(target, (m,)).astype(np.float64))

    for c in np.flatnonzero(point):
        g = np.sqrt(point[c])
        add([(idx + c, g)], g * mean[c])
    for c in np.flatnonzero(smooth):
        gh, gv = np.sqrt(wh * smooth[c]), np.sqrt(wv * smooth[c])
        add([(idx[:, 1:] + c, gh), (idx[:, :-1] + c, -gh)], 0.0)
        add([(idx[1:] + c, gv), (idx[:-1] + c, -gv)], 0.0)
    if curl and rows > 1 and cols > 1:
        # dq2/dcol + dq1/drow (the module docstring's curl) over the cell: top-left a, top-right b, bottom-left c, bottom-right d
        h = 0.5 * np.sqrt(curl)
        a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
        add([(b + 8, h), (a + 8, -h), (d + 8, h), (c + 8, -h), (c + 7, h), (a + 7, -h), (d + 7, h), (b + 7, -h)], 0.0)
    size = rows * cols * npar
    if not targets:
        return lm.PriorSystem(None, None, (rows * cols, npar))
    r, col, val = (np.concatenate(v) for v in zip(*entries))
    target = np.concatenate(targets)
    matrix = sp.csr_matrix((val, (r, col)), shape=(len(target), size))
    matrix.eliminate_zeros()
    return lm.PriorSystem(matrix, target, (rows * cols, npar))
