"""The per-texel problem of the multi-flash fit: its parameters, residuals and Jacobians.

Parameters
----------
A texel's unknowns are the shared parameters of
:mod:`server.material.parameters` (log diffuse, log F0, roughness logit,
slopes, anisotropy vector) seen through a linear :class:`Layout`,
``theta = E x + offset``, so that every prior of the fit is a pointwise one
on a single unknown (a diagonal prior, which keeps the block-Jacobi step of
:func:`server.lm.levenberg_marquardt` exact):

======================  ====================================================
unknown                 meaning
======================  ====================================================
``d0``                  mean log diffuse, ``a = d0 + B (d1, d2)``
``d1, d2``              log-chromaticity of the diffuse in the basis
                        :data:`CHROMA_BASIS` (orthonormal, orthogonal to grey)
``s0``                  log F0: with a free specular colour its mean over the
                        channels, ``b = s0 + B (s1, s2)``; with a tied colour
                        c (largest channel 1), ``b = s0 + log c``, so s0 is the
                        log of the largest channel
``s1, s2``              specular log-chromaticity (free colour only)
``z, p, q``             roughness logit and slopes, as in ``parameters``
``w0, w1``              anisotropy vector (anisotropic fits only)
======================  ====================================================

Residuals
---------
Photo i sees texel t with the value ``o`` (RGB) and weight ``w`` (``seen``);
the model is ``eps_i v_it L(theta_t; p_t, eye_i, light_i)`` with the exact
near point light of intensity 1, the photo's exposure ``eps_i`` and the
lens's vignetting ``v_it = 1 - k rho_it**2`` (``rho_it`` the distance of
the texel's pixel from photo i's centre in half-diagonals, ``k`` shared by
the photos; 1 without radii) (:func:`server.material.render`). With the noise model of
:class:`server.material.uncertainty.Noise` the residual of each channel is

.. math:: e = \\sqrt{w}\\, \\frac{\\epsilon_i v L - o}{\\sigma_0 + \\kappa o},

so ``w`` weights the squared residual. A clipped observation is a lower
bound: its residual is ``min(e, 0)`` (zero, with a zero Jacobian row, where
the rendering is at least the clipped value). Observations with ``w = 0``
are skipped. The Jacobian in the unknowns is the renderer's
(:func:`server.material.render_jacobian`) through
:func:`server.material.parameters.chain` and ``E``.
"""

from __future__ import annotations

import numpy as np

from server.material import PointLight, parameters, render, render_jacobian

__all__ = ["CHROMA_BASIS", "Layout", "TexelProblem"]

CHROMA_BASIS = np.array([[1.0 / np.sqrt(2.0), 1.0 / np.sqrt(6.0)],
                         [-1.0 / np.sqrt(2.0), 1.0 / np.sqrt(6.0)],
                         [0.0, -2.0 / np.sqrt(6.0)]])
"""(3, 2) orthonormal basis of log-chromaticity: the log-RGB directions orthogonal to grey (1, 1, 1)."""


class Layout:
    """The unknowns of a texel and their map to the shared parameters (module table).

    Parameters
    ----------
    free_colour : bool
        The specular colour is per-texel unknown (``s1, s2``); otherwise it
        is tied to a given colour per texel (the cluster's).
    anisotropic : bool
        With the anisotropy vector.

    Attributes
    ----------
    names : tuple of str
    index : dict
        Name -> position.
    matrix : (P_full, P) ndarray
        ``E``.
    """

    def __init__(self, *, free_colour, anisotropic):
        self.free_colour, self.anisotropic = bool(free_colour), bool(anisotropic)
        names = ["d0", "d1", "d2", "s0"] + (["s1", "s2"] if free_colour else []) + ["z", "p", "q"]
        names += ["w0", "w1"] if anisotropic else []
        self.names = tuple(names)
        self.index = {name: k for k, name in enumerate(names)}
        full = parameters.n_params(anisotropic)
        e = np.zeros((full, len(names)))
        e[0:3, 0] = 1.0
        e[0:3, 1:3] = CHROMA_BASIS
        e[3:6, 3] = 1.0
        if free_colour:
            e[3:6, 4:6] = CHROMA_BASIS
        for name, k in (("z", 6), ("p", 7), ("q", 8), ("w0", 9), ("w1", 10)):
            if name in self.index:
                e[k, self.index[name]] = 1.0
        self.matrix = e
        self._inverse = np.linalg.pinv(e)

    @property
    def size(self):
        """Unknowns per texel P."""
        return len(self.names)

    def expand(self, x, log_colour=None):
        """Shared parameters (n, P_full) of unknowns ``x`` (n, P) and the tied log colours (n, 3)."""
        theta = np.einsum("np,kp->nk", x, self.matrix)        # einsum: no BLAS threads for a 9 x 7 product
        if log_colour is not None and not self.free_colour:
            theta[:, 3:6] += log_colour
        return theta

    def reduce(self, theta, log_colour=None):
        """Unknowns (n, P) nearest (least squares) to shared parameters ``theta`` (n, P_full)."""
        theta = np.array(theta, np.float64)
        if log_colour is not None and not self.free_colour:
            theta[:, 3:6] -= log_colour
        return np.einsum("nk,pk->np", theta, self._inverse)

    def log_diffuse(self):
        """(3, P) rows of ``E`` giving log diffuse."""
        return self.matrix[0:3]


