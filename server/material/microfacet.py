"""Shared microfacet maths: roughness mapping, GGX, Smith masking, Schlick, frames.

Conventions, stated once for all of :mod:`server.material`:

- **Directions.** ``wi`` points from the surface toward the light, ``wo`` from
  the surface toward the viewer (pbrt's names; Mitsuba's ``si.wi`` is our
  ``wo``). Both are unit vectors leaving the surface. ``h = (wi + wo) / |wi + wo|``.
- **The BRDF excludes the cosine.** A model's ``f_r(wi, wo)`` is the pbrt-style
  BRDF, e.g. ``D G2 F / (4 |n.wi| |n.wo|)`` for GGX; the renderer multiplies by
  ``max(0, n.wi)`` (and by ``I / r**2``).
- **Shading frame.** Per texel, the raw normal-map vector ``m`` is normalised to
  ``n = m / |m|``. The tangent starts from the anisotropy direction in tangent
  space, ``t0 = (cos phi, sin phi, 0)`` (phi = ``anisotropy_rotation``,
  counter-clockwise from +X toward +Y), and is Gram-Schmidt orthonormalised
  against n: ``t = normalize(t0 - (t0.n) n)``; the bitangent is ``b = n x t``.
  (t, b, n) is right-handed and equals world (x, y, z) for a flat normal and
  phi = 0. Tangent space is world space for the flat sample (z = 0 plane).
  For isotropic shading the frame is arbitrary; we take t0 = +X, or +Y where
  ``|n_x| > 0.9``, so that the projection never degenerates.
- **Local coordinates** of a direction w are ``(w.t, w.b, w.n)``; ``alpha_t``
  is the roughness along t, ``alpha_b`` along b.
- **Roughness.** ``alpha = roughness**2`` (glTF), clamped to
  :data:`ALPHA_MIN`; anisotropy s as in glTF KHR_materials_anisotropy:
  ``alpha_t = alpha + (1 - alpha) s**2``, ``alpha_b = alpha``.

Derivatives. Every lobe returns, on request, its partial derivatives with
respect to the local coordinates of h, wi and wo and to ``alpha_t``,
``alpha_b``. Because a local coordinate is a dot product with a frame vector,
the gradient of a lobe value K with respect to the frame vector t, *treating t,
b, n as independent*, is ``g_t = sum_w dK/dw_x * w`` over w in (h, wi, wo), and
likewise for b (y) and n (z). :func:`frame_vjp` then carries (g_t, g_b, g_n)
through the frame construction to the raw normal m and the angle phi; see its
Notes for the derivation.

Examples
--------
The frame of a flat texel with phi = 90 degrees: t = +Y, b = -X.

>>> fr = tangent_frame(np.array([0.0, 0.0, 1.0]), np.array(np.pi / 2))
>>> np.round(fr.t, 12) + 0.0, np.round(fr.b, 12) + 0.0
(array([0., 1., 0.]), array([-1.,  0.,  0.]))

GGX is normalised: the projected microfacet area integrates to one.

>>> th, ph = np.meshgrid(np.linspace(0, np.pi / 2, 2001), np.linspace(0, 2 * np.pi, 401), indexing="ij")
>>> m = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
>>> integrand = ggx_d(m, 0.3, 0.6) * m[..., 2] * np.sin(th)
>>> bool(abs(np.trapezoid(np.trapezoid(integrand, ph[0], axis=1), th[:, 0]) - 1) < 1e-4)
True
"""

from __future__ import annotations

import dataclasses
import typing

import numpy as np

ALPHA_MIN = 1e-3
"""Smallest alpha used (alpha_t and alpha_b are clamped to it; the derivative
is zero below). D peaks at 1 / (pi ALPHA_MIN**2) ~ 3e5, finite in float32."""

MIN_ROUGHNESS = 0.03
"""Smallest perceptual roughness, of the procedural materials and of every
fit (the fits reach it through :func:`roughness_from_logit`). Its alpha,
9e-4, is just under :data:`ALPHA_MIN`, so a fit can reach the sharpest lobe
the renderer draws (roughness 0.0316 and below). The benchmark materials
stay above roughness 0.09."""

COS_EPS = 1e-8
"""Directions with a cosine (geometric or shading) at or below this count as
back-facing: zero radiance and zero gradient."""

_ISO_SWITCH = 0.9


class LobeGrad(typing.NamedTuple):
    """Partial derivatives of a lobe value K (each shaped like K, plus a trailing
    3 for local directions). ``None`` means identically zero."""

    h: np.ndarray | None
    wi: np.ndarray | None
    wo: np.ndarray | None
    alpha_t: np.ndarray | None
    alpha_b: np.ndarray | None


