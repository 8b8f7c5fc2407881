"""The integrand of the image formation integral: transport from the monitor to a texel, times its BRDF.

Image formation (the thesis, eq. 5.2), with the conventions of
:mod:`server.fourier.rig`: the radiance of texel p toward the eye e under a
monitor showing grey levels P(X) is

.. math::

    L(p \\to e) = \\int_{\\text{monitor}} f_r(\\omega_i, \\omega_o)\\, \\max(0, n\\cdot\\omega_i)\\,
        R\\, E(\\cos\\theta_m)\\, P(X)\\, \\frac{\\cos\\theta_m}{|X - p|^2}\\, dA(X)

with :math:`\\omega_i = (X - p)/|X - p|`, :math:`\\cos\\theta_m = -N\\cdot\\omega_i`
(N the monitor normal), R the white radiance and E the emission falloff. f_r is
the material's own BRDF: :func:`server.material.brdf` (:func:`_brdf_terms`;
isotropic GGX is evaluated by the same formulas, inline, for speed,
:func:`_ggx_terms`; a test checks it against ``brdf``). By linearity the
complex measurement under the windowed plane wave is the same integral with
:math:`P = w(x) e^{-i\\omega^T x}`.

The geometry (:func:`_transport` at any monitor points, :func:`_grid_transport`
on tensor grids of them) gives the cosines and the emission factor
:math:`E(\\cos\\theta_m) \\cos\\theta_m / |X - p|^2`, zero where a direction is
below the texel's or the sample's horizon or behind the monitor.
"""

from __future__ import annotations

import numpy as np

from server.material import brdf
from server.material.microfacet import COS_EPS


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _transport(rig, p, normal, wo, positions, area):
    """Geometry of texels (n, 3) toward monitor points (n, m, 3): wi, cos_i, cos_o and the emission factor."""
    d = positions - p[:, None, :]
    r2 = np.einsum("nmk,nmk->nm", d, d)
    wi = d / np.sqrt(r2)[..., None]
    cos_m = -(wi @ rig.normal)
    cos_i = np.einsum("nmk,nk->nm", wi, normal)
    cos_o = (normal * wo).sum(-1)[:, None]
    lit = (cos_m > 0) & (wi[..., 2] > COS_EPS) & (cos_i > COS_EPS) & (cos_o > COS_EPS) & (wo[:, None, 2] > COS_EPS)
    emit = np.where(lit, rig.emission(cos_m) * np.maximum(cos_m, 0) / r2 * area, 0.0)
    return wi, cos_i, cos_o, emit, lit


def _grid_transport(rig, p, normal, wo, u, v):
    """:func:`_transport` on per-texel tensor grids of monitor points (u (n, Nu), v (n, Nv), metres).

    Every dot product with ``d = X - p = (C - p) + u U + v V`` is affine in
    (u, v) (U, V orthonormal, both normal to N), so no (n, m, 3) arrays are
    formed. Returns ``cos_i, cos_o, wi.wo, emit, lit`` flattened to (n, Nu Nv)
    (u major), emit without the area.
    """
    c0 = np.asarray(rig.monitor_centre) - p                                       # (n, 3)
    mu, mv = np.asarray(rig.monitor_u), np.asarray(rig.monitor_v)
    uu, vv = u[:, :, None], v[:, None, :]

    def dot(a):                                                                   # d . a for a (n, 3) or (3,)
        a = np.broadcast_to(a, c0.shape)
        return ((c0 * a).sum(-1)[:, None, None] + uu * (a @ mu)[:, None, None] + vv * (a @ mv)[:, None, None])

    r2 = ((c0 * c0).sum(-1)[:, None, None] + uu * uu + vv * vv + 2 * uu * (c0 @ mu)[:, None, None]
          + 2 * vv * (c0 @ mv)[:, None, None])
    inv_r = 1 / np.sqrt(r2)
    cos_m = -(c0 @ rig.normal)[:, None, None] * inv_r
    cos_i = dot(normal) * inv_r
    wiwo = dot(wo) * inv_r
    cos_o = (normal * wo).sum(-1)[:, None]
    lit = ((cos_m > 0) & (dot(np.array([0.0, 0.0, 1.0])) * inv_r > COS_EPS) & (cos_i > COS_EPS)
           & (cos_o[:, :, None] > COS_EPS) & (wo[:, 2, None, None] > COS_EPS))
    emit = np.where(lit, rig.emission(cos_m) * np.maximum(cos_m, 0) / r2, 0.0)
    n = len(p)
    return cos_i.reshape(n, -1), cos_o, wiwo.reshape(n, -1), emit.reshape(n, -1), lit.reshape(n, -1)


def _ggx_terms(wiwo, cos_i, cos_o, alpha):
    """Isotropic GGX: (1 - w5) K and w5 K times cos_i, per (texel, point) (the renderer's formulas).

    ``wiwo`` is wi . wo, ``cos_i`` and ``cos_o`` the cosines with the normal (n, m); ``alpha`` (n,).
    """
    hlen = np.sqrt(np.maximum(2 + 2 * wiwo, 1e-300))
    cos_h = (cos_i + cos_o) / hlen
    dot_ih = np.clip((1 + wiwo) / hlen, 0.0, 1.0)
    a2 = (alpha * alpha)[:, None]
    q = cos_h * cos_h * (a2 - 1) + 1
    d = a2 / (np.pi * q * q)
    ci, co = np.maximum(cos_i, COS_EPS), np.maximum(cos_o, COS_EPS)
    lam_i = 0.5 * (np.sqrt(1 + a2 * (1 - ci * ci) / (ci * ci)) - 1)
    lam_o = 0.5 * (np.sqrt(1 + a2 * (1 - co * co) / (co * co)) - 1)
    k = d / (1 + lam_i + lam_o) / (4 * ci * co)
    w5 = (1 - dot_ih) ** 5
    spec = k * ci
    return spec * (1 - w5), spec * w5


def _brdf_terms(material, sub, wi, wo, cos_i, alpha):
    """Generic path: full f_r cos_i per channel (n, m, 3) from :func:`server.material.brdf`."""
    m = cos_i.shape[1]
    maps = {}
    for name, v in sub.items():
        tiled_map = np.repeat(v[:, None, :], m, axis=1)
        maps[name] = tiled_map[..., 0] if v.shape[1] == 1 else tiled_map
    tiled = material.replace(**maps, metadata=dict(material.metadata))
    f = brdf(tiled, wi, np.broadcast_to(wo[:, None, :], wi.shape), dtype=np.float64)
    return f * np.maximum(cos_i, 0)[..., None]
