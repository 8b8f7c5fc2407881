"""Channel stack <-> SVBRDF tile (the thesis, 6.3.4, constraints by transformation).

The channel stack ``u`` (C, S, S), in order:

==========  ==========  =============================================================
channels    group       map
==========  ==========  =============================================================
3           diffuse     ``diffuse = exp(u)`` (log albedo: always positive)
3 or 1      specular    ``specular = exp(u)`` (RGB, or one grey channel repeated)
1           roughness   ``roughness = R_MIN + (1 - R_MIN) sigmoid(u)``
1           height      h in texels; ``normal ~ (-dh/dx, -dh/dy, 1)`` (integrable)
2 or 0      anisotropy  the anisotropy vector ``w = (w0, w1)`` (anisotropic layouts only, below)
==========  ==========  =============================================================

Tangent-space x runs along columns and y up the rows (OpenGL,
docs/conventions.md), so ``dh/dy = -dh/drow``. The slopes are spectral derivatives of
the periodic height (multiplication by ``i omega`` in the DFT, zero at the
Nyquist frequency), so the normal map tiles seamlessly and has no curl. The
renderer normalises the raw normal itself and returns gradients for the raw
vector, which are chained back here.

The anisotropy vector is in doubled-angle form, ``w = e (cos 2 phi, sin 2 phi)``:
the tangent's rotation ``phi = atan2(w1, w0) / 2`` in [0, pi) (counter-clockwise
from +x toward +y, docs/conventions.md) and the lobe's elongation ``e = |w|``,
so that a tangent and its opposite are one value and smoothness of ``w`` has
no wrap-around. The strength (glTF KHR_materials_anisotropy, ``alpha_t =
alpha + (1 - alpha) s**2``, ``alpha = r**2``) is

.. math:: s^2 = \\tanh q, \\qquad q = \\frac{\\alpha e}{1 - \\alpha},

so that ``alpha_t / alpha_b = 1 + e`` for small ``q`` (an elongation means the same
for a glossy and a rough lobe, and the lobe widens linearly in ``w`` away from the
isotropic point), and ``s`` stays in [0, 1] whatever ``w`` (1 only where ``tanh``
rounds to 1) (:func:`anisotropy_of`, inverse :func:`anisotropy_vector`).

The *prior channels* are the diffuse and specular log albedos, the roughness
variable, the two slopes (``dh/dcol``, ``dh/drow``) and the two components of
the anisotropy vector.
"""

from __future__ import annotations

import numpy as np

from server.material import SVBRDF
from server.material.microfacet import MIN_ROUGHNESS as R_MIN
from server.material.microfacet import roughness_from_logit, roughness_logit

GROUPS = ("diffuse", "specular", "roughness", "height", "anisotropy")

STRENGTH_MAX2 = 1.0 - 1e-6
"""Largest s**2 :func:`anisotropy_vector` inverts (``tanh`` reaches 1 only at infinity)."""
ALPHA_MAX = 1.0 - 1e-6
"""alpha = r**2 is held below this in the strength's ``q`` (r reaches 1 in float64 for large logits)."""


def _alpha(roughness):
    return np.minimum(np.asarray(roughness, np.float64) ** 2, ALPHA_MAX)


def anisotropy_of(w, roughness):
    """Strength s in [0, 1] and rotation phi in [0, pi) (radians) of anisotropy vectors (module docstring).

    Parameters
    ----------
    w : (2, ...) ndarray
        The doubled-angle vectors ``e (cos 2 phi, sin 2 phi)``.
    roughness : ndarray
        Perceptual roughness r of the same texels (``alpha = r**2``).

    Returns
    -------
    strength, rotation : ndarray
    """
    alpha = _alpha(roughness)
    e = np.hypot(w[0], w[1])
    strength = np.sqrt(np.tanh(alpha * e / (1.0 - alpha)))
    rotation = np.mod(0.5 * np.arctan2(w[1], w[0]), np.pi)
    return strength, rotation


def anisotropy_vector(strength, rotation, roughness):
    """Anisotropy vectors (2, ...) of strengths, rotations (radians) and roughnesses; :func:`anisotropy_of` inverted."""
    alpha = _alpha(roughness)
    s2 = np.minimum(np.asarray(strength, np.float64) ** 2, STRENGTH_MAX2)
    e = np.arctanh(s2) * (1.0 - alpha) / alpha
    return np.stack([e * np.cos(2.0 * np.asarray(rotation)), e * np.sin(2.0 * np.asarray(rotation))])


