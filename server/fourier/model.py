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
2. Slopes map to the monitor by the first-order (affine) approximation of
   the reflection and the ray-plane intersection at the mirror point,
   :math:`x \\approx x_0 + J m`, so component k, :math:`N(0, \\sigma_k^2 I)` in
   slopes, becomes the normalised :math:`N(x_0, \\Sigma_k = \\sigma_k^2 J J^T)`
   (the geometric terms drop out, the thesis 5.2.1).
3. The remaining factor :math:`G_2 (h\\cdot\\omega_o) / (\\cos_o \\cos\\theta_h)`
   is averaged over four points of each component (:func:`_lobe_factor`,
   which also cuts what falls below the horizon); the emission falloff E is
   taken at the mirror direction; Fresnel at the mirror point,
   :math:`F = F_0 (1 - w_5) + w_5` with :math:`w_5 = (1 - n\\cdot\\omega_o)^5`.
   (A radial Gaussian for E inside the envelope, tried first, was 5% off for
   tilted normals; E averaged over the lobe's points, 25% off for the widest lobes.)
4. The envelope is the window, a diagonal Gaussian with peak R,
   :math:`\\Sigma_W = \\mathrm{diag}(\\sigma_w^2)`, :math:`\\mu_W = 0`, and the
   product of lobe and envelope is Gaussian (eqs. 3.50-3.53) with transform (eq. 3.49)

.. math:: S(\\omega) = \\sum_k \\beta_k\\, g_k E\\, R\\, 2\\pi |\\Sigma_W|^{1/2}\\,
          N(x_0; \\mu_W, \\Sigma_k + \\Sigma_W)\\, e^{-i \\mu_{k}^T \\omega - \\frac12 \\omega^T C_{k} \\omega}

with :math:`g_k` the averaged factor of step 3,
:math:`C_k = \\Sigma_W - \\Sigma_W (\\Sigma_k + \\Sigma_W)^{-1} \\Sigma_W` and
:math:`\\mu_k = \\mu_W + \\Sigma_W (\\Sigma_k + \\Sigma_W)^{-1} (x_0 - \\mu_W)`
(stable as :math:`\\Sigma_k \\to 0`, a mirror), and :math:`M_s = (\\rho_s (1 - w_5) + w_5)\\, S`.
Against the simulator, a flat GGX texel's transform is within 1.3% for
roughness <= 0.3 and 4% at any roughness; rough lobes of tilted normals are
worse (13-28% at roughness 0.45-0.7, where the affine map no longer holds).

Parameters
----------
Per texel, the vector of :data:`PARAMS`: diffuse RGB, specular F0 RGB,
roughness r (GGX alpha = r^2), the normal as slopes (q1, q2) with
n = (q1, q2, 1) / |.| (q = -grad h for a height field h), and log kappa.
"""

from __future__ import annotations

import typing

import numpy as np
from scipy import optimize

from server.material.microfacet import ALPHA_MIN, MIN_ROUGHNESS, smith_lambda_isotropic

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
    # specular envelope: the window (the emission is taken at the lobe's centre, in specular())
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


def lobes(prep, slopes, roughness, log_kurtosis, *, index=slice(None)):
    """Per-texel Gaussians of the specular term (no frequency dimension).

    Parameters
    ----------
    prep : Prepared
    slopes : (..., N, 2) ndarray
    roughness, log_kurtosis : (..., N) ndarrays
    index : slice or index array
        Texels of ``prep`` the arrays refer to.

    Returns
    -------
    amp : (..., K, N) ndarray
        Weight of each of the K = len(SLOPE_MIXTURE) components (zero where the
        mirror direction misses the monitor's side).
    mean : (..., K, N, 2) ndarray
        Centres of the lobe-times-window Gaussians (pattern coordinates).
    cov : (..., K, N, 3) ndarray
        Their covariances (c11, c12, c22).
    w5 : (..., N) ndarray
        Fresnel weight (1 - n.wo)^5.
    """
    rig = prep.rig
    s = rig.scale
    centre, u_ax, v_ax, nm = (np.asarray(rig.monitor_centre), np.asarray(rig.monitor_u),
                              np.asarray(rig.monitor_v), rig.normal)
    wo, p, plane = prep.wo[index], prep.points[index], prep.plane_dist[index]
    n = normals(slopes)
    cos_o = _dot(n, wo)
    refl = 2 * cos_o[..., None] * n - wo
    nd = refl @ nm
    ok = (cos_o > 1e-6) & (nd < -1e-6) & (refl[..., 2] > 1e-6)
    nd = np.where(ok, nd, -1.0)
    tau = plane / nd
    hit = p + tau[..., None] * refl - centre
    x0 = s * np.stack([hit @ u_ax, hit @ v_ax], axis=-1)
    # tangent frame of n and the slope -> monitor Jacobian J (2 x 2)
    t = np.zeros_like(n)
    t[..., 0] = 1.0
    t = t - n[..., :1] * n
    t /= np.sqrt(_dot(t, t))[..., None]
    b = np.cross(n, t)
    cols = []
    for axis in (t, b):
        dwi = 2 * (cos_o[..., None] * axis + _dot(wo, axis)[..., None] * n)
        dx = tau[..., None] * (dwi - refl * ((dwi @ nm) / nd)[..., None])
        cols.append(np.stack([dx @ u_ax, dx @ v_ax], axis=-1) * s)
    j00, j10 = cols[0][..., 0], cols[0][..., 1]
    j01, j11 = cols[1][..., 0], cols[1][..., 1]
    aa, bb, dd = j00 * j00 + j01 * j01, j00 * j10 + j01 * j11, j10 * j10 + j11 * j11
    alpha = np.maximum(np.asarray(roughness, np.float64) ** 2, ALPHA_MIN)
    kappa = np.exp(np.asarray(log_kurtosis, np.float64))
    w1, w2 = prep.env_var[index, 0], prep.env_var[index, 1]
    mu_w = prep.env_mu[index]
    dvec = x0 - mu_w
    co = np.clip(cos_o, 1e-6, 1.0)
    emission = rig.emission(np.clip(-(refl @ nm), 0.0, 1.0))
    amps, means, covs = [], [], []
    for (beta, width), k_exp in zip(SLOPE_MIXTURE, KURTOSIS_EXPONENTS):
        sd = width * alpha * kappa ** k_exp
        var = sd * sd
        a_, b_, d_ = var * aa + w1, var * bb, var * dd + w2
        det = a_ * d_ - b_ * b_
        quad = (d_ * dvec[..., 0] ** 2 - 2 * b_ * dvec[..., 0] * dvec[..., 1] + a_ * dvec[..., 1] ** 2) / det
        amp = beta * prep.env_z[index] * np.sqrt(w1 * w2 / det) * np.exp(-0.5 * quad)
        amps.append(np.where(ok, amp * emission * _lobe_factor(n, t, b, wo, co, sd, alpha), 0.0))
        covs.append(np.stack([w1 - w1 * w1 * d_ / det, w1 * w2 * b_ / det, w2 - w2 * w2 * a_ / det], axis=-1))
        means.append(np.stack([mu_w[..., 0] + w1 * (d_ * dvec[..., 0] - b_ * dvec[..., 1]) / det,
                               mu_w[..., 1] + w2 * (a_ * dvec[..., 1] - b_ * dvec[..., 0]) / det], axis=-1))
    return np.stack(amps, -2), np.stack(means, -3), np.stack(covs, -3), (1 - co) ** 5


def _waves(amp, mean, cov, freq):
    """amp exp(-i mean.w - w^T C w / 2): (..., K, N, J) complex64.

    Single precision is ample: the model's own error is ~1e-3, float32's 1e-7, and it halves the
    memory traffic of the solver's inner loop.
    """
    f1, f2 = (freq[:, k].astype(np.float32) for k in (0, 1))
    single = (lambda a: a.astype(np.float32))
    decay = single(np.log(np.maximum(amp, 1e-300)))[..., None] - 0.5 * (
        single(cov[..., 0:1]) * (f1 * f1) + single(cov[..., 1:2]) * (2 * f1 * f2) + single(cov[..., 2:3]) * (f2 * f2))
    angle = single(mean[..., 0:1]) * f1 + single(mean[..., 1:2]) * f2
    return _cis(decay, angle)


def specular(prep, slopes, roughness, log_kurtosis, *, index=slice(None)):
    """The specular transform S (..., N, J) and the Fresnel weight w5 (..., N).

    Parameters are those of :func:`lobes`.
    """
    amp, mean, cov, w5 = lobes(prep, slopes, roughness, log_kurtosis, index=index)
    return _waves(amp, mean, cov, prep.frequencies).sum(axis=-3), w5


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


def _lobe_factor(n, t, b, wo, cos_o, sd, alpha):
    """Mean of :math:`G_2\\, (h\\cdot\\omega_o) / (\\cos_o \\cos\\theta_h)` over a slope Gaussian.

    Four points at :math:`\\pm\\sigma` along t and b (:math:`\\pm\\sqrt2\\,\\sigma`
    would match the second moments, but over-weights the horizon cut of the
    widest components: measured against the simulator, the DC error of a flat
    GGX texel is then within 4% for every roughness, 1% below 0.4); a point whose
    reflected direction falls below the horizon or the tangent plane counts zero.
    """
    total = 0.0
    lam_o = smith_lambda_isotropic(cos_o, alpha)
    for axis in (t, -t, b, -b):
        h = n + sd[..., None] * axis
        h = h / np.sqrt(_dot(h, h))[..., None]
        hw = _dot(h, wo)
        wi = 2 * hw[..., None] * h - wo
        cos_i = _dot(wi, n)
        cos_h = _dot(h, n)
        g2 = 1.0 / (1 + smith_lambda_isotropic(cos_i, alpha) + lam_o)
        up = (cos_i > 1e-6) & (wi[..., 2] > 1e-6) & (hw > 0)
        total = total + np.where(up, g2 * hw / (cos_o * cos_h), 0.0)
    return 0.25 * total


def predict(prep, u, *, index=slice(None)):
    """Predicted measurements (N, J, 3) complex for parameters ``u`` (N, P)."""
    u = np.asarray(u, np.float64)
    n = normals(u[:, SLOPES])
    diffuse = np.einsum("njc,nc->nj", prep.kd[index], n)
    spec, w5 = specular(prep, u[:, SLOPES], u[:, ROUGHNESS], u[:, KURTOSIS], index=index)
    f = u[:, SPECULAR] * (1 - w5)[:, None] + w5[:, None]
    return diffuse[..., None] * u[:, None, DIFFUSE] + spec[..., None] * f[:, None, :]


def predict_jacobian(prep, u, *, index=slice(None), step=1e-6, free=None):
    """Predictions (N, J, 3) and their Jacobian (N, J, 3, P) with respect to ``u`` (N, P).

    Albedo columns are exact (the model is linear in them); the diffuse
    normal columns are analytic (the diffuse term is linear in n). Each
    specular component is :math:`a\\, e^{\\phi(\\omega)}` with a log-phase
    :math:`\\phi` *linear* in the component's centre and covariance, so

    .. math:: \\partial S / \\partial p = \\sum_k a_k e^{\\phi_k}
              \\left(\\partial \\log a_k / \\partial p - i \\omega^T \\partial \\mu_k / \\partial p
              - \\tfrac12 \\omega^T (\\partial C_k / \\partial p)\\, \\omega\\right)

    is exact given the per-texel derivatives of (a, mu, C), which are
    one-sided differences (float64, ``step``) of :func:`lobes`, cheap because
    they carry no frequency axis: the complex exponentials are evaluated once.
    ``free`` (P,) bool zeroes the columns of frozen parameters.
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
    # perturbations: base, then one step for slope_x, slope_y, roughness (backward: it may sit at its
    # upper bound) and log_kurtosis
    active = [(k, axis) for k, axis in [(7, 0), (8, 1), (ROUGHNESS, None), (KURTOSIS, None)] if free[k]]
    signs = []
    stack_q, stack_r, stack_k = [q], [u[:, ROUGHNESS]], [u[:, KURTOSIS]]
    for k, axis in active:
        qq, rr, kk = q.copy(), u[:, ROUGHNESS].copy(), u[:, KURTOSIS].copy()
        sign = -1.0 if k == ROUGHNESS else 1.0
        if axis is not None:
            qq[:, axis] += step
        elif k == ROUGHNESS:
            rr -= step
        else:
            kk += step
        signs.append(sign)
        stack_q.append(qq)
        stack_r.append(rr)
        stack_k.append(kk)
    amp, mean, cov, w5 = lobes(prep, np.stack(stack_q), np.stack(stack_r), np.stack(stack_k), index=index)
    waves = _waves(amp[0], mean[0], cov[0], freq)                     # (K, N, J)
    spec = waves.sum(axis=0)
    f0 = u[:, SPECULAR]
    single = (lambda a: np.asarray(a, np.float32))                  # per-texel factors of complex64 columns
    part_a = spec * (1 - w5[0])[:, None]                              # multiplies F0
    part_b = spec * w5[0][:, None]
    pred = diffuse[..., None] * u[:, None, DIFFUSE] + part_a[..., None] * f0[:, None, :] + part_b[..., None]
    w5_0 = single(w5[0])[:, None]
    jac = np.zeros((count, len(PARAMS), len(freq), 3), np.complex64)    # parameter axis second
    for c in range(3):
        if free[c]:
            jac[:, c, :, c] = diffuse
        if free[3 + c]:
            jac[:, 3 + c, :, c] = part_a
    f0, albedo = single(f0), single(u[:, DIFFUSE])
    m_norm = np.sqrt(1 + np.sum(q * q, axis=1))
    live = amp[0] > 0
    for slot, (k, axis) in enumerate(active):
        scale = signs[slot] / step
        dlog = single(np.where(live, (amp[slot + 1] - amp[0]) / np.where(live, amp[0], 1.0), 0.0) * scale)
        dm = single((mean[slot + 1] - mean[0]) * scale)                                             # (K, N, 2)
        dc = single((cov[slot + 1] - cov[0]) * scale)
        dphase = np.empty(waves.shape, np.complex64)
        dphase.real = dlog[..., None] - 0.5 * (dc[..., 0:1] * (f1 * f1) + dc[..., 1:2] * (2 * f1 * f2)
                                               + dc[..., 2:3] * (f2 * f2))
        dphase.imag = -(dm[..., 0:1] * f1 + dm[..., 1:2] * f2)
        d_spec = np.einsum("knj,knj->nj", waves, dphase)
        d_w5 = single((w5[slot + 1] - w5[0]) * scale)[:, None]
        d_a = (1 - w5_0) * d_spec - d_w5 * spec
        d_b = w5_0 * d_spec + d_w5 * spec
        col = d_a[..., None] * f0[:, None, :] + d_b[..., None]
        if axis is not None:
            # analytic diffuse normal derivative: dn/dq_j = (e_j - n n_j) / |m|
            dn = -n * n[:, axis:axis + 1]
            dn[:, axis] += 1.0
            dn /= m_norm[:, None]
            col += np.einsum("njc,nc->nj", kd, single(dn))[..., None] * albedo[:, None, :]
        jac[:, k] = col
    return pred, np.moveaxis(jac, 1, -1)
