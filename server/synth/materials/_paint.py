"""The ``paint`` family: brushed semi-gloss paint.

Stroke ridges and bristle marks are noise stretched along the stroke direction,
bent by a smooth sideways warp; speckles are discs at random impulses.
"""

from __future__ import annotations

import numpy as np

from server.synth._noise import disk_kernel, gaussian_noise, impulses, periodic_convolve, periodic_warp

from ._family import _build, _family, _non_negative, _positive, _rgb, _unit


@_family
def paint(shape, *, rng=None, feature_px=24.0, stroke_deg=30.0, wander_px=10.0,
          color=(0.10, 0.28, 0.55), color_variation=0.06, ridge_height=0.5, bristle_depth=0.12,
          speckle_density=1.5e-3, speckle_px=1.5, speckle_color=(0.85, 0.83, 0.78),
          roughness=0.35, roughness_variation=0.05, specular=0.04):
    """Brushed semi-gloss paint: oriented stroke ridges, bristle marks and speckles.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Width of a brush stroke ridge (pixels).
    stroke_deg : float
        Mean stroke direction (degrees from image right, counter-clockwise).
    wander_px : float
        Standard deviation of the smooth sideways displacement that bends the
        strokes (pixels); 0 gives straight strokes.
    color : (3,) float
        Linear albedo of the paint.
    color_variation : float
        Relative albedo variation along the strokes (pigment thickness).
    ridge_height : float
        Standard deviation of the stroke ridges (pixels).
    bristle_depth : float
        Standard deviation of the fine bristle grooves (pixels).
    speckle_density : float
        Expected speckles per pixel.
    speckle_px : float
        Speckle radius (pixels).
    speckle_color : (3,) float
        Linear albedo of the speckles.
    roughness, roughness_variation : float
        Perceptual roughness (semi-gloss ~0.3) and its variation.
    specular : float
        F0 (grey).

    Returns
    -------
    SVBRDF
    """
    width = _positive("feature_px", feature_px)
    color, speck_color = _rgb("color", color), _rgb("speckle_color", speckle_color)
    theta = np.radians(stroke_deg)
    ridges = gaussian_noise(shape, 3.0 * width, rng, sigma_across_px=width / 4.0, angle=theta)
    bristles = gaussian_noise(shape, 2.0 * width, rng, sigma_across_px=0.7, angle=theta)
    bend = _non_negative("wander_px", wander_px) * gaussian_noise(shape, 4.0 * width, rng,
                                                                  sigma_across_px=2.0 * width, angle=theta)
    d_row, d_col = -np.cos(theta) * bend, -np.sin(theta) * bend      # across the strokes, world (-sin, cos)
    ridges, bristles = periodic_warp(ridges, d_row, d_col), periodic_warp(bristles, d_row, d_col)
    seeds = impulses(shape, _non_negative("speckle_density", speckle_density), rng)
    speckles = np.clip(periodic_convolve(seeds, disk_kernel(_positive("speckle_px", speckle_px))), 0.0, 1.0)
    height = (_non_negative("ridge_height", ridge_height) * ridges
              + _non_negative("bristle_depth", bristle_depth) * bristles + 0.5 * speckles)
    paint_albedo = color * (1.0 + color_variation * (0.7 * ridges + 0.3 * bristles))[..., None]
    diffuse = paint_albedo * (1.0 - speckles[..., None]) + speck_color * speckles[..., None]
    rough = (_unit("roughness", roughness) + roughness_variation * gaussian_noise(shape, width / 2.0, rng)
             + 0.1 * speckles)
    return _build(height, diffuse, _unit("specular", specular), rough)
