"""The Gaussian forward model: analytic Fourier transforms of projected BRDF slices.

The measurement of texel p at frequency omega is the Fourier transform
(:mod:`server.fourier`, eq. 5.3) of the slice

.. math:: F(x) = w(x)\\, E(x)\\, f_r\\, \\cos_i\\, \\frac{\\cos\\theta_m}{r^2 s^2}\\, R

over pattern coordinates x (s = 2 pi / width turns dA into dx / s^2; R is
the white radiance). Every factor is approximated by Gaussians in x, so the
transform is analytic (the thesis, 3.4 and 5.2.1).

Diffuse term
------------
With :math:`d_p` the distance from p to the monitor plane, :math:`x_p` the
foot of the perpendicular in pattern coordinates and
:math:`t = |x - x_p| / (s d_p) = \\tan\\theta_m`, the geometry is exact:
:math:`\\cos\\theta_m / r^4 = d_p^{-3} (1 + t^2)^{-2}`, and
:math:`n\\cdot(X(x) - p) = n\\cdot(c - p) + (x_1\\, n\\cdot U + x_2\\, n\\cdot V)/s` is affine in x. So

.. math:: F_d(x) = \\frac{\\rho_d}{\\pi}\\, (a^T x + b)\\, \\frac{w(x)\\, q(t)}{s^2 d_p^3},\\qquad
          q(t) = E(t)\\,(1 + t^2)^{-2} \\approx \\sum_{k=1}^{3} c_k\\, e^{-t^2 / (2 b_k^2)}

with the three Gaussians fitted once per rig (:func:`fit_radial`). Each
product with the window is a diagonal Gaussian; the affine factor becomes a
derivative in the frequency domain (eq. 3.47):
:math:`\\mathcal F\\{x_j G\\} = (\\mu_j - i (\\Sigma\\omega)_j)\\, \\mathcal F\\{G\\}`.
The diffuse prediction is therefore *linear in the normal*:
:math:`M_d = \\rho_d \\sum_c n_c K_c(\\omega)` with per-texel bases ``K``
computed once (:func:`prepare`).

Specular term
-------------
Microfacet theory turns the lobe into a density of half-vector slopes m
(tangent-plane slopes in the frame of the normal n): for GGX

.. math:: \\int f_s \\cos_i L\\, d\\omega_i = \\int P_{22}(m)\\, G_2 F\\,
          \\frac{h\\cdot\\omega_o}{\\cos_o \\cos\\theta_h}\\, L\\, dm .

1. :math:`P_{22}` becomes four coinciding Gaussians (:data:`SLOPE_MIXTURE`,
   widths relative to alpha, fitted to the transform of :math:`P_{22}`). The
   thesis used two, a narrow and a wide one, for its Blinn-Phong-like lobe;
   against GGX's heavier tails two leave 3% errors. The *kurtosis* kappa
   widens the wider components (:data:`KURTOSIS_EXPONENTS`); kappa = 1 is GGX.
2. Each component is integrated over the monitor through the *exact*
   slope-to-screen map (:func:`lobes`): at a monitor point x the half vector,
   the cosines, the distance, the emission E and the window are those of x, so
   the component's integrand :math:`f_k(x)` holds for any width, and it is zero
   off the monitor (the truncation) or below either horizon.
3. The first-order (affine) map at the mirror point, :math:`x \\approx x_0 + J m`,
   is kept only as the quadrature's proposal (:func:`_proposal`): component k
   becomes :math:`N(x_0, \\sigma_k^2 J J^T)` and its product with the window (a
   diagonal Gaussian, eqs. 3.50-3.53) a Gaussian q on whose Gauss-Hermite nodes
   the moments of :math:`f_k` are integrated as :math:`E_q[f_k g / q]`.
4. Schlick's Fresnel :math:`F_0 (1 - w_5) + w_5`, :math:`w_5 = (1 - h\\cdot\\omega_o)^5`
   at each node, splits the lobe into the part F0 scales (per component) and
   the part it does not (one *Fresnel Gaussian* for all components).
5. Each part is the distribution of its integrated cumulants: amplitude a,
   centre :math:`\\mu`, covariance C and third central moments k, with the analytic transform

.. math:: S(\\omega) = a\\, e^{-i \\mu^T \\omega - \\frac12 \\omega^T C \\omega + \\frac{i}{6} k(\\omega)}

(:func:`_waves`; k(w) the cubic form of k, a phase), and :math:`M_s = \\rho_s S_a + S_b`.
Against the simulator the error at any frequency is within 0.3% of the lobe's DC
for a flat texel below roughness 0.3 and 0.8% at any roughness, and within 1.1% for
tilts up to 20 degrees (2.3% at 30, roughness 0.8; the affine map alone is 3-7%
off flat and up to 98% tilted): docs/fourier.md, "Forward model".

Parameters
----------
Per texel, the vector of :data:`PARAMS`: diffuse RGB, specular F0 RGB,
roughness r (GGX alpha = r^2), the normal as slopes (q1, q2) with
n = (q1, q2, 1) / |.| (q = -grad h for a height field h), and log kappa.
"""

