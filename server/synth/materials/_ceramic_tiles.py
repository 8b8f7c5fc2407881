"""The ``ceramic_tiles`` family: glazed tiles with bevelled edges on a recessed grout.

Tiles lie on a grid or running bond periodic with the tile pitch; each tile has
its own albedo shade and planar tilt, the glaze a gentle undulation.
"""

from __future__ import annotations

import numpy as np

from server.synth._noise import gaussian_noise, smoothstep

from ._family import _build, _choice, _family, _non_negative, _positive, _rgb, _unit


@_family
def ceramic_tiles(shape, *, rng=None, feature_px=64.0, grout_px=4.0, bond="grid",
                  color=(0.70, 0.66, 0.58), color_variation=0.06, grout_color=(0.30, 0.29, 0.27),
                  step_height=2.0, bevel_px=3.0, waviness=0.3, tilt=0.01, roughness=0.12,
                  grout_roughness=0.85, specular=0.04):
    """Glazed ceramic tiles in a grout grid: glossy slightly uneven tiles, rough recessed grout.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Tile pitch, tile plus one grout line (pixels).
    grout_px : float
        Grout line width (pixels).
    bond : {"grid", "running"}
        Aligned grid or running bond (rows offset by half a tile).
    color : (3,) float
        Mean linear albedo of the glaze.
    color_variation : float
        Relative standard deviation of the per-tile albedo (batch variation).
    grout_color : (3,) float
        Linear albedo of the grout.
    step_height : float
        Height of the tile surface above the grout (pixels).
    bevel_px : float
        Width of the rounded tile edge (pixels).
    waviness : float
        Standard deviation of the glaze undulation (pixels).
    tilt : float
        Standard deviation of each tile's planar slope (height per pixel).
    roughness, grout_roughness : float
        Perceptual roughness of glaze and grout.
    specular : float
        F0 of the glaze and grout (grey).

    Returns
    -------
    SVBRDF
    """
    pitch = _positive("feature_px", feature_px)
    grout = _non_negative("grout_px", grout_px)
    if grout >= pitch:
        raise ValueError(f"grout_px must be smaller than feature_px, got {grout_px!r} >= {feature_px!r}")
    _choice("bond", bond, ("grid", "running"))
    color, grout_color = _rgb("color", color), _rgb("grout_color", grout_color)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    tr = np.floor(rows / pitch)
    shift = (np.mod(tr, 2) * 0.5 * pitch) if bond == "running" else 0.0
    tc = np.floor((cols + shift) / pitch)
    local_r = rows - tr * pitch - (pitch - 1) / 2.0
    local_c = cols + shift - tc * pitch - (pitch - 1) / 2.0
    inset = (pitch - grout) / 2.0 - np.maximum(np.abs(local_r), np.abs(local_c))
    plateau = smoothstep(0.0, max(_non_negative("bevel_px", bevel_px), 1e-6), inset)
    n_r, n_c = int(tr.max()) + 1, int(tc.max()) + 1
    tile_id = (tr.astype(int), tc.astype(int))
    shade = 1.0 + color_variation * rng.standard_normal((n_r, n_c))
    hue = 1.0 + 0.3 * color_variation * rng.standard_normal((n_r, n_c, 3))
    slopes = tilt * rng.standard_normal((2, n_r, n_c))
    tile_color = color * (shade[..., None] * hue)[tile_id]
    glaze = _non_negative("waviness", waviness) * gaussian_noise(shape, pitch / 3.0, rng)
    plane = slopes[0][tile_id] * local_c - slopes[1][tile_id] * local_r
    sand = gaussian_noise(shape, 0.8, rng)
    height = plateau * (_non_negative("step_height", step_height) + glaze + plane) + 0.15 * sand * (1.0 - plateau)
    grout_albedo = grout_color * (1.0 + 0.15 * sand)[..., None]
    diffuse = tile_color * plateau[..., None] + grout_albedo * (1.0 - plateau[..., None])
    rough = (_unit("roughness", roughness) * plateau
             + _unit("grout_roughness", grout_roughness) * (1.0 - plateau))
    return _build(height, diffuse, _unit("specular", specular), rough)
