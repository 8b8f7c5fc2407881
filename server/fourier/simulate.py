"""The rig simulator: measurements by brute-force integration of the renderer's BRDF over the monitor.

This is the ground truth the solver is tested against; it shares nothing with
the solver's Gaussian model (:mod:`server.fourier.model`) except the rig
geometry.

Image formation (the thesis, eq. 5.2), with the conventions of
:mod:`server.fourier.rig`: the radiance of texel p toward the eye e under a
monitor showing grey levels P(X) is

.. math::

    L(p \\to e) = \\int_{\\text{monitor}} f_r(\\omega_i, \\omega_o)\\, \\max(0, n\\cdot\\omega_i)\\,
        R\\, E(\\cos\\theta_m)\\, P(X)\\, \\frac{\\cos\\theta_m}{|X - p|^2}\\, dA(X)

with :math:`\\omega_i = (X - p)/|X - p|`, :math:`\\cos\\theta_m = -N\\cdot\\omega_i`
(N the monitor normal), R the white radiance and E the emission falloff. f_r is
the material's own BRDF: :func:`server.material.brdf` (isotropic GGX is
evaluated by the same formulas, inline, for speed; a test checks it against
``brdf``). By linearity the complex measurement under the windowed plane wave
is the same integral with :math:`P = w(x) e^{-i\\omega^T x}`.

Quadrature
----------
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
weighted sum over u).

The default (6 mm, ``fine_cells`` 8, ``fine_sub`` 8) is within 0.5 % *per
coefficient* (each coefficient of at least 1 % of DC; smaller ones within
0.5 % of 1 % of DC) of a twice finer, 4x more finely graded grid for
roughness >= 0.1 (tests; docs/fourier.md, "Simulator convergence", has
the table and a comparison with the former uniform midpoint scheme).

Noise (:func:`capture`): each of the four part photos of a frequency gets
Gaussian read noise and shot noise (variance ``shot * I``), plus a constant
ambient term that cancels in the recombination; values at or above
``white_level`` are clipped and flagged.
"""

from __future__ import annotations

import numpy as np

from server.material import SVBRDF, brdf
from server.material.microfacet import COS_EPS, roughness_to_alpha

from .data import Measurements
from .patterns import FREQUENCIES, PART_SIGNS
from .rig import Rig


def simulate(material, rig, points, *, frequencies=FREQUENCIES, cell_m=0.006, fine_cells=8, fine_sub=8,
             chunk=64):
    """Noise-free measurements of a material on the rig, and the DC (window-only) image.

    Parameters
    ----------
    material : SVBRDF
        Maps of shape (H, W), any model (isotropic GGX is the fast path).
    rig : Rig
    points : (H, W, 3) array_like
        World positions of the texels.
    frequencies : (J, 2) array_like
        Pattern frequencies (default all 37).
    cell_m : float
        Largest node spacing on the monitor (metres), far from the specular peak.
    fine_cells : float
        The spacing grows back from the peak's to ``cell_m`` over about
        ``fine_cells / 2`` spacings of ``cell_m`` on either side (grading 2 / fine_cells).
    fine_sub : float
        The spacing at the mirror point is at most ``cell_m / fine_sub`` (finer for glossy texels).
    chunk : int
        Texels integrated at a time (memory ~ chunk x nodes x 150 bytes).

    Returns
    -------
    z : (H, W, J, 3) complex128 ndarray
        Measurements (in the rig's radiance units).
    dc : (H, W, 3) float64 ndarray
        The measurement under the window alone (frequency (0, 0)), which the
        part photos need.
    """
    if not isinstance(material, SVBRDF):
        raise ValueError(f"material must be an SVBRDF, got {type(material).__name__}")
    if not isinstance(rig, Rig):
        raise ValueError(f"rig must be a Rig, got {type(rig).__name__}")
    pts = np.asarray(points, np.float64)
    if pts.shape != material.shape + (3,):
        raise ValueError(f"points must have shape {material.shape + (3,)}, got {pts.shape}")
    freq = np.asarray(frequencies, np.float64).reshape(-1, 2)
    if not (cell_m > 0 and fine_cells > 0 and fine_sub >= 1 and int(chunk) >= 1):
        raise ValueError("cell_m and fine_cells must be positive, fine_sub and chunk at least 1, got "
                         f"{cell_m!r}, {fine_cells!r}, {fine_sub!r}, {chunk!r}")
    freq_all = np.vstack([freq, [[0.0, 0.0]]])
    rows, cols = material.shape
    n = rows * cols
    flat = {name: arr.reshape(n, -1) for name, arr in material.maps().items()}
    p = pts.reshape(n, 3)
    normal = _unit(flat["normal"].astype(np.float64))
    alpha = roughness_to_alpha(flat["roughness"][:, 0]).b
    grid = _GradedGrid(rig, p, normal, alpha, float(cell_m), 2.0 / float(fine_cells), float(fine_sub))
    out = np.zeros((n, len(freq_all), 3), np.complex128)
    fast = material.model == "ggx" and not material.is_anisotropic
    for start in range(0, n, int(chunk)):
        sl = slice(start, min(n, start + int(chunk)))
        sub = {k: v[sl] for k, v in flat.items()}
        out[sl] = _integrate(material, sub, p[sl], normal[sl], alpha[sl], rig, grid.nodes(sl), freq_all, fast)
    out = out.reshape(rows, cols, len(freq_all), 3) * rig.radiance
    return out[:, :, :-1], out[:, :, -1].real