from __future__ import annotations

import functools
import typing

import numpy as np
from scipy import optimize

from server.material.microfacet import ALPHA_MIN, COS_EPS, MIN_ROUGHNESS

from .rig import Rig

PARAMS = ("diffuse_r", "diffuse_g", "diffuse_b", "specular_r", "specular_g", "specular_b",
          "roughness", "slope_x", "slope_y", "log_kurtosis")
"""Names of the per-texel unknowns, in vector order."""

DIFFUSE, SPECULAR, ROUGHNESS, SLOPES, KURTOSIS = slice(0, 3), slice(3, 6), 6, slice(7, 9), 9

SLOPE_MIXTURE = ((0.18153, 0.41838), (0.45191, 0.74481), (0.28216, 1.48190), (0.08018, 3.82816))
"""(weight, sigma / alpha) of the coinciding slope Gaussians approximating the GGX slope density
:math:`P_{22}(m) = 1 / (\\pi \\alpha^2 (1 + |m|^2 / \\alpha^2)^2)`, fitted (least squares) to its
Fourier transform :math:`k\\,K_1(k)` (k in units of 1 / alpha) over k in [0, 14]: the
transform's error is below 0.0042 of its DC value everywhere, and the weights sum to 0.996.
Two Gaussians (the thesis' Blinn-Phong-like lobe) leave 3% errors on GGX's heavy tails."""

KURTOSIS_EXPONENTS = np.log([w for _, w in SLOPE_MIXTURE]) - np.log(SLOPE_MIXTURE[0][1])
KURTOSIS_EXPONENTS = KURTOSIS_EXPONENTS / KURTOSIS_EXPONENTS[-1]
"""Kurtosis kappa scales component c's width by kappa ** KURTOSIS_EXPONENTS[c]: 0 for the
narrowest, 1 for the widest (log-linear in between), so kappa > 1 fattens the tails."""

BOUNDS = np.array([(0.0, 1.0)] * 6 + [(MIN_ROUGHNESS, 1.0), (-2.0, 2.0), (-2.0, 2.0), (-1.0, 1.0)])
"""(P, 2) lower and upper bounds of the parameters."""


class Prepared(typing.NamedTuple):
    """Per-texel quantities the model needs that do not depend on the parameters (flattened texels)."""

    frequencies: np.ndarray      # (J, 2)
    wo: np.ndarray               # (N, 3) unit direction to the eye
    points: np.ndarray           # (N, 3)
    plane_dist: np.ndarray       # (N,) N_m . (c - p), negative
    kd: np.ndarray               # (N, J, 3) complex64 diffuse basis K_c (includes R / pi)
    env_mu: np.ndarray           # (N, 2) envelope centre
    env_var: np.ndarray          # (N, 2) envelope variances (diagonal)
    env_z: np.ndarray            # (N,) envelope peak
    rig: Rig

    def take(self, texels):
        """The same quantities for some of the texels (an index array)."""
        return self._replace(wo=self.wo[texels], points=self.points[texels], plane_dist=self.plane_dist[texels],
                             kd=self.kd[texels], env_mu=self.env_mu[texels], env_var=self.env_var[texels],
                             env_z=self.env_z[texels])


def fit_radial(func, t_max, n_gauss, *, samples=400):
    """Fit ``sum_k c_k exp(-t^2 / (2 b_k^2))`` to a radial profile on [0, t_max] (area-weighted).

    Returns
    -------
    c, b : (n_gauss,) ndarrays
        Weights and widths, both positive.
    """
    t = np.linspace(0.0, float(t_max), int(samples))
    target = func(t)
    weight = np.sqrt(t + t_max / samples)

    def unpack(theta):
        return np.exp(theta[:n_gauss]), np.exp(theta[n_gauss:])

    def resid(theta):
        c, b = unpack(theta)
        return (np.exp(-t[:, None] ** 2 / (2 * b ** 2)) @ c - target) * weight

    b0 = t_max * np.geomspace(0.15, 0.8, n_gauss)
    start = np.concatenate([np.log(np.full(n_gauss, max(target[0], 1e-6) / n_gauss)), np.log(b0)])
    sol = optimize.least_squares(resid, start, method="lm", max_nfev=4000)
    return unpack(sol.x)


