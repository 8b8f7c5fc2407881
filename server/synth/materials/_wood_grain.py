"""The ``wood_grain`` family: varnished flat-sawn wood.

Growth rings are bands across the grain, displaced by smooth noise; fibres are
noise stretched along the grain, and pores short dark grooves along it.
"""

from __future__ import annotations

import numpy as np

from server.synth._noise import gaussian_noise, impulses, line_kernel, periodic_convolve, smoothstep

from ._family import _build, _family, _non_negative, _positive, _rgb, _unit


@_family
def wood_grain(shape, *, rng=None, feature_px=24.0, grain_deg=0.0, ring_warp=0.5,
               earlywood=(0.60, 0.38, 0.20), latewood=(0.33, 0.17, 0.07), fibre_contrast=0.12,
               pore_density=2e-3, relief=0.1, fibre_depth=0.06, roughness=0.2,
               roughness_variation=0.03, specular=0.045):
    """Varnished flat-sawn wood: warped growth rings, fibres and pores along the grain.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Mean spacing of the growth rings across the grain (pixels).
    grain_deg : float
        Grain direction (degrees from image right, counter-clockwise).
    ring_warp : float
        Standard deviation of the ring displacement, in ring spacings
        (0 gives straight, evenly spaced rings).
    earlywood, latewood : (3,) float
        Linear albedo of the light and dark parts of a ring.
    fibre_contrast : float
        Relative albedo variation of the fibre streaks.
    pore_density : float
        Expected pores (short dark grooves along the grain) per pixel.
    relief : float
        Height of the latewood bands above the earlywood (pixels).
    fibre_depth : float
        Relief of the fibre streaks (pixels).
    roughness, roughness_variation : float
        Perceptual roughness of the varnish and its variation.
    specular : float
        F0 of the varnish (grey).

    Returns
    -------
    SVBRDF
    """
    spacing = _positive("feature_px", feature_px)
    theta = np.radians(grain_deg)
    early, late = _rgb("earlywood", earlywood), _rgb("latewood", latewood)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    across = -cols * np.sin(theta) - rows * np.cos(theta)   # world (x, y) = (col, -row)
    warp = _non_negative("ring_warp", ring_warp) * spacing * gaussian_noise(
        shape, 6.0 * spacing, rng, sigma_across_px=spacing, angle=theta)
    phase = (across + warp) / spacing
    v = phase - np.floor(phase)
    ring = smoothstep(0.62, 0.82, v) * (1.0 - smoothstep(0.9, 1.0, v))
    fibres = gaussian_noise(shape, 2.0 * spacing, rng, sigma_across_px=0.6, angle=theta)
    seeds = impulses(shape, _non_negative("pore_density", pore_density), rng)
    pores = np.clip(periodic_convolve(seeds, line_kernel(spacing / 2.0, 1.5, theta)), 0.0, 1.0)
    albedo = early + (late - early) * ring[..., None]
    diffuse = albedo * ((1.0 + fibre_contrast * fibres) * (1.0 - 0.35 * pores))[..., None]
    height = _non_negative("relief", relief) * ring + _non_negative("fibre_depth", fibre_depth) * fibres - 0.1 * pores
    rough = (_unit("roughness", roughness) + roughness_variation * gaussian_noise(shape, spacing, rng)
             + 0.15 * pores)
    return _build(height, diffuse, _unit("specular", specular), rough)