def capture(z, dc, *, rng=None, read_noise=0.0, shot_noise=0.0, ambient=0.0, white_level=np.inf,
            return_photos=False):
    """Simulated part photos of every frequency, recombined as the rig software does.

    Parameters
    ----------
    z : (H, W, J, 3) complex ndarray
        Noise-free measurements (:func:`simulate`).
    dc : (H, W, 3) ndarray
        The window-only measurement.
    rng : Generator or int, optional
    read_noise : float
        Standard deviation of each photo's additive noise.
    shot_noise : float
        Photon noise: each photo value I has extra variance ``shot_noise * I``.
    ambient : float or (H, W, 3) array_like
        Constant ambient radiance added to every photo (it cancels).
    white_level : float
        Photos are clipped here; texels at or above it are flagged invalid.
    return_photos : bool
        Also return the (J, 4, H, W, 3) float32 photos.

    Returns
    -------
    (z, sigma, valid) or (z, sigma, valid, photos)
        Noisy complex measurements (complex64), the per-texel noise standard
        deviation of Re z and Im z (H, W, 3) and the (H, W, J) validity mask.
    """
    z = np.asarray(z)
    dc = np.asarray(dc, np.float64)
    if z.ndim != 4 or dc.shape != z.shape[:2] + (3,):
        raise ValueError(f"z must be (H, W, J, 3) and dc (H, W, 3), got {z.shape} and {dc.shape}")
    rng = np.random.default_rng(rng)
    amb = np.broadcast_to(np.asarray(ambient, np.float64), dc.shape)
    c, s = z.real, -z.imag
    half = 0.5 * dc[:, :, None]
    photos = np.stack([half + 0.5 * c, half - 0.5 * c, half + 0.5 * s, half - 0.5 * s]) + amb[None, :, :, None]
    photos = np.maximum(photos, 0.0)
    noisy = photos + rng.standard_normal(photos.shape) * np.sqrt(read_noise ** 2 + shot_noise * photos)
    saturated = np.any(noisy >= white_level, axis=(0, 4))                        # (H, W, J)
    noisy = np.minimum(noisy, white_level)
    recombined = np.tensordot(PART_SIGNS, noisy, axes=(0, 0)).astype(np.complex64)
    var = 2 * read_noise ** 2 + shot_noise * (dc + 2 * amb)
    sigma = np.sqrt(np.maximum(var, 1e-30)).astype(np.float32)
    result = (recombined, sigma, ~saturated)
    if return_photos:
        result += (np.moveaxis(noisy, 3, 0).astype(np.float32),)
    return result