def prepare(rig, points, frequencies):
    """Precompute the parameter-free part of the model for texels ``points`` (..., 3).

    Returns
    -------
    Prepared
        With texels flattened in C order.
    """
    p = np.asarray(points, np.float64).reshape(-1, 3)
    freq = np.asarray(frequencies, np.float64).reshape(-1, 2)
    centre, u_ax, v_ax, nm = (np.asarray(rig.monitor_centre), np.asarray(rig.monitor_u),
                              np.asarray(rig.monitor_v), rig.normal)
    s = rig.scale
    wo = np.asarray(rig.eye) - p
    wo /= np.linalg.norm(wo, axis=-1, keepdims=True)
    plane = (centre - p) @ nm                                        # < 0
    d_p = -plane
    foot = rig.to_pattern(p + plane[:, None] * nm)                    # (N, 2)
    half = rig.half_extent
    t_max = 1.2 * np.hypot(*half) / (s * d_p.min()) + np.abs(foot).max() / (s * d_p.min())
    var_w = rig.window_sigma ** 2
    # diffuse: q(t) = E(t) (1 + t^2)^-2 as three Gaussians
    c_k, b_k = fit_radial(lambda t: rig.emission(1 / np.sqrt(1 + t * t)) / (1 + t * t) ** 2, t_max, 3)
    g0 = np.zeros((len(p), len(freq)), np.complex128)
    g1, g2 = np.zeros_like(g0), np.zeros_like(g0)
    for c, b in zip(c_k, b_k):
        var_t = (b * s * d_p) ** 2
        var, mu, z = _diag_product(foot, var_t, var_w)
        base = (c * z * 2 * np.pi * np.sqrt(var[:, 0] * var[:, 1]))[:, None] * _gauss_ft(mu, var, freq)
        g0 += base
        g1 += (mu[:, :1] - 1j * var[:, :1] * freq[None, :, 0]) * base
        g2 += (mu[:, 1:] - 1j * var[:, 1:] * freq[None, :, 1]) * base
    norm = rig.radiance / (np.pi * s * s * d_p ** 3)
    g0, g1, g2 = (g * norm[:, None] for g in (g0, g1, g2))
    kd = ((centre - p)[:, None, :] * g0[..., None] + (u_ax * g1[..., None] + v_ax * g2[..., None]) / s)
    kd = kd.astype(np.complex64)
    # specular envelope: the window (the emission is taken at each quadrature node, in lobes())
    env_var = np.broadcast_to(var_w, (len(p), 2)).copy()
    return Prepared(freq, wo, p, plane, kd, np.zeros((len(p), 2)), env_var, np.full(len(p), rig.radiance), rig)


def _diag_product(centre, var_a, var_b):
    """exp(-|x - centre|^2 / (2 var_a)) * exp(-x^T diag(var_b)^-1 x / 2) = z exp(-(x - mu)^T diag(var)^-1 (x - mu) / 2)."""
    var_a = np.asarray(var_a)[:, None]
    var = 1.0 / (1.0 / var_a + 1.0 / var_b[None])
    mu = var * centre / var_a
    z = np.exp(-0.5 * np.sum(centre ** 2 / (var_a + var_b[None]), axis=1))
    return var, mu, z


def _gauss_ft(mu, var, freq):
    """exp(-i mu.w - w^T diag(var) w / 2), (N, J), for diagonal variances (N, 2)."""
    return np.exp(-1j * (mu @ freq.T) - 0.5 * (var @ (freq * freq).T))


def normals(slopes):
    """Unit normals (..., 3) of slopes (..., 2): n = (q1, q2, 1) / |(q1, q2, 1)|."""
    q = np.asarray(slopes, np.float64)
    m = np.concatenate([q, np.ones(q.shape[:-1] + (1,))], axis=-1)
    return m / np.sqrt(_dot(m, m))[..., None]


def _dot(a, b):
    """Dot products over the last axis of length 3 (written out: much faster than a reduction there)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


QUADRATURE_ORDER = 4
"""Gauss-Hermite nodes per axis of each slope component's quadrature on the monitor (:func:`lobes`).
With 4 x 4 nodes the error against the simulator is within 1.1% of the lobe's DC up to 20 degrees
of tilt at any roughness (the model tests; docs/fourier.md has the table); 5 or 8 per axis change
it by less than the representation's own error (the fourth and higher cumulants), for twice the cost."""


@functools.lru_cache(maxsize=None)
def _gauss_hermite(order):
    """Nodes (xi1, xi2) and weights (summing to 1) of the 2-D Gauss-Hermite rule for N(0, I)."""
    xi, w = np.polynomial.hermite_e.hermegauss(order)
    g1, g2 = np.meshgrid(xi, xi, indexing="ij")
    return g1.ravel(), g2.ravel(), np.outer(w, w).ravel() / (2 * np.pi)


