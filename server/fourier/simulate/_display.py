"""The display's own error: part photos under timed binary frames rather than grey levels.

The rig's panel shows each part as black/white frames (frame dither), and
its pixels follow their commanded value with a lag (pixel hold);
:func:`display_error` gives what that changes in every part photo, to add
to the ideal ones (:func:`~server.fourier.simulate.part_photos`).
"""

from __future__ import annotations

import numpy as np

from server.material import SVBRDF
from server.material.microfacet import roughness_to_alpha

from ..patterns import FREQUENCIES, on_counts, pattern_parts
from ..rig import Rig
from ._integrand import _brdf_terms, _ggx_terms, _transport, _unit


def display_error(material, rig, points, *, n_frames, frequencies=FREQUENCIES, pixel_hold=(0.0, 0.0),
                  block_px=16, chunk=64):
    """The change of every part photo from showing the parts as timed binary frames on a real panel.

    The rig shows a part of grey levels g as ``n_frames`` black/white frames,
    pixel by pixel white in the first ``floor(g n + u)`` of them with a fixed
    per-pixel dither u (:func:`~server.fourier.patterns.on_counts`, seeded
    ``4 j + k`` as the app seeds it), so each pixel emits ``count / n``
    instead of g (*frame dither*). With ``pixel_hold = (rise, fall)`` the
    panel's pixels follow their commanded value with first-order lags of
    those time constants (frames), starting from the last frame of the part
    shown before (the panel holds it while the camera saves), and light
    emitted after the exposure is lost (*pixel hold*). The deviation from g
    is averaged over blocks of ``block_px`` x ``block_px`` pixels and
    integrated against each texel's radiance kernel at the block centres (a
    midpoint rule: the deviation is small, so the rule's error is second
    order).

    Parameters
    ----------
    material, rig, points
        As :func:`simulate`.
    n_frames : int
        Frames per exposure (the app's default is 120).
    frequencies : (J, 2) array_like
    pixel_hold : (float, float)
        Rise (black to white) and fall time constants in frames; 0 is instant.
    block_px : int
        Monitor pixels per block side.
    chunk : int
        Texels at a time.

    Returns
    -------
    (J, 4, H, W, 3) float64 ndarray
        To add to the part photos (:func:`part_photos`, :func:`capture`).
    """
    if not isinstance(material, SVBRDF) or not isinstance(rig, Rig):
        raise ValueError("material must be an SVBRDF and rig a Rig")
    pts = np.asarray(points, np.float64)
    if pts.shape != material.shape + (3,):
        raise ValueError(f"points must have shape {material.shape + (3,)}, got {pts.shape}")
    if int(n_frames) != n_frames or n_frames < 1 or int(block_px) < 1:
        raise ValueError(f"n_frames and block_px must be positive integers, got {n_frames!r}, {block_px!r}")
    rise, fall = (float(t) for t in pixel_hold)
    if not (rise >= 0 and fall >= 0):
        raise ValueError(f"pixel_hold must be two non-negative time constants, got {pixel_hold!r}")
    freq = np.asarray(frequencies, np.float64).reshape(-1, 2)
    cols, rows = rig.monitor_px
    b = int(block_px)
    edges_r, edges_c = np.arange(0, rows, b), np.arange(0, cols, b)
    count = np.add.reduceat(np.add.reduceat(np.ones((rows, cols)), edges_r, 0), edges_c, 1)
    deviation = np.zeros((len(freq), 4, len(edges_r), len(edges_c)))
    last = np.zeros((rows, cols))                                                 # the panel starts black
    for j, omega in enumerate(freq):
        parts = pattern_parts(omega, (rows, cols), sigma=rig.window_sigma).astype(np.float64)
        for k in range(4):
            on = on_counts(parts[k], int(n_frames), rng=4 * j + k)
            shown = _held_level(on, int(n_frames), last, rise, fall)
            last = (on == n_frames).astype(np.float64)
            deviation[j, k] = np.add.reduceat(np.add.reduceat(shown - parts[k], edges_r, 0), edges_c, 1) / count
    # block centres on the monitor (metres) and areas
    pitch = rig.monitor_size_m[0] / cols
    col_c = np.add.reduceat(np.arange(cols) + 0.5, edges_c) / np.diff(np.append(edges_c, cols))
    row_c = np.add.reduceat(np.arange(rows) + 0.5, edges_r) / np.diff(np.append(edges_r, rows))
    u = (col_c - cols / 2) * pitch
    v = (rows / 2 - row_c) * pitch
    uu, vv = np.meshgrid(u, v)                                                    # (R, C), row-major like deviation
    centres = (np.asarray(rig.monitor_centre) + uu.reshape(-1, 1) * np.asarray(rig.monitor_u)
               + vv.reshape(-1, 1) * np.asarray(rig.monitor_v))
    area = count.reshape(-1) * pitch ** 2
    dev = deviation.reshape(len(freq) * 4, -1).T                                  # (blocks, 4J)
    rows_t, cols_t = material.shape
    n = rows_t * cols_t
    flat = {name: arr.reshape(n, -1) for name, arr in material.maps().items()}
    p = pts.reshape(n, 3)
    normal = _unit(flat["normal"].astype(np.float64))
    alpha = roughness_to_alpha(flat["roughness"][:, 0]).b
    fast = material.model == "ggx" and not material.is_anisotropic
    out = np.zeros((n, 3, len(freq) * 4))
    for start in range(0, n, int(chunk)):
        sl = slice(start, min(n, start + int(chunk)))
        m = sl.stop - sl.start
        wo = _unit(np.asarray(rig.eye) - p[sl])
        wi, cos_i, cos_o, emit, lit = _transport(rig, p[sl], normal[sl], wo, np.broadcast_to(centres, (m,) + centres.shape),
                                                 1.0)
        emit = emit * area
        if fast:
            s1, s2 = _ggx_terms(np.einsum("nmk,nk->nm", wi, wo), cos_i, cos_o, alpha[sl])
            y = (np.stack([np.where(lit, cos_i, 0.0) / np.pi, s1, s2], 1) * emit[:, None]) @ dev   # (m, 3, 4J)
            rho_d, f0 = flat["diffuse"][sl].astype(np.float64), flat["specular"][sl].astype(np.float64)
            out[sl] = rho_d[..., None] * y[:, :1] + f0[..., None] * y[:, 1:2] + y[:, 2:3]
        else:
            sub = {k: v[sl] for k, v in flat.items()}
            terms = np.moveaxis(_brdf_terms(material, sub, wi, wo, cos_i, alpha[sl]) * emit[..., None], 2, 1)
            out[sl] = terms @ dev
    out = out.reshape(rows_t, cols_t, 3, len(freq), 4) * rig.radiance
    return np.transpose(out, (3, 4, 0, 1, 2))


def _held_level(on, n, start, rise, fall):
    """Mean emitted level over n frames of pixels commanded white for the first ``on`` frames, then black.

    First-order response per frame (factor ``q = exp(-1 / tau)`` of the remaining gap), from the level ``start``.
    """
    q_on = np.exp(-1.0 / rise) if rise > 0 else 0.0
    q_off = np.exp(-1.0 / fall) if fall > 0 else 0.0
    steps = np.arange(n + 1)
    pow_on, pow_off = (q_on ** steps)[on], (q_off ** steps)[n - on]               # tables: on is 0..n
    lit = on - (1 - start) * q_on * (1 - pow_on) / (1 - q_on)                    # sum of levels while commanded on
    top = np.where(on > 0, 1 - (1 - start) * pow_on, start)                      # level at the end of that phase
    dark = top * q_off * (1 - pow_off) / (1 - q_off)                              # sum while commanded off
    return (lit + dark) / n
