"""The ``bumpy_plastic`` family: a coloured dielectric on a fractal bump field.

The height is fBm noise (:func:`server.synth._noise.fbm_noise`); albedo mottling and
roughness variation are smooth Gaussian noise at multiples of ``feature_px``.
"""

from __future__ import annotations

from server.synth._noise import fbm_noise, gaussian_noise

from ._family import _build, _family, _non_negative, _positive, _rgb, _unit


@_family
def bumpy_plastic(shape, *, rng=None, feature_px=24.0, bump_height=0.6, octaves=3,
                  color=(0.55, 0.06, 0.04), color_variation=0.12, roughness=0.4,
                  roughness_variation=0.05, specular=0.04, mottle_scale=1.0 / 3.0, roughness_scale=0.5):
    """Coloured dielectric with a fractal bump field (moulded or textured plastic, or rough plaster).

    With a rough, pale, nearly uniform albedo and bumps of a few pixels
    (the benchmark's ``plaster_fine_bumps``) the relief shows under the flash
    and little under the diffuse guide light: it must come from the shading.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the maps.
    rng : Generator or int, optional
    feature_px : float
        Size of the largest bumps (pixels); finer octaves halve it.
    bump_height : float
        Standard deviation of the height field (pixels).
    octaves : int
        Number of fBm octaves (1 gives smooth blobs only).
    color : (3,) float
        Mean linear diffuse albedo.
    color_variation : float
        Relative standard deviation of the albedo (mottling).
    roughness, roughness_variation : float
        Mean and standard deviation of the perceptual roughness.
    specular : float
        F0 (grey); 0.04 is typical of plastics (IOR 1.5).
    mottle_scale, roughness_scale : float
        Feature sizes of the albedo mottling and of the roughness variation,
        in units of ``feature_px``.

    Returns
    -------
    SVBRDF
    """
    feature = _positive("feature_px", feature_px)
    if int(octaves) < 1:
        raise ValueError(f"octaves must be >= 1, got {octaves!r}")
    color = _rgb("color", color)
    height = _non_negative("bump_height", bump_height) * fbm_noise(shape, feature, rng, octaves=int(octaves))
    mottle = gaussian_noise(shape, _positive("mottle_scale", mottle_scale) * feature, rng)
    diffuse = color * (1.0 + _non_negative("color_variation", color_variation) * mottle)[..., None]
    rough = _unit("roughness", roughness) + roughness_variation * gaussian_noise(
        shape, _positive("roughness_scale", roughness_scale) * feature, rng)
    return _build(height, diffuse, _unit("specular", specular), rough)
