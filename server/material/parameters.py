"""The unconstrained per-texel parameters of a fit, their maps, and the renderer's Jacobian in them.

Every photometric fit of the project (two-shot, multi-flash) optimises these
parameters, never the maps: transforms instead of constraints (the thesis,
3.2.5), so a solver can step anywhere and a projection keeps the few bounds.

Parameters
----------
Per texel, ``P`` parameters, in this order (a map of them is (h, w, P)):

=====  ========================  ==========================================
k      parameter                 map
=====  ========================  ==========================================
0-2    ``a`` log diffuse         ``diffuse = exp(a)``
3-5    ``b`` log specular        ``specular = exp(b)``, b <= 0
6      ``z`` roughness logit     ``roughness = roughness_from_logit(z)``
7-8    ``(p, q)`` slopes         raw normal ``(p, q, 1)`` (normalised by the renderer)
9-10   ``w`` anisotropy vector   elongation ``e = |w| = alpha_t / alpha_b - 1``,
                                 rotation ``phi = atan2(w_1, w_0) / 2``; strength
                                 ``s = sqrt(alpha e / (1 - alpha)) <= S_MAX``
=====  ========================  ==========================================

The last two only for an anisotropic fit (P = 11, else 9). The slopes follow
the normal convention of :mod:`server.material.svbrdf` (OpenGL, y up the
image): for a height h(col, row) in texel units, ``p = -dh/dcol`` and
``q = dh/drow``. ``e`` is the lobe's relative elongation (glTF:
``alpha_t = alpha + (1 - alpha) s**2``, ``alpha_b = alpha = roughness**2``),
so a prior on it means the same for a glossy and a rough material (a
strength of 0.13 doubles a glossy lobe's length but hardly changes a rough
one); the lobe is linear in ``w`` near 0, so a fit can leave the isotropic
point in any direction, and smoothness of ``w`` has no angle wrap-around.

Chain rule
----------
:func:`chain` turns the renderer's per-texel Jacobian
(:func:`server.material.render_jacobian`, per map) into one per parameter:
``dL/da = J_diffuse exp(a)``, ``dL/db = J_specular exp(b)``,
``dL/dz = J_r dr/dz``; the maps hold ``n = m / |m|`` for ``m = (p, q, 1)``
and the renderer's derivative at a unit input already projects out the
radial part, so ``dL/d(p, q) = J_n[:2] / |m|``. With ``e`` held, roughness
stretches both axes:
``dL/dr = J_r + J_s r (e + s**2) / ((1 - alpha) s)`` and
``dL/de = J_s alpha / (2 (1 - alpha) s)`` in the renderer's derivatives
``J_r``, ``J_s`` (at fixed strength), both finite as ``s -> 0`` since ``J_s``
is proportional to ``s``; ``de/dw = w / e`` and
``dphi/dw = (-w_1, w_0) / (2 e**2)``.

Examples
--------
>>> import numpy as np
>>> theta = encode(np.full((1, 1, 3), 0.5), np.full((1, 1, 3), 0.04), np.full((1, 1), 0.3), anisotropic=False)
>>> maps = decode(theta)
>>> [round(float(v), 6) for v in (maps.diffuse[0, 0, 0], maps.specular[0, 0, 0], maps.roughness[0, 0])]
[0.5, 0.04, 0.3]
"""

from __future__ import annotations

import cv2
import numpy as np

from .microfacet import roughness_from_logit, roughness_logit, roughness_logit_slope
from .svbrdf import SVBRDF

__all__ = ["S_MAX", "W_FLOOR", "LOG_DIFFUSE_RANGE", "LOG_SPECULAR_RANGE", "Z_RANGE", "SLOPE_MAX", "NAMES_ISOTROPIC",
           "NAMES_ANISOTROPIC", "GROUPS", "n_params", "encode", "encode_svbrdf", "project", "flatten_slopes",
           "resized", "decode", "chain"]

S_MAX = 0.97
"""Largest anisotropy strength a fit can reach."""
W_FLOOR = 1e-6
"""Smallest elongation ``|w|`` (the isotropic point, where the rotation is undefined)."""
LOG_DIFFUSE_RANGE = (np.log(1e-4), np.log(4.0))
"""Range of ``a`` (log diffuse albedo; relative albedos may exceed 1)."""
LOG_SPECULAR_RANGE = (np.log(1e-4), 0.0)
"""Range of ``b`` (log F0; F0 <= 1)."""
Z_RANGE = (-8.0, 8.0)
"""Range of the roughness logit ``z``."""
SLOPE_MAX = 3.0
"""Largest normal slope (about 72 degrees from the geometric normal)."""