def simulate_measurements(material, rig, points, *, rng=None, frequencies=FREQUENCIES, read_noise=0.0,
                          shot_noise=0.0, ambient=0.0, white_level=np.inf, **quadrature):
    """:func:`simulate` then :func:`capture`: a ready :class:`~server.fourier.data.Measurements`.

    ``quadrature`` passes ``cell_m``, ``fine_cells``, ``fine_sub`` and ``chunk`` on.
    A zero ``read_noise`` and ``shot_noise`` gives sigma = 1e-4 of the DC level
    (the solver needs a positive noise scale).
    """
    z, dc = simulate(material, rig, points, frequencies=frequencies, **quadrature)
    noisy, sigma, valid = capture(z, dc, rng=rng, read_noise=read_noise, shot_noise=shot_noise,
                                  ambient=ambient, white_level=white_level)
    if read_noise == 0 and shot_noise == 0:
        sigma = np.full(sigma.shape, max(1e-4 * float(np.mean(dc)), 1e-12), np.float32)
    return Measurements(noisy, frequencies, points, sigma, valid)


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


def _window(x, sigma):
    return np.exp(-0.5 * ((x[..., 0] / sigma[0]) ** 2 + (x[..., 1] / sigma[1]) ** 2))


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


def _ggx_terms(wi, wo, cos_i, cos_o, alpha):
    """Isotropic GGX: (1 - w5) K and w5 K times cos_i, per (texel, point) (the renderer's formulas)."""
    wiwo = np.einsum("nmk,nk->nm", wi, wo)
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


def _integrate(material, sub, p, normal, alpha, rig, nodes, freq, fast):
    """Measurements (n, J, 3) of texels ``p`` (n, 3) on their graded node grids ``nodes``."""
    n = len(p)
    u, v = nodes                                                                  # (n, Nu), (n, Nv)
    nu, nv = u.shape[1], v.shape[1]
    wo = _unit(np.asarray(rig.eye) - p)
    uu = np.broadcast_to(u[:, :, None], (n, nu, nv)).reshape(n, -1)
    vv = np.broadcast_to(v[:, None, :], (n, nu, nv)).reshape(n, -1)
    positions = (np.asarray(rig.monitor_centre) + uu[..., None] * np.asarray(rig.monitor_u)
                 + vv[..., None] * np.asarray(rig.monitor_v))
    wi, cos_i, cos_o, emit, lit = _transport(rig, p, normal, wo, positions, 1.0)
    emit = emit * _window(rig.scale * np.stack([uu, vv], -1), rig.window_sigma)
    if fast:
        s1, s2 = _ggx_terms(wi, wo, cos_i, cos_o, alpha)
        terms = np.stack([np.where(lit, cos_i, 0.0) / np.pi, s1, s2], 1) * emit[:, None]   # (n, 3, m)
    else:
        terms = np.moveaxis(_brdf_terms(material, sub, wi, wo, cos_i, alpha) * emit[..., None], 2, 1)
    k = rig.scale * freq                                                          # (J, 2) wavenumbers (1/m)
    w1, w2 = _richardson_weights(u, k[:, 0]), _richardson_weights(v, k[:, 1])     # (n, Nu, J), (n, Nv, J)
    # the sum over v as real float32 matrix products per texel (BLAS; float32 is ~1e-6 relative here)
    g = terms.reshape(n, -1, nv).astype(np.float32)                               # (n, C Nu, Nv)
    w2_real = np.concatenate([w2.real, w2.imag], -1).astype(np.float32)           # (n, Nv, 2J)
    q = np.stack([g[i] @ w2_real[i] for i in range(n)]).reshape(n, -1, nu, 2, len(k)).astype(np.float64)
    y = np.einsum("ncaj,naj->njc", q[..., 0, :] + 1j * q[..., 1, :], w1)         # (n, J, C)
    if fast:
        rho_d, f0 = sub["diffuse"].astype(np.float64), sub["specular"].astype(np.float64)
        return rho_d[:, None, :] * y[..., :1] + f0[:, None, :] * y[..., 1:2] + y[..., 2:3]
    return y