class Alpha(typing.NamedTuple):
    """Roughness parameters of a texel and their derivatives with respect to the maps."""

    t: np.ndarray
    b: np.ndarray
    dt_droughness: np.ndarray
    dt_danisotropy: np.ndarray | None
    db_droughness: np.ndarray


def roughness_to_alpha(roughness, anisotropy=None):
    """Map perceptual roughness (and anisotropy strength) to (alpha_t, alpha_b).

    Parameters
    ----------
    roughness : ndarray
        Perceptual roughness r (any shape).
    anisotropy : ndarray, optional
        Strength s, same shape; None for isotropic.

    Returns
    -------
    Alpha
        ``t``, ``b`` (float64, >= ALPHA_MIN) and their derivatives
        ``dt_droughness``, ``dt_danisotropy`` (None when isotropic) and
        ``db_droughness``.

    Notes
    -----
    .. math:: \\alpha = \\max(r^2, \\alpha_{min}),\\quad
              \\alpha_t = \\max(\\alpha + (1 - \\alpha) s^2, \\alpha_{min}),\\quad
              \\alpha_b = \\alpha

    References
    ----------
    Khronos, KHR_materials_anisotropy extension specification (glTF 2.0).
    """
    r = np.asarray(roughness, np.float64)
    a = r * r
    free = a > ALPHA_MIN
    alpha = np.where(free, a, ALPHA_MIN)
    dalpha = np.where(free, 2.0 * r, 0.0)
    if anisotropy is None:
        return Alpha(alpha, alpha, dalpha, None, dalpha)
    s = np.asarray(anisotropy, np.float64)
    s2 = s * s
    at = alpha + (1.0 - alpha) * s2
    free_t = at > ALPHA_MIN
    return Alpha(np.where(free_t, at, ALPHA_MIN), alpha,
                 np.where(free_t, dalpha * (1.0 - s2), 0.0),
                 np.where(free_t, 2.0 * (1.0 - alpha) * s, 0.0), dalpha)


def roughness_from_logit(z):
    """Perceptual roughness of an unconstrained fit variable, in (:data:`MIN_ROUGHNESS`, 1).

    Parameters
    ----------
    z : ndarray
        The fit variable (any shape, any real value).

    Returns
    -------
    ndarray
        ``r = r_min + (1 - r_min) sigmoid(z)``, float64; its derivative is
        ``dr/dz = (1 - r_min) q (1 - q)`` with ``q = sigmoid(z)``.

    Examples
    --------
    >>> round(float(roughness_from_logit(roughness_logit(0.4))), 12)
    0.4
    >>> float(roughness_from_logit(-np.inf))
    0.03
    """
    q = 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, np.float64)))
    return MIN_ROUGHNESS + (1.0 - MIN_ROUGHNESS) * q


def roughness_logit_slope(z):
    """``dr/dz`` of :func:`roughness_from_logit`: ``(1 - r_min) q (1 - q)`` with ``q = sigmoid(z)``, float64.

    >>> round(float(roughness_logit_slope(0.0)), 4)
    0.2425
    """
    q = 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, np.float64)))
    return (1.0 - MIN_ROUGHNESS) * q * (1.0 - q)


def roughness_logit(roughness, *, eps=1e-6):
    """The fit variable of a perceptual roughness: the inverse of :func:`roughness_from_logit`.

    Parameters
    ----------
    roughness : array_like
        Perceptual roughness (any shape).
    eps : float, optional
        ``q = (r - r_min) / (1 - r_min)`` is clipped to ``[eps, 1 - eps]``
        first, so roughness at or outside the ends maps to a finite variable
        (``|z| <= log((1 - eps) / eps)``).

    Returns
    -------
    ndarray
        ``z = log(q / (1 - q))``, float64.
    """
    q = np.clip((np.asarray(roughness, np.float64) - MIN_ROUGHNESS) / (1.0 - MIN_ROUGHNESS), eps, 1.0 - eps)
    return np.log(q / (1.0 - q))