class Layout:
    """Channel layout for ``specular_channels`` (3: RGB, 1: grey), with or without the anisotropy vector.

    Also the spectral derivatives of size S.
    """

    def __init__(self, size, specular_channels=3, anisotropic=False):
        if specular_channels not in (1, 3):
            raise ValueError(f"specular_channels must be 1 or 3 (got {specular_channels!r})")
        self.size = size
        self.specular_channels = specular_channels
        self.anisotropic = bool(anisotropic)
        self.groups = (["diffuse"] * 3 + ["specular"] * specular_channels + ["roughness", "height"]
                       + ["anisotropy"] * (2 * self.anisotropic))
        self.channels = len(self.groups)
        f = np.fft.fftfreq(size)
        if size % 2 == 0:
            f[size // 2] = 0.0          # no derivative at the Nyquist frequency: keeps it real and skew
        self.d_row = (2j * np.pi * f)[:, None]
        self.d_col = (2j * np.pi * np.fft.rfftfreq(size))[None, :]
        if size % 2 == 0:
            self.d_col = self.d_col.copy()
            self.d_col[0, -1] = 0.0

    def slopes(self, height):
        """(dh/dcol, dh/drow) of an (S, S) height."""
        spectrum = np.fft.rfft2(height)
        shape = (self.size, self.size)
        return (np.fft.irfft2(spectrum * self.d_col, s=shape), np.fft.irfft2(spectrum * self.d_row, s=shape))

    def slopes_adjoint(self, g_col, g_row):
        """d loss / d height from the gradients of the two slopes (the derivative is skew-adjoint)."""
        d_col, d_row = self.slopes(g_col)[0], self.slopes(g_row)[1]
        return -(d_col + d_row)

    def svbrdf(self, u, *, model):
        """The SVBRDF tile of a channel stack (raw, unnormalised normals) and the prior channels (C', S, S)."""
        k = self.specular_channels
        diffuse = np.exp(u[0:3]).transpose(1, 2, 0)
        specular = np.exp(u[3:3 + k]).transpose(1, 2, 0)
        if k == 1:
            specular = np.repeat(specular, 3, axis=2)
        roughness = roughness_from_logit(u[3 + k])
        s_col, s_row = self.slopes(u[4 + k])
        normal = np.stack([-s_col, s_row, np.ones_like(s_col)], axis=-1)
        strength, rotation = anisotropy_of(u[5 + k:7 + k], roughness) if self.anisotropic else (None, None)
        maps = SVBRDF(diffuse=diffuse, specular=specular, roughness=roughness, normal=normal, anisotropy=strength,
                      anisotropy_rotation=rotation, model=model)
        prior = np.concatenate([u[: 4 + k], s_col[None], s_row[None], u[5 + k:7 + k]])
        return maps, prior

    def backward(self, u, maps, grads, prior_grad):
        """d loss / d u from the map gradients (renderer VJP, map-shaped) and d loss / d prior channels."""
        k = self.specular_channels
        g = np.zeros_like(u)
        g[0:3] = (grads["diffuse"] * maps.diffuse).transpose(2, 0, 1)
        g_spec = (grads["specular"] * maps.specular).transpose(2, 0, 1)
        g[3:3 + k] = g_spec if k == 3 else g_spec.sum(axis=0, keepdims=True)
        roughness = roughness_from_logit(u[3 + k])
        g_rough = grads["roughness"].astype(np.float64)
        if self.anisotropic:
            g_rough = g_rough + self._anisotropy_backward(u[5 + k:7 + k], roughness, grads, g[5 + k:7 + k])
            g[5 + k:7 + k] += prior_grad[6 + k:8 + k]
        q = (roughness - R_MIN) / (1.0 - R_MIN)
        g[3 + k] = g_rough * (1.0 - R_MIN) * q * (1.0 - q)
        g_col = -grads["normal"][..., 0]
        g_row = grads["normal"][..., 1]
        g[: 4 + k] += prior_grad[: 4 + k]
        g[4 + k] = self.slopes_adjoint(g_col + prior_grad[4 + k], g_row + prior_grad[5 + k])
        return g

    @staticmethod
    def _anisotropy_backward(w, roughness, grads, g_w):
        """Writes d loss / d w into ``g_w`` (2, S, S) and returns the extra d loss / d roughness through ``q``.

        ``ds/dq = (1 - s**4) / (2 s)``; the renderer's ``d loss / ds`` is proportional to s, so the
        product is finite as s -> 0 (zero where w = 0 exactly, where the lobe has no derivative).
        """
        alpha = _alpha(roughness)
        e = np.hypot(w[0], w[1])
        q = alpha * e / (1.0 - alpha)
        s = np.sqrt(np.tanh(q))
        g_s, g_phi = grads["anisotropy"].astype(np.float64), grads["anisotropy_rotation"].astype(np.float64)
        g_q = np.divide(g_s * (1.0 - s ** 4), 2.0 * s, out=np.zeros_like(s), where=s > 0)
        g_e = g_q * alpha / (1.0 - alpha)
        e2 = np.where(e > 0, e * e, 1.0)
        g_w[0] = np.where(e > 0, g_e * w[0] / np.maximum(e, 1e-300) - 0.5 * g_phi * w[1] / e2, 0.0)
        g_w[1] = np.where(e > 0, g_e * w[1] / np.maximum(e, 1e-300) + 0.5 * g_phi * w[0] / e2, 0.0)
        return g_q * e * 2.0 * roughness / (1.0 - alpha) ** 2

    def channels_of(self, svbrdf, height=None):
        """The channel stack of a (constant or full-size) SVBRDF with a given height (default flat).

        An anisotropic layout takes the SVBRDF's anisotropy (isotropic where it has none); an
        isotropic layout ignores it.
        """
        k = self.specular_channels
        shape = (self.size, self.size)
        diffuse = np.broadcast_to(np.asarray(svbrdf.diffuse, np.float64), shape + (3,))
        specular = np.broadcast_to(np.asarray(svbrdf.specular, np.float64), shape + (3,))
        u = np.zeros((self.channels,) + shape)
        u[0:3] = np.log(np.maximum(diffuse, 1e-6)).transpose(2, 0, 1)
        spec = np.log(np.maximum(specular, 1e-6)).transpose(2, 0, 1)
        u[3:3 + k] = spec if k == 3 else spec.mean(axis=0, keepdims=True)
        roughness = np.broadcast_to(np.asarray(svbrdf.roughness, np.float64), shape)
        u[3 + k] = roughness_logit(roughness)
        if height is not None:
            u[4 + k] = height
        if self.anisotropic and svbrdf.is_anisotropic:
            strength = np.broadcast_to(np.asarray(svbrdf.anisotropy, np.float64), shape)
            rotation = np.broadcast_to(np.asarray(svbrdf.anisotropy_rotation, np.float64), shape)
            u[5 + k:7 + k] = anisotropy_vector(strength, rotation, roughness_from_logit(u[3 + k]))
        return u