def _proposal(prep, n, cos_o, sd, index):
    """The affine approximation of each component times the window: centres (..., K, N, 2) and covariances.

    The covariances are the tuple (c11, c12, c22) of (..., K, N) arrays. The mirror direction's ray-plane intersection x0 and the slope -> monitor
    Jacobian J at the mirror point map component k to
    :math:`N(x_0, \\sigma_k^2 J J^T)`; its product with the window is the
    Gaussian of centre :math:`\\mu_W + \\Sigma_W (\\Sigma_k + \\Sigma_W)^{-1} (x_0 - \\mu_W)` and
    covariance :math:`\\Sigma_W - \\Sigma_W (\\Sigma_k + \\Sigma_W)^{-1} \\Sigma_W` (stable as
    :math:`\\Sigma_k \\to 0`). Where the mirror direction misses the monitor's side, the window itself.
    """
    rig = prep.rig
    s = rig.scale
    centre, u_ax, v_ax, nm = (np.asarray(rig.monitor_centre), np.asarray(rig.monitor_u),
                              np.asarray(rig.monitor_v), rig.normal)
    wo, p, plane = prep.wo[index], prep.points[index], prep.plane_dist[index]
    refl = 2 * cos_o[..., None] * n - wo
    nd = refl @ nm
    ok = (cos_o > 1e-6) & (nd < -1e-6) & (refl[..., 2] > 1e-6)
    nd = np.where(ok, nd, -1.0)
    tau = plane / nd
    hit = p + tau[..., None] * refl - centre
    x0 = s * np.stack([hit @ u_ax, hit @ v_ax], axis=-1)
    t = np.zeros_like(n)
    t[..., 0] = 1.0
    t = t - n[..., :1] * n
    t /= np.sqrt(_dot(t, t))[..., None]
    cols = []
    for axis in (t, np.cross(n, t)):
        dwi = 2 * (cos_o[..., None] * axis + _dot(wo, axis)[..., None] * n)
        dx = tau[..., None] * (dwi - refl * ((dwi @ nm) / nd)[..., None])
        cols.append(np.stack([dx @ u_ax, dx @ v_ax], axis=-1) * s)
    j00, j10, j01, j11 = (c[..., None, :] for c in (cols[0][..., 0], cols[0][..., 1], cols[1][..., 0],
                                                      cols[1][..., 1]))
    var = sd * sd
    w1, w2 = prep.env_var[index, 0], prep.env_var[index, 1]
    mu_w = prep.env_mu[index]
    dv1, dv2 = (x0[..., None, :, k] - mu_w[:, k] for k in (0, 1))
    a_ = var * (j00 * j00 + j01 * j01) + w1
    b_ = var * (j00 * j10 + j01 * j11)
    d_ = var * (j10 * j10 + j11 * j11) + w2
    det = a_ * d_ - b_ * b_
    ok = ok[..., None, :]
    mean = np.stack([np.where(ok, mu_w[:, 0] + w1 * (d_ * dv1 - b_ * dv2) / det, mu_w[:, 0]),
                     np.where(ok, mu_w[:, 1] + w2 * (a_ * dv2 - b_ * dv1) / det, mu_w[:, 1])], axis=-1)
    cov = (np.where(ok, w1 - w1 * w1 * d_ / det, w1), np.where(ok, w1 * w2 * b_ / det, 0.0),
           np.where(ok, w2 - w2 * w2 * a_ / det, w2))
    return mean, cov


def _smith(cos, alpha):
    """GGX Smith Lambda (the simulator's formula), its derivatives by the cosine and by alpha."""
    c = np.maximum(cos, COS_EPS)
    tan2 = (1 - c * c) / (c * c)
    root = np.sqrt(1 + alpha * alpha * tan2)
    return 0.5 * (root - 1), -alpha * alpha / (2 * root * c ** 3), alpha * tan2 / (2 * root)


