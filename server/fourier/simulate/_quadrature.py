"""The quadrature of the image formation integral over the monitor: a graded grid and Filon weights.

Per texel, the monitor is covered by a tensor grid of nodes ``u_a`` x ``v_b``
that runs from edge to edge and is *graded* around the mirror point
(u0, v0) of the texel's true normal (:class:`_GradedGrid`): the node density
at a distance d from it is ``1 / (beta sqrt(a^2 + d^2)) + 1 / cell_m``, so
the spacing is about ``h0 = beta a`` at the peak, about ``beta d`` in the
lobe's tails and at most ``cell_m`` far away, with ``beta = 2 / fine_cells``
and ``h0 = min(cell_m / fine_sub, 0.1 alpha D)`` (alpha the GGX width, D the
distance to the mirror point: the peak gets ~13 nodes across its width
whatever the roughness). A fixed node count per axis (the largest any texel
needs) keeps the work vectorised; a texel with less to resolve gets a
proportionally finer grid. The integrand (BRDF, cosines, emission, window)
is evaluated at the nodes, diffuse and specular alike, and interpolated
linearly along each axis; the pattern's plane wave is integrated *exactly*
against the interpolant (a Filon rule: each node's weight is the transform
of its hat function, :func:`_hat_weights`), so the error is that of the
interpolation, ~c h^2 on the smooth grid map at every frequency, rather
than growing with the frequency times the cell size as for a midpoint
rule; Richardson extrapolation against every other node cancels that term
(:func:`_richardson_weights`). ``cell_m`` must stay below half the shortest
pattern wavelength (6.6 mm at frequency 40 on a 53 cm monitor). The
per-texel sums are separable DFTs (float32 matrix products over v, then a
weighted sum over u; :mod:`server.fourier.simulate._noise_free`).

The default (6 mm, ``fine_cells`` 8, ``fine_sub`` 8) is within 0.5 % *per
coefficient* (each coefficient of at least 1 % of DC; smaller ones within
0.5 % of 1 % of DC) of a twice finer, 4x more finely graded grid for
roughness >= 0.1 (tests; docs/fourier.md, "Simulator convergence", has
the table and a comparison with a uniform midpoint rule).
"""

from __future__ import annotations

import numpy as np

from ._integrand import _unit


class _GradedGrid:
    """Per-texel node positions (monitor u and v, metres), graded around each texel's mirror point.

    The node density at a distance d from the mirror point is
    ``1 / (beta sqrt(a^2 + d^2)) + 1 / cell_m``: spacing ``~beta a`` at the
    peak, ``~beta d`` in the lobe's tails and at most ``cell_m`` far away. Its
    integral ``G(d) = asinh(d / a) / beta + d / cell_m`` is smooth, so the
    nodes are a smooth map of equally spaced ones (Richardson extrapolation
    relies on that).
    """

    def __init__(self, rig, p, normal, alpha, cell_m, beta, fine_sub):
        wo = _unit(np.asarray(rig.eye) - p)
        refl = 2 * (normal * wo).sum(-1, keepdims=True) * normal - wo
        nd = refl @ rig.normal
        tau = ((np.asarray(rig.monitor_centre) - p) @ rig.normal) / np.where(nd < -1e-9, nd, -1e-9)
        tau = np.maximum(tau, 0.0)
        hit = p + tau[:, None] * refl - np.asarray(rig.monitor_centre)
        width, height = rig.monitor_size_m
        self.half = (width / 2, height / 2)
        self.centre = (np.clip(hit @ np.asarray(rig.monitor_u), -width / 2, width / 2),
                       np.clip(hit @ np.asarray(rig.monitor_v), -height / 2, height / 2))
        distance = np.where(tau > 0, tau, np.linalg.norm(np.asarray(rig.monitor_centre) - p, axis=-1))
        self.a = np.clip(_PEAK * alpha * distance, 1e-6, cell_m / fine_sub) / beta
        self.cell, self.beta = cell_m, beta
        self.count = [2 * int(np.ceil(np.max(self._g(c + half, self.a) + self._g(half - c, self.a)) / 2)) + 1
                      for c, half in zip(self.centre, self.half)]

    def _g(self, d, a):
        """Node-count measure from the peak to a distance d >= 0."""
        return np.arcsinh(d / a) / self.beta + d / self.cell

    def _g_inv(self, g, a):
        d = g * self.cell                        # an upper bound; Newton on the concave G then climbs from below
        for _ in range(40):
            d = np.maximum(d - (self._g(d, a) - g) / (1 / (self.beta * np.sqrt(a * a + d * d)) + 1 / self.cell), 0)
        return d

    def nodes(self, sl):
        """((n, Nu), (n, Nv)) node coordinates of the texels ``sl``, each from edge to edge."""
        out = []
        a = self.a[sl, None]
        for centre, half, count in zip(self.centre, self.half, self.count):
            lo, hi = self._g(centre[sl, None] + half, a), self._g(half - centre[sl, None], a)
            t = -lo + (lo + hi) * np.linspace(0.0, 1.0, count)[None]
            d = np.sign(t) * self._g_inv(np.abs(t), a)
            out.append(np.clip(centre[sl, None] + d, -half, half))
        return tuple(out)


_PEAK = 0.1
"""Node spacing at a texel's mirror point as a fraction of alpha x distance (the GGX peak's width on the monitor
is ~1.3 alpha x distance)."""


def _richardson_weights(nodes, k):
    """Filon weights (n, N, J) of an odd node row (n, N), Richardson-extrapolated from every other node.

    The linear-interpolation error of a smooth integrand on a smoothly graded
    grid is ~c h^2, so ``(4 W_h - W_2h) / 3`` cancels it (Romberg's step).
    """
    phase = np.exp(-1j * nodes[..., None] * k)                                    # (n, N, J)
    w = 4 * _hat_weights(nodes, k, phase)
    w[:, ::2] -= _hat_weights(nodes[:, ::2], k, phase[:, ::2])
    return w / 3


def _hat_weights(nodes, k, phase):
    """Transforms of the hat functions of a node row: (n, N) nodes, (J,) wavenumbers (1/m) -> (n, N, J).

    ``W[a, j] = int hat_a(u) exp(-i k_j u) du``, hat_a the piecewise-linear
    function that is 1 at node a and 0 at the others, over [u_0, u_N-1];
    ``phase`` is ``exp(-i k u_a)``.
    """
    h = np.diff(nodes, axis=-1)[..., None]                                        # (n, N-1, 1)
    x = h * k
    small = np.abs(x) < 0.05
    xs = np.where(small, 1.0, x)
    c, s = np.cos(xs), np.sin(xs)
    # A(x) = int_0^1 t exp(-i x t) dt; the other end's share is exp(-i x) conj(A(x))
    a = np.where(small, 0.5 - x * x / 8 - 1j * (x / 3 - x ** 3 / 30),
                 ((c + xs * s - 1) + 1j * (xs * c - s)) / (xs * xs)) * h
    w = np.zeros(nodes.shape + (len(k),), np.complex128)
    w[..., :-1, :] = phase[..., 1:, :] * np.conj(a)                               # node a, segment to its right
    w[..., 1:, :] += phase[..., :-1, :] * a                                       # node a + 1, segment to its left
    return w
