"""The ``brushed_metal`` family: fine grooves along the brushing direction plus random scratches.

Grooves are noise stretched along the brushing direction; scratches are line
kernels at random angles convolved with sparse impulses. The tangent (the
rougher direction) is across the grooves.
"""

from __future__ import annotations

import numpy as np

from server.synth._noise import gaussian_noise, impulses, line_kernel, periodic_convolve

from ._family import _build, _family, _non_negative, _positive, _rgb, _unit


@_family
def brushed_metal(shape, *, rng=None, feature_px=48.0, brushing_deg=0.0, f0=(0.91, 0.92, 0.92),
                  diffuse=0.01, roughness=0.3, roughness_variation=0.04, anisotropy=0.85,
                  groove_depth=0.12, streak_px=160.0, scratch_density=1e-3, scratch_depth=0.05,
                  scratch_width_px=1.0):
    """Brushed metal: fine grooves along the brushing direction plus random scratches.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Mean scratch length (pixels); lengths spread over 0.5..1.5 times it.
    brushing_deg : float
        Brushing direction (degrees from image right, counter-clockwise).
    f0 : (3,) float
        Specular colour (aluminium by default; gold ~ (1.0, 0.71, 0.29),
        copper ~ (0.95, 0.64, 0.54), steel ~ (0.56, 0.57, 0.58)).
    diffuse : float
        Residual diffuse albedo, times ``f0`` (metals have ~none).
    roughness, roughness_variation : float
        Base perceptual roughness (along the grooves) and its streaky variation.
    anisotropy : float in [0, 1]
        Anisotropy strength; the tangent (rougher direction) is across the grooves.
    groove_depth : float
        Relief of the brushing grooves (pixels).
    streak_px : float
        Length over which a groove stays correlated (pixels).
    scratch_density : float
        Expected scratches per pixel (1e-3 is ~37 per 192 x 192 tile).
    scratch_depth : float
        Mean depth of a scratch (pixels); depths are exponentially distributed.
    scratch_width_px : float
        Half-width of a scratch's V profile (pixels).

    Returns
    -------
    SVBRDF
    """
    length = _positive("feature_px", feature_px)
    theta = np.radians(brushing_deg)
    f0 = _rgb("f0", f0)
    streak = _positive("streak_px", streak_px)
    grooves = (gaussian_noise(shape, streak / 4.0, rng, sigma_across_px=0.6, angle=theta)
               + 0.5 * gaussian_noise(shape, streak / 2.0, rng, sigma_across_px=2.5, angle=theta))
    bins = 12
    width = _positive("scratch_width_px", scratch_width_px)
    density = _non_negative("scratch_density", scratch_density) / bins
    scratches = np.zeros(shape)
    for k, angle in enumerate(rng.uniform(0.0, np.pi, bins)):
        seeds = impulses(shape, density, rng) * rng.exponential(1.0, shape)   # many faint, few deep
        scratches += periodic_convolve(seeds, line_kernel(length * (0.5 + k / bins), width, angle))
    scratches = np.clip(scratches, 0.0, 3.0)
    height = (_non_negative("groove_depth", groove_depth) * grooves
              - _non_negative("scratch_depth", scratch_depth) * scratches)
    rough = (_unit("roughness", roughness)
             + roughness_variation * gaussian_noise(shape, streak / 4.0, rng, sigma_across_px=1.5, angle=theta)
             + 0.04 * np.minimum(scratches, 1.0))
    strength = _unit("anisotropy", anisotropy) * (1.0 - 0.25 * np.minimum(scratches, 1.0))
    diffuse_map = np.broadcast_to(_unit("diffuse", diffuse) * f0, shape + (3,))
    return _build(height, diffuse_map, f0, rough, strength, theta + np.pi / 2)