def lobes(prep, slopes, roughness, log_kurtosis, *, index=slice(None), derivatives=False):
    """Per-texel Gaussians of the specular term (no frequency dimension), optionally their derivatives.

    Component k of the slope mixture contributes, per unit pattern area,

    .. math:: f_k(x) = \\beta_k\\, \\frac{e^{-\\tan^2\\theta_h / 2\\sigma_k^2}}{2\\pi\\sigma_k^2}\\,
              \\frac{G_2}{4 \\cos_o \\cos^4\\theta_h}\\, R\\, E\\, w(x)\\, \\frac{\\cos\\theta_m}{r^2 s^2}

    (:math:`P_{22}(m) / \\cos^4\\theta_h = D`, and :math:`D G_2 / (4 \\cos_i \\cos_o)\\, \\cos_i`
    is :math:`f_s \\cos_i` without F), exactly, at every monitor point x: the half vector, the
    cosines, the distance r and the emission are those of x, and f is zero outside the monitor
    or below either horizon. Schlick's Fresnel :math:`F_0 (1 - w_5) + w_5`,
    :math:`w_5 = (1 - h\\cdot\\omega_o)^5`, splits it into :math:`f_k (1 - w_5)`, which F0
    scales, and :math:`f_k w_5`, which it does not. The zeroth to third moments of each
    :math:`f_k (1 - w_5)` and of :math:`\\sum_k f_k w_5` (the *Fresnel Gaussian*) are integrated
    by :data:`QUADRATURE_ORDER` x :data:`QUADRATURE_ORDER` Gauss-Hermite nodes of the affine
    approximation's Gaussian q of each component (:func:`_proposal`), as
    :math:`\\int f g = E_q[f g / q]`: the ratio f / q is 1 where the affine map holds and smooth
    where it does not, and nodes off the monitor count zero (the truncation). Each part is then
    the distribution of those cumulants (amplitude, centre, covariance, third moments), whose
    transform :func:`_waves` writes in closed form.

    Parameters
    ----------
    prep : Prepared
    slopes : (..., N, 2) ndarray
    roughness, log_kurtosis : (..., N) ndarrays
    index : slice or index array
        Texels of ``prep`` the arrays refer to.
    derivatives : bool
        Also return the derivatives with respect to (slope_x, slope_y, roughness, log_kurtosis).

    Returns
    -------
    (amp, mean, cov, skew) : tuple of ndarrays
        amp (..., K + 1, N): DC of each part (K = len(SLOPE_MIXTURE) components, then the Fresnel
        Gaussian); mean (..., K + 1, N, 2): centres (pattern coordinates); cov (..., K + 1, N, 3):
        covariances (c11, c12, c22); skew (..., K + 1, N, 4): third central moments (k111, k112,
        k122, k222).
    (d_log_amp, d_mean, d_cov, d_skew) : tuple of ndarrays, with ``derivatives``
        Derivatives of log amp (0 where amp is 0), mean, cov and skew, each with a leading axis
        of 4 (:func:`_moments`). The nodes are held where they are: these are the derivatives of
        the moments' integrals (:math:`\\partial_\\theta \\int f g = \\int f g\\, \\partial_\\theta \\log f`),
        exact up to the quadrature's error.
    """
    rig = prep.rig
    s = rig.scale
    centre, u_ax, v_ax = (np.asarray(rig.monitor_centre), np.asarray(rig.monitor_u), np.asarray(rig.monitor_v))
    wo, p, plane = prep.wo[index], prep.points[index], prep.plane_dist[index]
    n = normals(slopes)
    cos_o = _dot(n, wo)
    r = np.asarray(roughness, np.float64)
    alpha = np.maximum(r * r, ALPHA_MIN)
    widths = np.array([w for _, w in SLOPE_MIXTURE])[:, None]
    scale_k = np.exp(np.asarray(log_kurtosis, np.float64)[..., None, :] * KURTOSIS_EXPONENTS[:, None])
    sd = widths * alpha[..., None, :] * scale_k                                   # (..., K, N)
    mean_q, (c11, c12, c22) = _proposal(prep, n, cos_o, sd, index)
    l11 = np.sqrt(np.maximum(c11, 1e-18))
    l21 = c12 / l11
    l22 = np.sqrt(np.maximum(c22 - l21 * l21, 1e-18))
    xi1, xi2, wq = _gauss_hermite(QUADRATURE_ORDER)
    x1 = mean_q[..., 0, None] + l11[..., None] * xi1                              # (..., K, N, Q)
    x2 = mean_q[..., 1, None] + l21[..., None] * xi1 + l22[..., None] * xi2
    c0 = centre - p
    node = (lambda a: a[..., None, :, None])                                      # per-texel (..., N) -> nodes

    def along(a):
        """d . a at the nodes, d = X - p = (c - p) + (x1 U + x2 V) / s, for a (..., N, 3) or (N, 3)."""
        return node(_dot(c0, a)) + (x1 * node(a @ u_ax) + x2 * node(a @ v_ax)) / s

    r2 = node(_dot(c0, c0)) + (2 * (x1 * node(c0 @ u_ax) + x2 * node(c0 @ v_ax)) + (x1 * x1 + x2 * x2) / s) / s
    inv_r = 1 / np.sqrt(r2)
    cos_m = -node(plane) * inv_r
    cos_i = along(n) * inv_r
    wiwo = along(wo) * inv_r
    hlen = np.sqrt(np.maximum(2 + 2 * wiwo, 1e-300))
    cos_h = np.maximum((cos_i + node(cos_o)) / hlen, COS_EPS)
    half = rig.half_extent
    lit = ((np.abs(x1) <= half[0]) & (np.abs(x2) <= half[1]) & (cos_i > COS_EPS) & (node(cos_o) > COS_EPS)
           & (along(np.broadcast_to([0.0, 0.0, 1.0], c0.shape)) * inv_r > COS_EPS) & (node(wo[:, 2]) > COS_EPS))
    a_node = node(alpha)
    lam_i, dlam_i, alam_i = _smith(cos_i, a_node)
    lam_o, dlam_o, alam_o = _smith(node(cos_o), a_node)
    g2 = 1 + lam_i + lam_o
    tan2 = 1 / (cos_h * cos_h) - 1
    sdn = sd[..., None]
    w1, w2 = prep.env_var[index, 0], prep.env_var[index, 1]
    mu_w = prep.env_mu[index]
    beta = np.array([b for b, _ in SLOPE_MIXTURE])[:, None, None]
    log_f = (np.log(beta * node(prep.env_z[index]) / (8 * np.pi * s * s)) - tan2 / (2 * sdn * sdn)
             - np.log(sdn * sdn * g2 * node(np.maximum(cos_o, COS_EPS)) * cos_h ** 4 * r2)
             + np.log(rig.emission(cos_m) * np.maximum(cos_m, 1e-300))
             - 0.5 * ((x1 - node(mu_w[:, 0])) ** 2 / node(w1) + (x2 - node(mu_w[:, 1])) ** 2 / node(w2)))
    log_q = -0.5 * (xi1 * xi1 + xi2 * xi2) - np.log(2 * np.pi * l11 * l22)[..., None]
    weight = np.where(lit, wq * np.exp(np.minimum(log_f - log_q, 700.0)), 0.0)   # (..., K, N, Q)
    w5 = (1 - np.clip((1 + wiwo) / hlen, 0.0, 1.0)) ** 5                       # Schlick's weight at each node
    grads = None
    if derivatives:
        # d log f: through n (cos_h, cos_i, cos_o), through sigma_k and through alpha in Lambda
        m_len = np.sqrt(1 + np.sum(np.asarray(slopes, np.float64) ** 2, axis=-1))
        d_h = 1 / (sdn * sdn * cos_h ** 3) - 4 / cos_h
        d_i = -dlam_i / g2
        d_o = -dlam_o / g2 - 1 / node(np.maximum(cos_o, COS_EPS))
        d_sd = tan2 / sdn ** 3 - 2 / sdn
        grads = []
        for j in (0, 1):
            dn = -n * n[..., j:j + 1]
            dn[..., j] += 1.0
            dn /= m_len[..., None]
            dci = along(dn) * inv_r
            dco = node(_dot(wo, dn))
            grads.append(d_h * (dci + dco) / hlen + d_i * dci + d_o * dco)
        d_alpha = np.where(r * r > ALPHA_MIN, 2 * r, 0.0)
        grads.append((d_sd * sdn / a_node - (alam_i + alam_o) / g2) * node(d_alpha))
        grads.append(np.broadcast_to(d_sd * sdn * KURTOSIS_EXPONENTS[:, None, None], d_h.shape))
        grads = np.stack(grads)                                                   # (4, ..., K, N, Q)
    part_a, part_b = weight * (1 - w5), weight * w5
    lobe, d_lobe = _moments(part_a, x1, x2, None if grads is None else grads * part_a, mean_q, (c11, c12, c22))
    merge = (lambda v: np.moveaxis(v, -3, -2).reshape(v.shape[:-3] + (v.shape[-2], -1)))   # (..., N, K Q)
    fresnel, d_fresnel = _moments(merge(part_b), merge(x1), merge(x2), None if grads is None else merge(grads * part_b),
                                  mean_q[..., 0, :, :], (c11[..., 0, :], c12[..., 0, :], c22[..., 0, :]))
    out = tuple(np.concatenate([v, np.expand_dims(w, k)], axis=k) for v, w, k in zip(lobe, fresnel, (-2, -3, -3, -3)))
    if not derivatives:
        return out
    return out, tuple(np.concatenate([v, np.expand_dims(w, k)], axis=k)
                      for v, w, k in zip(d_lobe, d_fresnel, (-2, -3, -3, -3)))


