"""Quality metrics of SVBRDF estimates against ground truth.

Two families, used by every benchmark (tools.bench):

- **Pixel-aligned** results (two-shot, Fourier rig): :func:`map_errors` (per-map
  RMSE / MAE / normal angle, raw and after the best global albedo scale),
  :func:`relighting_errors` (renderings under held-out (eye, light) pairs,
  e.g. :func:`server.synth.heldout_geometry`) and :func:`error_maps` (per-pixel error images,
  colour-coded by :func:`error_image`).
- **Tile** results (one-shot), not aligned with the truth:
  :func:`statistics_errors` compares per-map means and spreads and the
  :func:`texture_statistics` of relit images; :func:`image_statistics_errors`
  compares a rendering with a photo it is not aligned with.
- **Either**: :func:`lowpass_relighting_errors` compares low-passed renderings
  under held-out geometries (a tile repeated over the truth's extent at its
  best phase, :func:`tile_over`), so the texture's phase drops out and the
  highlight's shape and the regional colours remain.

Conventions: maps and images are float32 linear values as in
:mod:`server.material.svbrdf`; an optional ``mask`` is a boolean (H, W) array,
True where pixels count; albedo errors are in albedo units ([0, 1]), angles in
degrees, radiance errors in the renderer's radiance units and, as
``relative_*``, divided by the mean true radiance. Every scale-fitted figure
(``*_scaled``) sits beside its raw figure, never instead of it.

Examples
--------
>>> from server.material import SVBRDF
>>> m = SVBRDF.constant((8, 8), diffuse=0.4)
>>> map_errors(m, m)["diffuse_rmse"]
0.0
"""

from server.metrics._colour import delta_e2000
from server.metrics._maps import error_image, error_maps, fit_albedo_scale, map_errors
from server.metrics._relight import LOWPASS_FRACTION, lowpass_relighting_errors, radiance_errors, relighting_errors
from server.metrics._stats import (DEFAULT_QUANTILES, compare_statistics, image_statistics_errors, scale_statistics,
                                   statistics_errors, texture_statistics, tile_over, tile_phase,
                                   tile_to_shape)

__all__ = [
    "DEFAULT_QUANTILES",
    "LOWPASS_FRACTION",
    "compare_statistics",
    "delta_e2000",
    "error_image",
    "error_maps",
    "fit_albedo_scale",
    "image_statistics_errors",
    "lowpass_relighting_errors",
    "map_errors",
    "radiance_errors",
    "relighting_errors",
    "scale_statistics",
    "statistics_errors",
    "texture_statistics",
    "tile_over",
    "tile_phase",
    "tile_to_shape",
]
