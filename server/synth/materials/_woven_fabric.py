"""The ``woven_fabric`` family: warp and weft threads in a plain or twill weave.

The weave is a lattice periodic with the thread pitch; each thread has a round
cross-section, an over/under height between crossings, a ply twist and fibre
streaks, and an anisotropic lobe whose tangent is across its fibres.
"""

from __future__ import annotations

import numpy as np

from server.synth._noise import gaussian_noise, smoothstep

from ._family import _build, _choice, _family, _non_negative, _positive, _rgb, _unit


@_family
def woven_fabric(shape, *, rng=None, feature_px=8.0, weave="plain", warp_color=(0.06, 0.10, 0.32),
                 weft_color=(0.50, 0.50, 0.46), thread_height=1.5, gap=0.15, twist_depth=0.2,
                 fibre_depth=0.12, irregularity=0.08, roughness=0.6, anisotropy=0.6, specular=0.04):
    """Woven cloth: warp threads along image columns, weft along rows, with fibre sheen.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Thread pitch (pixels): centre-to-centre distance of neighbouring threads.
    weave : {"plain", "twill"}
        Plain weave (over one, under one) or 2/2 twill (diagonal ribs).
    warp_color, weft_color : (3,) float
        Linear albedo of the vertical (warp) and horizontal (weft) threads;
        the defaults are denim.
    thread_height : float
        Thread thickness (pixels); sets the weave relief.
    gap : float in [0, 1)
        Fraction of the pitch left open between neighbouring threads.
    twist_depth : float
        Relief of the ply twist, diagonal ridges across each thread (pixels).
    fibre_depth : float
        Relief of the fibre streaks along each thread (pixels).
    irregularity : float
        Standard deviation of the smooth wander of thread positions, in pitches.
    roughness : float
        Perceptual roughness (base alpha of the anisotropic lobe).
    anisotropy : float in [0, 1]
        Anisotropy strength on the threads (0 in the gaps); the tangent is
        across the fibres: rotation 0 on warp threads, pi/2 on weft threads.
    specular : float
        F0 (grey).

    Returns
    -------
    SVBRDF
    """
    pitch = _positive("feature_px", feature_px)
    _choice("weave", weave, ("plain", "twill"))
    if not 0 <= gap < 1:
        raise ValueError(f"gap must be in [0, 1), got {gap!r}")
    warp_color, weft_color = _rgb("warp_color", warp_color), _rgb("weft_color", weft_color)
    thick = _non_negative("thread_height", thread_height)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    u = cols / pitch + irregularity * gaussian_noise(shape, 2.0 * pitch, rng)   # across warp threads
    v = rows / pitch + irregularity * gaussian_noise(shape, 2.0 * pitch, rng)   # across weft threads
    period = 2 if weave == "plain" else 4

    def warp_over(i, j):
        return np.where(np.mod(i + j, period) < period // 2, 1.0, -1.0)

    def along(coord, other_index, state):
        """Over/under height along a thread, smoothly between crossings (-1 .. 1)."""
        t = coord - 0.5
        k = np.floor(t)
        w = smoothstep(0.0, 1.0, t - k)
        return state(other_index, k) * (1.0 - w) + state(other_index, k + 1) * w

    def profile(coord):
        """Round cross-section of a thread (0 at its edges, 1 on its axis; NaN in the gap)."""
        x = (coord - np.floor(coord) - 0.5) / ((1.0 - gap) / 2.0)
        return np.where(np.abs(x) <= 1.0, np.sqrt(np.clip(1.0 - x**2, 0.0, 1.0)), np.nan)

    i, j = np.floor(u), np.floor(v)
    warp_prof, weft_prof = profile(u), profile(v)
    warp_state = along(v, i, warp_over)
    weft_state = along(u, j, lambda a, b: -warp_over(b, a))
    tilt = np.tan(np.radians(30.0))
    warp_twist = 0.5 + 0.5 * np.cos(2.0 * np.pi * (2.0 * v + 2.0 * tilt * u))
    weft_twist = 0.5 + 0.5 * np.cos(2.0 * np.pi * (2.0 * u - 2.0 * tilt * v))
    warp_fibre = gaussian_noise(shape, 1.5 * pitch, rng, sigma_across_px=0.6, angle=np.pi / 2)
    weft_fibre = gaussian_noise(shape, 1.5 * pitch, rng, sigma_across_px=0.6, angle=0.0)
    warp_z = thick * (0.35 * warp_state + 0.5 * warp_prof) + twist_depth * warp_twist + fibre_depth * warp_fibre
    weft_z = thick * (0.35 * weft_state + 0.5 * weft_prof) + twist_depth * weft_twist + fibre_depth * weft_fibre
    floor = -0.6 * thick
    warp_z, weft_z = np.nan_to_num(warp_z, nan=floor - 1.0), np.nan_to_num(weft_z, nan=floor - 1.0)
    on_warp = warp_z >= weft_z
    height = np.maximum(np.maximum(warp_z, weft_z), floor)
    on_thread = height > floor
    prof = np.nan_to_num(np.where(on_warp, warp_prof, weft_prof), nan=0.0)
    fibre = np.where(on_warp, warp_fibre, weft_fibre)
    color = np.where(on_warp[..., None], warp_color, weft_color)
    shade = np.where(on_thread, (0.55 + 0.45 * prof) * (1.0 + 0.08 * fibre), 0.3)
    rough = _unit("roughness", roughness) + 0.03 * fibre
    strength = np.where(on_thread, _unit("anisotropy", anisotropy), 0.0)
    rotation = np.where(on_warp, 0.0, np.pi / 2)
    return _build(height, color * shade[..., None], _unit("specular", specular), rough, strength, rotation)
