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
The monitor is tiled by square-ish *coarse cells* (``cell_m``). Each cell
emits the exact cell average of the pattern (the wave's box average,
``sinc(omega1 d1 / 2) sinc(omega2 d2 / 2)``, times the window at the cell
centre), and the integrand's smooth part is taken at the cell centre. The
specular lobe of a glossy texel is far narrower than a cell, so per texel a
block of ``fine_cells`` x ``fine_cells`` coarse cells around the mirror point
of its true normal is integrated again on a ``fine_sub`` times finer grid, and
the specular term of those coarse cells is left out; the diffuse term stays on
the coarse grid. The sum is exact as cells shrink; the tests check the
convergence against a much finer uniform grid. Pattern sums over the fine
block are separable DFTs (two matrix products).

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


def simulate(material, rig, points, *, frequencies=FREQUENCIES, cell_m=0.006, fine_cells=6, fine_sub=6,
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
        Coarse cell size on the monitor (metres).
    fine_cells, fine_sub : int
        Size of the per-texel fine block (coarse cells per side) and its subdivision.
    chunk : int
        Texels integrated at a time (memory ~ chunk x cells x 100 bytes).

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
    if not cell_m > 0 or int(fine_cells) < 1 or int(fine_sub) < 1:
        raise ValueError("cell_m must be positive, fine_cells and fine_sub at least 1")
    grid = _Grid(rig, cell_m, int(fine_cells), int(fine_sub))
    freq_all = np.vstack([freq, [[0.0, 0.0]]])
    rows, cols = material.shape
    n = rows * cols
    flat = {name: arr.reshape(n, -1) for name, arr in material.maps().items()}
    p = pts.reshape(n, 3)
    out = np.zeros((n, len(freq_all), 3), np.complex128)
    fast = material.model == "ggx" and not material.is_anisotropic
    coarse_b = grid.coarse_pattern(freq_all)                                     # (n_c, J)
    for start in range(0, n, int(chunk)):
        sl = slice(start, min(n, start + int(chunk)))
        sub = {k: v[sl] for k, v in flat.items()}
        out[sl] = _integrate(material, sub, p[sl], rig, grid, freq_all, coarse_b, fast)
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


class _Grid:
    """Coarse cells and the fine sub-grid of the monitor."""

    def __init__(self, rig, cell_m, fine_cells, fine_sub):
        width, height = rig.monitor_size_m
        self.nu = max(fine_cells, int(round(width / cell_m)))
        self.nv = max(fine_cells, int(round(height / cell_m)))
        self.hu, self.hv = width / self.nu, height / self.nv
        self.width, self.height = width, height
        self.k, self.sub = fine_cells, fine_sub
        self.rig = rig
        u = (np.arange(self.nu) + 0.5) * self.hu - width / 2
        v = (np.arange(self.nv) + 0.5) * self.hv - height / 2
        uu, vv = np.meshgrid(u, v, indexing="ij")                                 # (nu, nv)
        self.cu, self.cv = uu.reshape(-1), vv.reshape(-1)
        self.centres = self.world(self.cu, self.cv)                               # (n_c, 3)
        self.area = self.hu * self.hv

    def world(self, u, v):
        rig = self.rig
        return (np.asarray(rig.monitor_centre) + np.asarray(u)[..., None] * np.asarray(rig.monitor_u)
                + np.asarray(v)[..., None] * np.asarray(rig.monitor_v))

    def box(self, freq, du, dv):
        """Box-average factor of exp(-i w.x) over a du x dv (metres) cell."""
        s = self.rig.scale
        return np.sinc(freq[:, 0] * s * du / (2 * np.pi)) * np.sinc(freq[:, 1] * s * dv / (2 * np.pi))

    def coarse_pattern(self, freq):
        s = self.rig.scale
        x = s * np.stack([self.cu, self.cv], axis=-1)
        w = _window(x, self.rig.window_sigma)
        return w[:, None] * np.exp(-1j * (x @ freq.T)) * self.box(freq, self.hu, self.hv)[None, :]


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


def _integrate(material, sub, p, rig, grid, freq, coarse_b, fast):
    n = len(p)
    normal = _unit(sub["normal"].astype(np.float64))
    wo = _unit(np.asarray(rig.eye) - p)
    alpha = roughness_to_alpha(sub["roughness"][:, 0]).b
    rho_d = sub["diffuse"].astype(np.float64)
    f0 = sub["specular"].astype(np.float64)
    # the per-texel fine block: coarse cells around the mirror point of the true normal
    refl = 2 * (normal * wo).sum(-1, keepdims=True) * normal - wo
    nd = refl @ rig.normal
    tau = ((np.asarray(rig.monitor_centre) - p) @ rig.normal) / np.where(nd < -1e-9, nd, -1e-9)
    hit = p + np.maximum(tau, 0)[:, None] * refl - np.asarray(rig.monitor_centre)
    hu, hv = hit @ np.asarray(rig.monitor_u), hit @ np.asarray(rig.monitor_v)
    i0 = np.clip(np.floor((hu + grid.width / 2) / grid.hu).astype(int) - grid.k // 2, 0, grid.nu - grid.k)
    j0 = np.clip(np.floor((hv + grid.height / 2) / grid.hv).astype(int) - grid.k // 2, 0, grid.nv - grid.k)
    ci = np.arange(grid.nu * grid.nv) // grid.nv
    cj = np.arange(grid.nu * grid.nv) % grid.nv
    in_block = ((ci[None] >= i0[:, None]) & (ci[None] < i0[:, None] + grid.k)
                & (cj[None] >= j0[:, None]) & (cj[None] < j0[:, None] + grid.k))
    # coarse grid: diffuse everywhere, specular outside the fine block
    positions = np.broadcast_to(grid.centres, (n,) + grid.centres.shape)
    wi, cos_i, cos_o, emit, lit = _transport(rig, p, normal, wo, positions, grid.area)
    keep = ~in_block
    if fast:
        s1, s2 = _ggx_terms(wi, wo, cos_i, cos_o, alpha)
        diffuse = np.where(lit, cos_i, 0.0) * emit / np.pi
        yd = diffuse @ coarse_b
        y1 = (s1 * emit * keep) @ coarse_b
        y2 = (s2 * emit * keep) @ coarse_b
        out = rho_d[:, None, :] * yd[..., None] + f0[:, None, :] * y1[..., None] + y2[..., None]
    else:
        full = _brdf_terms(material, sub, wi, wo, cos_i, alpha) * emit[..., None]
        spec_only = _brdf_terms(material, {**sub, "diffuse": np.zeros_like(sub["diffuse"])}, wi, wo, cos_i,
                                alpha) * emit[..., None]
        full = full - spec_only * in_block[..., None]
        out = np.einsum("nmk,mj->njk", full, coarse_b)
    # fine blocks: the specular term on the sub-grid, summed as separable DFTs
    kf = grid.k * grid.sub
    du, dv = grid.hu / grid.sub, grid.hv / grid.sub
    a = np.arange(kf)
    u = (i0[:, None] * grid.hu - grid.width / 2) + (a[None] + 0.5) * du          # (n, kf)
    v = (j0[:, None] * grid.hv - grid.height / 2) + (a[None] + 0.5) * dv
    fine_pos = grid.world(np.repeat(u[:, :, None], kf, 2), np.repeat(v[:, None, :], kf, 1)).reshape(n, kf * kf, 3)
    wi, cos_i, cos_o, emit, _ = _transport(rig, p, normal, wo, fine_pos, du * dv)
    s = rig.scale
    xw = s * np.stack([np.repeat(u[:, :, None], kf, 2), np.repeat(v[:, None, :], kf, 1)], -1).reshape(n, -1, 2)
    emit = emit * _window(xw, rig.window_sigma)
    e1 = np.exp(-1j * s * freq[:, 0, None] * (a[None] * du))                   # (J, kf)
    e2 = np.exp(-1j * s * freq[:, 1, None] * (a[None] * dv))
    phase = (np.exp(-1j * s * (freq[None, :, 0] * u[:, :1] + freq[None, :, 1] * v[:, :1]))
             * grid.box(freq, du, dv)[None])                                     # (n, J)

    def dft(g):
        q = (g.reshape(n * kf, kf) @ e2.T).reshape(n, kf, -1)                    # sum over v index
        return np.einsum("naj,ja->nj", q, e1) * phase

    if fast:
        s1, s2 = _ggx_terms(wi, wo, cos_i, cos_o, alpha)
        out += f0[:, None, :] * dft(s1 * emit)[..., None] + dft(s2 * emit)[..., None]
    else:
        spec = _brdf_terms(material, {**sub, "diffuse": np.zeros_like(sub["diffuse"])}, wi, wo, cos_i,
                           alpha) * emit[..., None]
        out += np.stack([dft(spec[..., k]) for k in range(3)], axis=-1)
    return out
