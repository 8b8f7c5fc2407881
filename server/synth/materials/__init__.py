"""Procedural stationary materials with ground-truth GGX maps.

Every family is a function ``family(shape, *, rng=None, **params) -> SVBRDF``
listed in :data:`MATERIALS`, one family per file (``_<family>.py``), all
wrapped and checked by the shared machinery of ``_family.py``. Conventions,
stated once here:

- ``shape`` is (rows, cols). Lengths (``feature_px`` and the other ``*_px``
  parameters) and heights are in pixels (texel widths): a height step of 1
  over one texel is a 45 degree slope.
- ``feature_px`` is each family's main texture scale (bump size, cell size,
  thread pitch, scratch length, tile pitch, ring spacing, stroke width); the
  defaults put several repetitions into a 192 x 192 tile.
- Colours are linear RGB triples in [0, 1]. Angles are in degrees,
  counter-clockwise from world +x (image right) toward world +y (image up).
- Normals come from a height field through :func:`height_to_normal` (so they
  are integrable); ``metadata["height_px_std"]`` records the height field's
  standard deviation (pixels).
- Anisotropy (glTF KHR_materials_anisotropy, see :mod:`server.material.svbrdf`)
  raises the roughness along the tangent. Grooves and fibres running along a
  direction spread the micro-normals *across* it, so the tangent of brushed
  metal and of threads is perpendicular to the brushing or fibre direction and
  the highlight streaks across the grooves, as on real brushed metal or hair.
  Rotations are wrapped into [0, pi).
- Statistics are stationary: every random field is periodic over the map
  (FFT-filtered noise, periodic Voronoi); regular lattices (tiles, weave) are
  periodic with their pitch.
- Randomness comes only from ``rng`` (a Generator or an int seed); the same
  seed gives bit-identical maps. Maps are float32; metadata records
  ``family``, the full ``params`` and ``seed`` (None when a Generator was passed).

Examples
--------
>>> m = MATERIALS["leather"]((48, 64), rng=3)
>>> m.shape, m.diffuse.dtype, m.metadata["family"], m.metadata["seed"]
((48, 64), dtype('float32'), 'leather', 3)
"""

from __future__ import annotations

import inspect

from ._brushed_metal import brushed_metal
from ._bumpy_plastic import bumpy_plastic
from ._ceramic_tiles import ceramic_tiles
from ._family import _positive
from ._leather import leather
from ._paint import paint
from ._periodic_mosaic import periodic_mosaic
from ._wood_grain import wood_grain
from ._woven_fabric import woven_fabric

__all__ = ["MATERIALS", "brushed_metal", "bumpy_plastic", "ceramic_tiles", "leather", "paint",
           "periodic_mosaic", "scale_params", "wood_grain", "woven_fabric"]

MATERIALS = {
    "bumpy_plastic": bumpy_plastic,
    "leather": leather,
    "woven_fabric": woven_fabric,
    "brushed_metal": brushed_metal,
    "ceramic_tiles": ceramic_tiles,
    "wood_grain": wood_grain,
    "paint": paint,
    "periodic_mosaic": periodic_mosaic,
}
"""The procedural families, by name."""

_LENGTHS = {
    "bumpy_plastic": ("feature_px", "bump_height"),
    "leather": ("feature_px", "crease_depth", "crease_width_px", "pore_depth"),
    "woven_fabric": ("feature_px", "thread_height", "twist_depth", "fibre_depth"),
    "brushed_metal": ("feature_px", "groove_depth", "streak_px", "scratch_depth", "scratch_width_px"),
    "ceramic_tiles": ("feature_px", "grout_px", "step_height", "bevel_px", "waviness"),
    "wood_grain": ("feature_px", "relief", "fibre_depth"),
    "paint": ("feature_px", "ridge_height", "bristle_depth", "speckle_px"),
    "periodic_mosaic": ("period_px", "grout_px", "relief", "bevel_px"),
}
_DENSITIES = {"brushed_metal": ("scratch_density",), "wood_grain": ("pore_density",),
              "paint": ("speckle_density",)}


def scale_params(name, params, factor):
    """Parameters of family ``name`` for the same material imaged ``factor`` times larger.

    Lengths and heights (pixels) are multiplied by ``factor`` and densities
    (per pixel) divided by ``factor**2``; defaults are filled in for the
    scaled ones. Slopes, colours and roughness are unchanged, so the maps of
    ``fn(shape, **scale_params(name, p, 0.5))`` look like those of
    ``fn(2 * shape, **p)`` downsampled (up to the fixed sub-pixel detail).

    Parameters
    ----------
    name : str
        A key of :data:`MATERIALS`.
    params : dict
        Keyword parameters of that family.
    factor : float
        Positive scale.

    Returns
    -------
    dict
    """
    if name not in MATERIALS:
        raise ValueError(f"name must be one of {tuple(MATERIALS)}, got {name!r}")
    factor = _positive("factor", factor)
    defaults = {k: p.default for k, p in inspect.signature(MATERIALS[name]).parameters.items()}
    out = dict(params)
    for key in _LENGTHS[name]:
        out[key] = float(params.get(key, defaults[key])) * factor
    for key in _DENSITIES.get(name, ()):
        out[key] = float(params.get(key, defaults[key])) / factor**2
    return out