def ggx_d(m, alpha_t, alpha_b, *, grad=False):
    """Anisotropic GGX (Trowbridge-Reitz) normal distribution D(m).

    Parameters
    ----------
    m : (..., 3) ndarray
        Unit microfacet normal in local coordinates, m_z > 0.
    alpha_t, alpha_b : ndarray or float
        Roughness along t and b (broadcast against ``m[..., 0]``).
    grad : bool
        Also return dD/dm (..., 3), dD/dalpha_t and dD/dalpha_b.

    Notes
    -----
    .. math:: D(m) = \\frac{1}{\\pi \\alpha_t \\alpha_b\\, q^2},\\quad
              q = \\frac{m_x^2}{\\alpha_t^2} + \\frac{m_y^2}{\\alpha_b^2} + m_z^2

    so dD/dq = -2 D / q.

    References
    ----------
    Walter et al., "Microfacet models for refraction through rough surfaces", EGSR 2007;
    Heitz, "Understanding the masking-shadowing function in microfacet-based BRDFs", JCGT 2014.
    """
    x, y, z = m[..., 0], m[..., 1], m[..., 2]
    xa, yb = x / alpha_t, y / alpha_b
    q = xa * xa + yb * yb + z * z
    d = 1.0 / (np.pi * alpha_t * alpha_b * q * q)
    if not grad:
        return d
    c = -4.0 * d / q
    dm = np.stack([c * xa / alpha_t, c * yb / alpha_b, c * z], axis=-1)
    dat = d * (4.0 * xa * xa / q - 1.0) / alpha_t
    dab = d * (4.0 * yb * yb / q - 1.0) / alpha_b
    return d, dm, dat, dab


def smith_lambda(w, alpha_t, alpha_b, *, grad=False):
    """GGX Smith Lambda(w) for a local direction w with w_z > 0.

    Notes
    -----
    .. math:: \\Lambda = \\frac{\\sqrt{1 + \\tau} - 1}{2} = \\frac{\\tau}{2(\\sqrt{1+\\tau} + 1)},\\quad
              \\tau = \\frac{\\alpha_t^2 w_x^2 + \\alpha_b^2 w_y^2}{w_z^2},\\quad
              \\frac{d\\Lambda}{d\\tau} = \\frac{1}{4\\sqrt{1+\\tau}}

    With ``grad``, also returns dLambda/dw (..., 3), dLambda/dalpha_t, dLambda/dalpha_b.
    """
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    ax, ay = alpha_t * x, alpha_b * y
    z2 = z * z
    tau = (ax * ax + ay * ay) / z2
    root = np.sqrt(1.0 + tau)
    lam = tau / (2.0 * (root + 1.0))
    if not grad:
        return lam
    k = 1.0 / (4.0 * root)
    dw = np.stack([k * 2.0 * alpha_t * ax / z2, k * 2.0 * alpha_b * ay / z2, -k * 2.0 * tau / z], axis=-1)
    return lam, dw, k * 2.0 * ax * x / z2, k * 2.0 * ay * y / z2


def smith_lambda_isotropic(cos_theta, alpha):
    """GGX Smith Lambda of an isotropic lobe for a direction given by its cosine to the normal.

    :func:`smith_lambda` with ``alpha_t = alpha_b = alpha``, for callers that
    hold ``cos_theta = w.n`` rather than local coordinates: ``tau = alpha**2
    tan**2 theta``. ``cos_theta`` is clipped to [1e-6, 1] (directions at or
    below the horizon get the grazing value; callers mask them).

    Examples
    --------
    >>> w = np.array([0.6, 0.0, 0.8])
    >>> bool(np.isclose(smith_lambda_isotropic(0.8, 0.3), smith_lambda(w, 0.3, 0.3)))
    True
    """
    c = np.clip(cos_theta, 1e-6, 1.0)
    tau = alpha * alpha * (1.0 - c * c) / (c * c)
    return tau / (2.0 * (np.sqrt(1.0 + tau) + 1.0))


def smith_g2(wi, wo, alpha_t, alpha_b):
    """Height-correlated Smith masking-shadowing ``G2 = 1 / (1 + Lambda(wi) + Lambda(wo))``."""
    return 1.0 / (1.0 + smith_lambda(wi, alpha_t, alpha_b) + smith_lambda(wo, alpha_t, alpha_b))


def schlick_weight(cos_theta):
    """Schlick's ``(1 - cos)**5`` for ``cos`` clipped to [0, 1]; F = F0 + (1 - F0) * weight."""
    c = 1.0 - np.clip(cos_theta, 0.0, 1.0)
    c2 = c * c
    return c2 * c2 * c


def schlick_fresnel(f0, cos_theta):
    """Schlick's Fresnel approximation ``F0 + (1 - F0) (1 - cos)**5``.

    References
    ----------
    Schlick, "An inexpensive BRDF model for physically-based rendering", CGF 1994.
    """
    return f0 + (1.0 - f0) * schlick_weight(cos_theta)