def _moments(weight, x1, x2, d_weight, mean_q, cov_q):
    """Amplitude, centre, covariance and third central moments of node weights (..., Q) at nodes (x1, x2).

    With ``d_weight`` (4, ..., Q), the weights times the parameter derivatives of
    :math:`\\log f`, also their derivatives: for :math:`a = \\sum c`, :math:`\\mu = \\sum c x / a`,
    :math:`C = \\sum c\\, e e^T / a` and :math:`k = \\sum c\\, e e e / a` (:math:`e = x - \\mu`),
    :math:`\\partial \\log a = E[g]`, :math:`\\partial \\mu = E[g e]`,
    :math:`\\partial C = E[g (e e^T - C)]` and
    :math:`\\partial k_{abc} = E[g (e_a e_b e_c - k_{abc})] - (\\partial\\mu_a C_{bc} + \\partial\\mu_b C_{ac}
    + \\partial\\mu_c C_{ab})`, with E the c-weighted mean. Where the weights vanish, the amplitude
    is 0 and the centre and covariance those of the proposal (``mean_q``, ``cov_q``).
    """
    amp = weight.sum(-1)
    live = amp > 1e-200                          # below, a part contributes nothing (and 1 / amp overflows)
    inv = np.where(live, 1 / np.where(live, amp, 1.0), 0.0)
    m1 = np.where(live, _sum(weight, x1) * inv, mean_q[..., 0])
    m2 = np.where(live, _sum(weight, x2) * inv, mean_q[..., 1])
    e1, e2 = x1 - m1[..., None], x2 - m2[..., None]
    squares = (e1 * e1, e1 * e2, e2 * e2)
    cubes = (e1 * e1 * e1, e1 * e1 * e2, e1 * e2 * e2, e2 * e2 * e2)
    cov = np.stack([np.where(live, _sum(weight, o) * inv, c) for o, c in zip(squares, cov_q)], axis=-1)
    skew = np.stack([_sum(weight, o) * inv for o in cubes], axis=-1)
    out = (amp, np.stack([m1, m2], axis=-1), cov, skew)
    if d_weight is None:
        return out, None
    d_amp = d_weight.sum(-1)
    d_mean = np.stack([_sum(d_weight, e1) * inv, _sum(d_weight, e2) * inv], axis=-1)
    d_cov = np.stack([(_sum(d_weight, o) - d_amp * c) * inv for o, c in zip(squares, np.moveaxis(cov, -1, 0))],
                     axis=-1)
    dm1, dm2 = d_mean[..., 0], d_mean[..., 1]
    v11, v12, v22 = (cov[..., k] for k in range(3))
    shift = (3 * dm1 * v11, 2 * dm1 * v12 + dm2 * v11, dm1 * v22 + 2 * dm2 * v12, 3 * dm2 * v22)
    d_skew = np.stack([(_sum(d_weight, o) - d_amp * k) * inv - sh
                       for o, k, sh in zip(cubes, np.moveaxis(skew, -1, 0), shift)], axis=-1)
    return out, (d_amp * inv, d_mean, d_cov, d_skew)