NAMES_ISOTROPIC = ("a_r", "a_g", "a_b", "b_r", "b_g", "b_b", "z", "p", "q")
"""Names of the isotropic parameters, in order."""
NAMES_ANISOTROPIC = NAMES_ISOTROPIC + ("w_0", "w_1")
"""Names of the anisotropic parameters, in order."""
GROUPS = {"diffuse": slice(0, 3), "specular": slice(3, 6), "roughness": slice(6, 7), "slope": slice(7, 9),
          "anisotropy": slice(9, 11)}
"""Parameter indices of each quantity."""


def n_params(anisotropic):
    """Parameters per texel P: 11 for an anisotropic fit, else 9."""
    return 11 if anisotropic else 9


def encode(diffuse, specular, roughness, normal=None, anisotropy=None, rotation=None, *, anisotropic=True):
    """Parameters (h, w, P) of maps (the module table), clipped into their ranges.

    Parameters
    ----------
    diffuse, specular : (h, w, 3) array_like
        Albedo and F0 (linear).
    roughness : (h, w) array_like
        Perceptual roughness.
    normal : (h, w, 3) array_like, optional
        Normals (any length, z > 0); default flat.
    anisotropy, rotation : (h, w) array_like, optional
        Strength and rotation (radians); default isotropic. Used only when ``anisotropic``.
    anisotropic : bool
        P = 11 (with the anisotropy vector) or 9.

    Returns
    -------
    (h, w, P) ndarray of float64
    """
    h, w = np.shape(roughness)
    theta = np.zeros((h, w, n_params(anisotropic)))
    theta[..., 0:3] = np.log(np.clip(diffuse, np.exp(LOG_DIFFUSE_RANGE[0]), np.exp(LOG_DIFFUSE_RANGE[1])))
    theta[..., 3:6] = np.log(np.clip(specular, np.exp(LOG_SPECULAR_RANGE[0]), 1.0))
    theta[..., 6] = roughness_logit(roughness, eps=1e-3)
    if normal is not None:
        n = np.asarray(normal, np.float64)
        nz = np.maximum(n[..., 2], 1.0 / SLOPE_MAX)
        theta[..., 7] = np.clip(n[..., 0] / nz, -SLOPE_MAX, SLOPE_MAX)
        theta[..., 8] = np.clip(n[..., 1] / nz, -SLOPE_MAX, SLOPE_MAX)
    if anisotropic:
        s = np.zeros((h, w)) if anisotropy is None else np.minimum(np.asarray(anisotropy, np.float64), S_MAX)
        phi = np.zeros((h, w)) if rotation is None else np.asarray(rotation, np.float64)
        alpha = roughness_from_logit(theta[..., 6]) ** 2
        mag = np.maximum(s * s * (1.0 - alpha) / alpha, W_FLOOR)
        theta[..., 9] = mag * np.cos(2 * phi)
        theta[..., 10] = mag * np.sin(2 * phi)
    return theta


def encode_svbrdf(svbrdf, *, anisotropic=True):
    """:func:`encode` of an :class:`~server.material.SVBRDF`'s maps."""
    return encode(svbrdf.diffuse, svbrdf.specular, svbrdf.roughness, svbrdf.normal,
                  svbrdf.anisotropy, svbrdf.anisotropy_rotation, anisotropic=anisotropic)


def project(theta):
    """Clip parameters (..., P) into their valid ranges (in place) and return them.

    The anisotropy vector is shortened where its strength would exceed :data:`S_MAX`.
    """
    theta[..., 0:3] = np.clip(theta[..., 0:3], *LOG_DIFFUSE_RANGE)
    theta[..., 3:6] = np.clip(theta[..., 3:6], *LOG_SPECULAR_RANGE)
    theta[..., 6] = np.clip(theta[..., 6], *Z_RANGE)
    theta[..., 7:9] = np.clip(theta[..., 7:9], -SLOPE_MAX, SLOPE_MAX)
    if theta.shape[-1] == 11:
        alpha = roughness_from_logit(theta[..., 6]) ** 2
        w = theta[..., 9:11]
        mag = np.sqrt(np.sum(w * w, axis=-1))
        largest = S_MAX ** 2 * (1.0 - alpha) / alpha
        w *= np.minimum(1.0, largest / np.maximum(mag, 1e-300))[..., None]
    return theta