@dataclasses.dataclass(frozen=True)
class Frame:
    """Per-texel shading frame (all float64, (..., 3) unless noted) and what
    :func:`frame_vjp` needs to differentiate it."""

    n: np.ndarray
    t: np.ndarray
    b: np.ndarray
    m_norm: np.ndarray          # (...) |m|
    u_norm: np.ndarray          # (...) |t0 - (t0.n) n|
    t0: np.ndarray
    t0_dot_n: np.ndarray        # (...)
    dt0_drotation: np.ndarray | None

    def local(self, w):
        """Local coordinates (w.t, w.b, w.n) of world directions w (..., 3)."""
        return np.stack([_dot(w, self.t), _dot(w, self.b), _dot(w, self.n)], axis=-1)


def tangent_frame(normal, rotation=None):
    """Build the shading frame from raw normals and anisotropy angles.

    Parameters
    ----------
    normal : (..., 3) ndarray
        Raw normal-map vectors m (need not be unit; a zero vector, |m| <= 1e-12,
        shades as the flat normal, with gradients as if |m| = 1).
    rotation : (...) ndarray, optional
        Tangent angle phi (radians); None: isotropic, frame chosen for robustness.

    Returns
    -------
    Frame
    """
    m = np.asarray(normal, np.float64)
    m_norm = np.sqrt(_dot(m, m))
    valid = m_norm > 1e-12
    m_norm = np.where(valid, m_norm, 1.0)
    n = np.where(valid[..., None], m / m_norm[..., None], [0.0, 0.0, 1.0])
    if rotation is None:
        use_y = np.abs(n[..., 0]) > _ISO_SWITCH
        t0 = np.zeros_like(n)
        t0[..., 0] = ~use_y
        t0[..., 1] = use_y
        dt0 = None
    else:
        phi = np.asarray(rotation, np.float64)
        c, s = np.cos(phi), np.sin(phi)
        zero = np.zeros_like(phi)
        t0 = np.stack([c, s, zero], axis=-1)
        dt0 = np.stack([-s, c, zero], axis=-1)
    tn = _dot(t0, n)
    u = t0 - tn[..., None] * n
    u_norm = np.maximum(np.sqrt(_dot(u, u)), 1e-9)
    t = u / u_norm[..., None]
    return Frame(n, t, np.cross(n, t), m_norm, u_norm, t0, tn, dt0)


def frame_vjp(frame, g_t, g_b, g_n):
    """Carry gradients with respect to (t, b, n) back to the raw normal and the angle.

    Parameters
    ----------
    frame : Frame
    g_t, g_b, g_n : (..., 3) ndarray
        dK/dt, dK/db, dK/dn of some scalar K, treating the three vectors as independent.

    Returns
    -------
    g_normal : (..., 3) ndarray
        dK/dm for the raw normal-map vector m.
    g_rotation : (...) ndarray or None
        dK/dphi (None for an isotropic frame, whose t0 does not depend on phi).

    Notes
    -----
    Reverse mode through ``b = n x t``, ``t = u / |u|``, ``u = t0 - (t0.n) n``,
    ``n = m / |m|``, ``t0 = (cos phi, sin phi, 0)``:

    .. math::
        \\bar t &= g_t + g_b \\times n, \\qquad \\bar n = g_n + t \\times g_b \\\\
        \\bar u &= (\\bar t - (\\bar t\\cdot t)\\, t) / |u| \\\\
        \\bar n &\\mathrel{+}= -(\\bar u\\cdot n)\\, t_0 - (t_0\\cdot n)\\, \\bar u, \\qquad
        \\bar t_0 = \\bar u - (\\bar u\\cdot n)\\, n \\\\
        \\bar m &= (\\bar n - (\\bar n\\cdot n)\\, n) / |m|, \\qquad
        \\bar\\phi = \\bar t_0 \\cdot (-\\sin\\phi, \\cos\\phi, 0)

    (using ``g_b . (dn x t) = dn . (t x g_b)`` and ``g_b . (n x dt) = dt . (g_b x n)``).
    """
    n, t = frame.n, frame.t
    gt = g_t + np.cross(g_b, n)
    gn = g_n + np.cross(t, g_b)
    gu = (gt - _dot(gt, t)[..., None] * t) / frame.u_norm[..., None]
    gun = _dot(gu, n)
    gn = gn - gun[..., None] * frame.t0 - frame.t0_dot_n[..., None] * gu
    g_m = (gn - _dot(gn, n)[..., None] * n) / frame.m_norm[..., None]
    if frame.dt0_drotation is None:
        return g_m, None
    g_t0 = gu - gun[..., None] * n
    return g_m, _dot(g_t0, frame.dt0_drotation)


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)
