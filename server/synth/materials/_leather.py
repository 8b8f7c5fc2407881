"""The ``leather`` family: Voronoi grain cells separated by creases, with fine pores.

The crease profile decays with the distance difference to the two nearest
cell sites of a periodic Voronoi diagram (:func:`server.synth._noise.voronoi`).
"""

from __future__ import annotations

import numpy as np

from server.synth._noise import gaussian_noise, voronoi

from ._family import _build, _family, _non_negative, _positive, _rgb, _unit


@_family
def leather(shape, *, rng=None, feature_px=16.0, crease_depth=1.2, crease_width_px=2.5,
            pore_depth=0.15, color=(0.30, 0.13, 0.05), crease_darkening=0.45, mottling=0.12,
            roughness=0.45, crease_roughness=0.75, specular=0.04):
    """Grained leather: Voronoi cells separated by creases, fine pores, satin finish.

    Parameters
    ----------
    shape : (int, int)
    rng : Generator or int, optional
    feature_px : float
        Mean cell diameter (pixels).
    crease_depth : float
        Depth of the creases between cells (pixels).
    crease_width_px : float
        Decay length of the crease profile ``exp(-d / w)``, d the distance
        difference to the two nearest cell sites (pixels).
    pore_depth : float
        Standard deviation of the fine pore relief (pixels).
    color : (3,) float
        Linear albedo of the cell tops.
    crease_darkening : float in [0, 1]
        Albedo loss at the crease bottoms.
    mottling : float
        Relative albedo variation across cells.
    roughness, crease_roughness : float
        Perceptual roughness on the cells and at the crease bottoms.
    specular : float
        F0 (grey).

    Returns
    -------
    SVBRDF
    """
    feature = _positive("feature_px", feature_px)
    width = _positive("crease_width_px", crease_width_px)
    color = _rgb("color", color)
    f1, f2, _ = voronoi(shape, feature, rng)
    edge = np.maximum(f2 - f1 + 0.6 * gaussian_noise(shape, 1.5, rng), 0.0)
    crease = np.exp(-edge / width)
    swell = gaussian_noise(shape, feature / 2.0, rng)
    height = (-_non_negative("crease_depth", crease_depth) * (crease - 0.15 * swell)
              + _non_negative("pore_depth", pore_depth) * gaussian_noise(shape, 0.7, rng))
    shade = (1.0 - _unit("crease_darkening", crease_darkening) * crease) * (1.0 + mottling * swell)
    rough = (_unit("roughness", roughness) + (_unit("crease_roughness", crease_roughness) - roughness) * crease
             + 0.03 * gaussian_noise(shape, 2.0, rng))
    return _build(height, color * shade[..., None], _unit("specular", specular), rough)