def _sum(a, b):
    """Sum over the last axis of a * b (an einsum: no product array)."""
    return np.einsum("...q,...q->...", a, b)


def _cubic(skew, f1, f2):
    """The cubic form :math:`\\sum_{abc} k_{abc}\\, \\omega_a \\omega_b \\omega_c` of third moments (k111, k112, k122, k222)."""
    return (skew[..., 0:1] * (f1 * f1 * f1) + 3 * skew[..., 1:2] * (f1 * f1 * f2)
            + 3 * skew[..., 2:3] * (f1 * f2 * f2) + skew[..., 3:4] * (f2 * f2 * f2))


def _waves(amp, mean, cov, skew, freq):
    """amp exp(-i mean.w - w^T C w / 2 + i k(w) / 6): (..., K, N, J) complex64.

    The first three cumulants of each component: :math:`k(\\omega)` is the cubic form of
    its third central moments (:func:`_cubic`), a phase only.

    Single precision is ample: the model's own error is ~1e-3, float32's 1e-7, and it halves the
    memory traffic of the solver's inner loop.
    """
    f1, f2 = (freq[:, k].astype(np.float32) for k in (0, 1))
    single = (lambda a: a.astype(np.float32))
    decay = single(np.log(np.maximum(amp, 1e-300)))[..., None] - 0.5 * (
        single(cov[..., 0:1]) * (f1 * f1) + single(cov[..., 1:2]) * (2 * f1 * f2) + single(cov[..., 2:3]) * (f2 * f2))
    angle = single(mean[..., 0:1]) * f1 + single(mean[..., 1:2]) * f2 - _cubic(single(skew), f1, f2) / 6
    return _cis(decay, angle)


def specular(prep, slopes, roughness, log_kurtosis, *, index=slice(None)):
    """The specular transforms (S_a, S_b), each (..., N, J): the specular term is F0 S_a + S_b.

    Schlick's Fresnel :math:`F_0 (1 - w_5) + w_5` splits the lobe into the part
    that F0 scales (the slope components, weighted by :math:`1 - w_5`) and the
    part it does not (the Fresnel Gaussian, weighted by :math:`w_5`, :func:`lobes`).
    Parameters are those of :func:`lobes`.
    """
    waves = _waves(*lobes(prep, slopes, roughness, log_kurtosis, index=index), prep.frequencies)
    return waves[..., :-1, :, :].sum(axis=-3), waves[..., -1, :, :]


