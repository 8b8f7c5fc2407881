"""Noise-free measurements of a material on the rig: :func:`simulate`.

For every texel and frequency, the image formation integral
(:mod:`server.fourier.simulate._integrand`) under the windowed plane wave,
by the graded Filon quadrature of :mod:`server.fourier.simulate._quadrature`,
plus the integral under the window alone (the DC image the part photos
need). Texels are integrated ``chunk`` at a time; isotropic GGX takes the
inline fast path, any other material the renderer's ``brdf``.
"""

from __future__ import annotations

import numpy as np

from server.material import SVBRDF
from server.material.microfacet import roughness_to_alpha

from ..patterns import FREQUENCIES
from ..rig import Rig
from ._integrand import _brdf_terms, _ggx_terms, _grid_transport, _transport, _unit
from ._quadrature import _GradedGrid, _richardson_weights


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
        Grading ``2 / fine_cells``: the spacing grows as that fraction of the
        distance from the peak, reaching ``cell_m`` about ``fine_cells / 2``
        cells of ``cell_m`` away.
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


def _integrate(material, sub, p, normal, alpha, rig, nodes, freq, fast):
    """Measurements (n, J, 3) of texels ``p`` (n, 3) on their graded node grids ``nodes``."""
    n = len(p)
    u, v = nodes                                                                  # (n, Nu), (n, Nv)
    nu, nv = u.shape[1], v.shape[1]
    wo = _unit(np.asarray(rig.eye) - p)
    sigma = rig.window_sigma / rig.scale                                          # window, metres
    window = (np.exp(-0.5 * (u / sigma[0]) ** 2)[:, :, None] * np.exp(-0.5 * (v / sigma[1]) ** 2)[:, None, :])
    if fast:
        cos_i, cos_o, wiwo, emit, lit = _grid_transport(rig, p, normal, wo, u, v)
        emit = emit * window.reshape(n, -1)
        s1, s2 = _ggx_terms(wiwo, cos_i, cos_o, alpha)
        terms = np.stack([np.where(lit, cos_i, 0.0) / np.pi, s1, s2], 1) * emit[:, None]   # (n, 3, m)
    else:
        uu = np.broadcast_to(u[:, :, None], (n, nu, nv)).reshape(n, -1, 1)
        vv = np.broadcast_to(v[:, None, :], (n, nu, nv)).reshape(n, -1, 1)
        positions = np.asarray(rig.monitor_centre) + uu * np.asarray(rig.monitor_u) + vv * np.asarray(rig.monitor_v)
        wi, cos_i, cos_o, emit, lit = _transport(rig, p, normal, wo, positions, 1.0)
        emit = emit * window.reshape(n, -1)
        terms = np.moveaxis(_brdf_terms(material, sub, wi, wo, cos_i, alpha) * emit[..., None], 2, 1)
    k = rig.scale * freq                                                          # (J, 2) wavenumbers (1/m)
    w1, w2 = _richardson_weights(u, k[:, 0]), _richardson_weights(v, k[:, 1])     # (n, Nu, J), (n, Nv, J)
    # the sum over v as real float32 matrix products, one per texel (float32 is ~1e-6 relative here)
    g = terms.reshape(n, -1, nv).astype(np.float32)                               # (n, C Nu, Nv)
    w2_real = np.concatenate([w2.real, w2.imag], -1).astype(np.float32)           # (n, Nv, 2J)
    q = (g @ w2_real).reshape(n, -1, nu, 2, len(k)).astype(np.float64)
    y = np.einsum("ncaj,naj->njc", q[..., 0, :] + 1j * q[..., 1, :], w1)         # (n, J, C)
    if fast:
        rho_d, f0 = sub["diffuse"].astype(np.float64), sub["specular"].astype(np.float64)
        return rho_d[:, None, :] * y[..., :1] + f0[:, None, :] * y[..., 1:2] + y[..., 2:3]
    return y
