"""Channel stack <-> SVBRDF tile (the thesis, 6.3.4, constraints by transformation).

The channel stack ``u`` (C, S, S), in order:

==========  ========  =============================================================
channels    group     map
==========  ========  =============================================================
3           diffuse   ``diffuse = exp(u)`` (log albedo: always positive)
3 or 1      specular  ``specular = exp(u)`` (RGB, or one grey channel repeated)
1           roughness ``roughness = R_MIN + (1 - R_MIN) sigmoid(u)``
1           height    h in texels; ``normal ~ (-dh/dx, -dh/dy, 1)`` (integrable)
==========  ========  =============================================================

Tangent-space x runs along columns and y up the rows (OpenGL,
docs/conventions.md), so ``dh/dy = -dh/drow``. The slopes are spectral derivatives of
the periodic height (multiplication by ``i omega`` in the DFT, zero at the
Nyquist frequency), so the normal map tiles seamlessly and has no curl. The
renderer normalises the raw normal itself and returns gradients for the raw
vector, which are chained back here.

The *prior channels* are the diffuse and specular log albedos, the roughness
variable and the two slopes (``dh/dcol``, ``dh/drow``).
"""

from __future__ import annotations

import numpy as np

from server.material import SVBRDF
from server.material.microfacet import MIN_ROUGHNESS as R_MIN
from server.material.microfacet import roughness_from_logit, roughness_logit

GROUPS = ("diffuse", "specular", "roughness", "height")


class Layout:
    """Channel layout for ``specular_channels`` (3: RGB, 1: grey) and the spectral derivatives of size S."""

    def __init__(self, size, specular_channels=3):
        if specular_channels not in (1, 3):
            raise ValueError(f"specular_channels must be 1 or 3 (got {specular_channels!r})")
        self.size = size
        self.specular_channels = specular_channels
        self.groups = ["diffuse"] * 3 + ["specular"] * specular_channels + ["roughness", "height"]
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
        maps = SVBRDF(diffuse=diffuse, specular=specular, roughness=roughness, normal=normal, model=model)
        prior = np.concatenate([u[: 4 + k], s_col[None], s_row[None]])
        return maps, prior

    def backward(self, u, maps, grads, prior_grad):
        """d loss / d u from the map gradients (renderer VJP, map-shaped) and d loss / d prior channels."""
        k = self.specular_channels
        g = np.zeros_like(u)
        g[0:3] = (grads["diffuse"] * maps.diffuse).transpose(2, 0, 1)
        g_spec = (grads["specular"] * maps.specular).transpose(2, 0, 1)
        g[3:3 + k] = g_spec if k == 3 else g_spec.sum(axis=0, keepdims=True)
        q = (maps.roughness - R_MIN) / (1.0 - R_MIN)
        g[3 + k] = grads["roughness"] * (1.0 - R_MIN) * q * (1.0 - q)
        g_col = -grads["normal"][..., 0]
        g_row = grads["normal"][..., 1]
        g[: 4 + k] += prior_grad[: 4 + k]
        g[4 + k] = self.slopes_adjoint(g_col + prior_grad[4 + k], g_row + prior_grad[5 + k])
        return g

    def channels_of(self, svbrdf, height=None):
        """The channel stack of a (constant or full-size) SVBRDF with a given height (default flat)."""
        k = self.specular_channels
        shape = (self.size, self.size)
        diffuse = np.broadcast_to(np.asarray(svbrdf.diffuse, np.float64), shape + (3,))
        specular = np.broadcast_to(np.asarray(svbrdf.specular, np.float64), shape + (3,))
        u = np.zeros((self.channels,) + shape)
        u[0:3] = np.log(np.maximum(diffuse, 1e-6)).transpose(2, 0, 1)
        spec = np.log(np.maximum(specular, 1e-6)).transpose(2, 0, 1)
        u[3:3 + k] = spec if k == 3 else spec.mean(axis=0, keepdims=True)
        u[3 + k] = roughness_logit(np.broadcast_to(svbrdf.roughness, shape))
        if height is not None:
            u[4 + k] = height
        return u