class TexelProblem:
    """The observations of n texels as residual blocks for :func:`server.lm.levenberg_marquardt`.

    Parameters
    ----------
    layout : Layout
    images : (N, n, 3) ndarray
        Observed linear RGB (the photo's own exposure).
    seen : (N, n) ndarray
        Observation weights in [0, 1].
    clipped : (N, n) ndarray of bool
        Lower bounds.
    points : (n, 3) ndarray
        World positions of the texels.
    eyes, lights : (N, 3) ndarray
        Camera and flash positions (``lights`` may be replaced later).
    exposures : (N,) ndarray
        ``eps_i`` (may be replaced later).
    noise : server.material.uncertainty.Noise
    log_colour : (n, 3) ndarray, optional
        Tied log specular colour (largest channel 0) of every texel.
    radii : (N, n) ndarray, optional
        ``rho``: each observation's distance from its photo's centre (half-diagonals); None: no vignetting.
    vignetting : float
        ``k`` (may be replaced later with :meth:`set_vignetting`).

    Attributes
    ----------
    linearisation : tuple or None
        ``(e, J)`` of the last :meth:`residuals` evaluated with the Jacobian.
    """

    def __init__(self, layout, images, seen, clipped, points, eyes, lights, exposures, noise, log_colour=None, *,
                 radii=None, vignetting=0.0):
        self.layout = layout
        seen = np.asarray(seen, np.float64)
        self.images = np.where(seen[..., None] > 0, np.nan_to_num(np.asarray(images, np.float64)), 0.0)
        self.clipped = np.asarray(clipped, bool)
        self.points = np.asarray(points, np.float64)
        self.eyes = np.asarray(eyes, np.float64)
        self.lights = np.asarray(lights, np.float64)
        self.exposures = np.asarray(exposures, np.float64)
        self.noise = noise
        self.log_colour = log_colour
        self.radii = None if radii is None else np.asarray(radii, np.float64)
        self.set_vignetting(vignetting)
        self.scale = np.sqrt(seen)[..., None] / (noise.sigma0 + noise.kappa * np.maximum(self.images, 0.0))
        count = len(self.points)
        self._decoded = (None, None)
        self.linearisation = None
        self.subsets = []
        for v in seen:
            idx = np.flatnonzero(v > 0)
            self.subsets.append(slice(None) if idx.size == count else idx)

    def set_vignetting(self, k):
        """Use vignetting ``k``: the lens factors ``v = 1 - k rho**2`` (N, n), or None without radii."""
        self.vignetting = float(k)
        self.lens = None if self.radii is None else 1.0 - self.vignetting * self.radii ** 2

    def gain(self, i, index):
        """``eps_i v_it`` (m, 1) of photo i's texels ``index`` (the scalar ``eps_i`` without vignetting)."""
        if self.lens is None:
            return float(self.exposures[i])
        return (self.exposures[i] * self.lens[i][index])[:, None]

    @property
    def loss(self):
        """``(loss, scale)`` for :mod:`server.lm`."""
        return ("linear", 1.0) if self.noise.cauchy is None else ("cauchy", float(self.noise.cauchy))

    def theta(self, x):
        """Shared parameters (n, P_full) of unknowns (n, P)."""
        return self.layout.expand(x, self.log_colour)

    def project(self, x):
        """Unknowns (n, P) with their shared parameters clipped into range (:func:`parameters.project`)."""
        theta = parameters.project(self.theta(np.asarray(x, np.float64)))
        return self.layout.reduce(theta, self.log_colour)

    def radiance(self, i, theta, light=None, *, jacobian=False):
        """Photo i's radiance (m, 3) of its seen texels at ``theta`` (n, P_full), and the Jacobian (m, 3, P).

        ``light`` replaces the photo's flash position (3,).
        """
        sub = theta[self.subsets[i]]
        if not isinstance(self.subsets[i], slice):
            maps = parameters.decode(sub[:, None, :])
        elif self._decoded[0] is theta:                 # photos seeing every texel share one decoding
            maps = self._decoded[1]
        else:
            maps = parameters.decode(sub[:, None, :])
            self._decoded = (theta, maps)
        light = PointLight(self.lights[i] if light is None else light)
        points = self.points[self.subsets[i]][:, None, :]
        if not jacobian:
            return render(maps, points, self.eyes[i], light, dtype=np.float64)[:, 0], None
        rad, jac = render_jacobian(maps, points, self.eyes[i], light, dtype=np.float64)
        full = parameters.chain(sub[:, None, :], jac)[:, 0]
        return rad[:, 0], full @ self.layout.matrix

    def photo(self, i, theta, *, jacobian):
        """Photo i's residual piece at ``theta``: ``(index, e, J, active)``.

        ``e`` (m, 3) as in the module docstring, ``J`` (m, 3, P) or None, and
        ``active`` (m, 3) the scaled model value ``eps_i v L`` where the
        residual is live (zero on a satisfied bound): ``de/d log eps_i``.
        """
        index = self.subsets[i]
        rad, jac = self.radiance(i, theta, jacobian=jacobian)
        gain = self.gain(i, index)
        diff = gain * rad - self.images[i][index]
        bound = self.clipped[i][index][:, None] & (diff > 0)
        live = np.where(bound, 0.0, self.scale[i][index])
        e = diff * live
        active = live * gain * rad
        if jac is not None:
            jac = jac * (live * gain)[..., None]
        return index, e, jac, active

    def residuals(self, x, jacobian):
        """``residuals(x, jacobian)`` of :func:`server.lm.normal_equations`: one piece, 3 N residuals per texel.

        Photo i's residuals are columns ``3 i`` to ``3 i + 2`` (zero where it does not see the texel).
        The last evaluation with the Jacobian stays in :attr:`linearisation`.
        """
        theta = self.theta(x)
        n, count = len(x), len(self.eyes)
        e = np.zeros((n, 3 * count))
        jac = np.zeros((n, 3 * count, x.shape[1])) if jacobian else None
        for i in range(count):
            index, e_i, jac_i, _ = self.photo(i, theta, jacobian=jacobian)
            e[index, 3 * i:3 * i + 3] = e_i
            if jacobian:
                jac[index, 3 * i:3 * i + 3] = jac_i
        if jacobian:
            self.linearisation = (e, jac)
        yield slice(None), e, jac

    def linearised(self, x, jacobian):
        """:meth:`residuals` replayed from :attr:`linearisation` (whatever ``x``): the last Jacobian again."""
        e, jac = self.linearisation
        yield slice(None), e, jac if jacobian else None

    def offset_derivative(self, i, theta, rotation, step):
        """``d e / d o`` (m, 3, 2) of photo i for the flash offset ``o`` in camera axes x, y (central differences).

        The flash sits at ``eye + R^T o``; ``step`` is in world units.
        """
        index = self.subsets[i]
        rad, _ = self.radiance(i, theta)
        gain = self.gain(i, index)
        diff = gain * rad - self.images[i][index]
        live = np.where(self.clipped[i][index][:, None] & (diff > 0), 0.0, self.scale[i][index])
        out = np.empty(rad.shape + (2,))
        for k in range(2):
            shift = step * np.asarray(rotation)[k]            # row k of R = camera axis k in world coordinates
            up, _ = self.radiance(i, theta, self.lights[i] + shift)
            down, _ = self.radiance(i, theta, self.lights[i] - shift)
            out[..., k] = live * gain * (up - down) / (2.0 * step)
        return out