def flatten_slopes(theta):
    """Subtract the map's mean normal slope (in place) and return ``theta`` (h, w, P).

    The sample is flat, so over a map holding several repetitions of the
    texture the slopes average to zero; a tilt of the whole map is a fit
    explaining a lighting mismatch (the flash not quite where assumed, a
    focal length guess) with geometry.
    """
    theta[..., 7:9] -= theta[..., 7:9].mean(axis=(0, 1))
    return theta


def resized(theta, shape):
    """Parameters (h, w, P) resampled (bilinear) to ``shape`` (rows, cols) and projected."""
    out = cv2.resize(np.asarray(theta, np.float64), (int(shape[1]), int(shape[0])), interpolation=cv2.INTER_LINEAR)
    return project(out.reshape(int(shape[0]), int(shape[1]), theta.shape[-1]))


def decode(theta, *, model="ggx", metadata=None):
    """The SVBRDF (h, w) of parameters (h, w, P) (the module table).

    Parameters
    ----------
    theta : (h, w, P) ndarray
    model : str
        BRDF model of the maps.
    metadata : dict, optional
        SVBRDF metadata (``model_a_exponent``).

    Returns
    -------
    SVBRDF
        Unit normals; anisotropy maps only for P = 11.
    """
    diffuse = np.exp(theta[..., 0:3])
    specular = np.exp(theta[..., 3:6])
    roughness = roughness_from_logit(theta[..., 6])
    normal = np.concatenate([theta[..., 7:9], np.ones(theta.shape[:2] + (1,))], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    aniso = rotation = None
    if theta.shape[-1] == 11:
        w = theta[..., 9:11]
        alpha = roughness ** 2
        mag = np.maximum(np.hypot(w[..., 0], w[..., 1]), W_FLOOR)
        aniso = np.minimum(np.sqrt(alpha * mag / (1.0 - alpha)), 1.0)
        rotation = 0.5 * np.arctan2(w[..., 1], w[..., 0])
    return SVBRDF(diffuse=diffuse, specular=specular, roughness=roughness, normal=normal, anisotropy=aniso,
                  anisotropy_rotation=rotation, model=model, metadata=dict(metadata or {}))


def chain(theta, jac):
    """The renderer's per-texel Jacobian in parameter space (the module's chain rule).

    Parameters
    ----------
    theta : (h, w, P) ndarray
        The parameters the maps were decoded from.
    jac : dict
        :func:`server.material.render_jacobian`'s Jacobian of ``decode(theta)``:
        map name -> (h, w, 3, C).

    Returns
    -------
    (h, w, 3, P) ndarray of float64
        ``d radiance[..., k] / d theta[..., j]``.
    """
    h, w, n = theta.shape
    out = np.empty((h, w, 3, n), np.float64)
    out[..., 0:3] = jac["diffuse"] * np.exp(theta[..., None, 0:3])
    out[..., 3:6] = jac["specular"] * np.exp(theta[..., None, 3:6])
    dr_dz = roughness_logit_slope(theta[..., 6])[..., None]
    jr = jac["roughness"][..., 0]
    norm = np.sqrt(1.0 + theta[..., 7] ** 2 + theta[..., 8] ** 2)
    out[..., 7:9] = jac["normal"][..., 0:2] / norm[..., None, None]
    if n == 11:
        u, v = theta[..., 9], theta[..., 10]
        e = np.maximum(np.hypot(u, v), W_FLOOR)
        r = roughness_from_logit(theta[..., 6])
        alpha = r * r
        s = np.maximum(np.sqrt(alpha * e / (1.0 - alpha)), 1e-12)
        js, jp = jac["anisotropy"][..., 0], jac["anisotropy_rotation"][..., 0]
        jr = jr + js * (r * (e + s * s) / ((1.0 - alpha) * s))[..., None]
        dl_de = js * (alpha / (2.0 * (1.0 - alpha) * s))[..., None]
        out[..., 9] = dl_de * (u / e)[..., None] + jp * (-v / (2 * e * e))[..., None]
        out[..., 10] = dl_de * (v / e)[..., None] + jp * (u / (2 * e * e))[..., None]
    out[..., 6] = jr * dr_dz
    return out