def _cis(log_mag, angle):
    """exp(log_mag - i angle) as complex64, skipping the trigonometry where the magnitude is below e^-30."""
    live = log_mag > -30.0
    every = bool(live.all())
    mag, angle = (np.exp(log_mag), angle) if every else (np.exp(log_mag[live]), angle[live])
    values = np.empty(mag.shape, np.complex64)
    np.multiply(mag, np.cos(angle), out=values.real)                  # written in place: no complex temporaries
    np.multiply(mag, np.sin(-angle), out=values.imag)
    if every:
        return values
    out = np.zeros(log_mag.shape, np.complex64)
    out[live] = values
    return out


def predict(prep, u, *, index=slice(None)):
    """Predicted measurements (N, J, 3) complex for parameters ``u`` (N, P)."""
    u = np.asarray(u, np.float64)
    n = normals(u[:, SLOPES])
    diffuse = np.einsum("njc,nc->nj", prep.kd[index], n)
    spec_a, spec_b = specular(prep, u[:, SLOPES], u[:, ROUGHNESS], u[:, KURTOSIS], index=index)
    return diffuse[..., None] * u[:, None, DIFFUSE] + spec_a[..., None] * u[:, None, SPECULAR] + spec_b[..., None]


def predict_jacobian(prep, u, *, index=slice(None), free=None):
    """Predictions (N, J, 3) and their Jacobian (N, J, 3, P) with respect to ``u`` (N, P).

    Albedo columns are exact (the model is linear in them); the diffuse
    normal columns are analytic (the diffuse term is linear in n). Each
    specular component is :math:`a\\, e^{\\phi(\\omega)}` with a log-phase
    :math:`\\phi` *linear* in the component's centre and covariance, so

    .. math:: \\partial S / \\partial p = \\sum_k a_k e^{\\phi_k}
              \\left(\\partial \\log a_k / \\partial p - i \\omega^T \\partial \\mu_k / \\partial p
              - \\tfrac12 \\omega^T (\\partial C_k / \\partial p)\\, \\omega\\right)

    with the per-texel derivatives of (a, mu, C) and of the Fresnel weight
    from :func:`lobes` (analytic, no frequency axis): the complex exponentials are
    evaluated once. ``free`` (P,) bool zeroes the columns of frozen parameters.
    """
    u = np.asarray(u, np.float64)
    count = len(u)
    free = np.ones(len(PARAMS), bool) if free is None else np.asarray(free, bool)
    freq = prep.frequencies
    f1, f2 = freq[:, 0].astype(np.float32), freq[:, 1].astype(np.float32)
    kd = prep.kd[index]
    q = u[:, SLOPES]
    n = normals(q)
    diffuse = np.einsum("njc,nc->nj", kd, n)
    params, grads = lobes(prep, q, u[:, ROUGHNESS], u[:, KURTOSIS], index=index, derivatives=True)
    waves = _waves(*params, freq)                                     # (K + 1, N, J)
    part_a, part_b = waves[:-1].sum(axis=0), waves[-1]                # F0 times part_a, plus part_b
    f0 = u[:, SPECULAR]
    single = (lambda a: np.asarray(a, np.float32))                  # per-texel factors of complex64 columns
    pred = diffuse[..., None] * u[:, None, DIFFUSE] + part_a[..., None] * f0[:, None, :] + part_b[..., None]
    jac = np.zeros((count, len(PARAMS), len(freq), 3), np.complex64)    # parameter axis second
    for c in range(3):
        if free[c]:
            jac[:, c, :, c] = diffuse
        if free[3 + c]:
            jac[:, 3 + c, :, c] = part_a
    f0, albedo = single(f0), single(u[:, DIFFUSE])
    m_norm = np.sqrt(1 + np.sum(q * q, axis=1))
    for slot, k in enumerate((7, 8, ROUGHNESS, KURTOSIS)):
        if not free[k]:
            continue
        dlog, dm, dc, dk = (single(g[slot]) for g in grads)
        dphase = np.empty(waves.shape, np.complex64)
        dphase.real = dlog[..., None] - 0.5 * (dc[..., 0:1] * (f1 * f1) + dc[..., 1:2] * (2 * f1 * f2)
                                               + dc[..., 2:3] * (f2 * f2))
        dphase.imag = _cubic(dk, f1, f2) / 6 - (dm[..., 0:1] * f1 + dm[..., 1:2] * f2)
        d_waves = waves * dphase
        col = d_waves[:-1].sum(axis=0)[..., None] * f0[:, None, :] + d_waves[-1][..., None]
        if slot < 2:
            # analytic diffuse normal derivative: dn/dq_j = (e_j - n n_j) / |m|
            dn = -n * n[:, slot:slot + 1]
            dn[:, slot] += 1.0
            dn /= m_norm[:, None]
            col += np.einsum("njc,nc->nj", kd, single(dn))[..., None] * albedo[:, None, :]
        jac[:, k] = col
    return pred, np.moveaxis(jac, 1, -1)
