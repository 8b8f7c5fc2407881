"""Synthetic ground truth: procedural stationary materials and phone-like captures of them.

Public API
----------
- :data:`MATERIALS` -- the procedural families, name -> ``fn(shape, *, rng, **params) -> SVBRDF``
  (``materials/``, one family per file): :func:`bumpy_plastic`, :func:`leather`, :func:`woven_fabric`,
  :func:`brushed_metal`, :func:`ceramic_tiles`, :func:`wood_grain`, :func:`paint`,
  :func:`periodic_mosaic`;
  :func:`scale_params` rescales a family's pixel lengths
- :func:`synth_capture` -> :class:`SynthCapture`, with :class:`DomeLight`
  (the no-flash guide light), :class:`HeldOut` and :func:`heldout_geometry`
  (``capture.py``); :class:`Degradations`, the phone photo pipeline
  (``degradations.py``)
- :func:`write_capture`, :func:`read_capture` -- the capture folder format (``capture_folder.py``)
- :func:`synth_handheld` -> :class:`HandheldCapture` (:class:`HandheldShot`, :class:`GuideShot`,
  :class:`PhotoSet`), :func:`handheld_heldout`, :func:`geometry_document` -- hand-held multi-flash
  captures in metres (``handheld.py``); :func:`write_handheld`, their folder (``handheld_folder.py``);
  :func:`texel_points`, :func:`texel_to_plane`, the truth grid's texels in that frame (from
  :mod:`server.material.geometry`);
  :func:`on_table`, :func:`sample_window`, :func:`sample_truth` -- a swatch lying on a table, the scene of
  such a capture (``table.py``)
- :func:`standard_benchmark_set` -- the fixed, seeded material list of the benchmark

Examples
--------
>>> from server.synth import standard_benchmark_set
>>> case = standard_benchmark_set((48, 64))[0]
>>> case.material_fn((48, 64), rng=case.seed, **case.params).metadata["family"]
'bumpy_plastic'
"""

from __future__ import annotations

from typing import Callable, NamedTuple

from .capture import DomeLight, HeldOut, SynthCapture, heldout_geometry, synth_capture
from .capture_folder import read_capture, write_capture
from .degradations import Degradations
from .handheld import (GuideShot, HandheldCapture, HandheldShot, PhotoSet, geometry_document, handheld_heldout,
                       synth_handheld)
from .handheld_folder import write_handheld
from .table import on_table, sample_truth, sample_window
from server.material.geometry import texel_points, texel_to_plane
from .materials import (MATERIALS, brushed_metal, bumpy_plastic, ceramic_tiles, leather, paint,
                        periodic_mosaic, scale_params, wood_grain, woven_fabric)

__all__ = [
    "MATERIALS", "BenchmarkCase", "Degradations", "DomeLight", "GuideShot", "HandheldCapture", "HandheldShot",
    "HeldOut", "PhotoSet", "SynthCapture",
    "brushed_metal", "bumpy_plastic", "ceramic_tiles", "geometry_document", "handheld_heldout", "heldout_geometry",
    "leather", "on_table", "paint", "periodic_mosaic", "read_capture", "sample_truth", "sample_window", "scale_params",
    "standard_benchmark_set", "synth_capture", "synth_handheld", "texel_points", "texel_to_plane", "wood_grain",
    "woven_fabric", "write_capture", "write_handheld",
]


class BenchmarkCase(NamedTuple):
    """One benchmark material: ``material_fn(shape, rng=seed, **params)``."""

    name: str
    material_fn: Callable
    params: dict
    seed: int


_REFERENCE_ROWS = 768
"""Short side for which the benchmark feature sizes are chosen."""

_BENCHMARK = (
    ("plastic_red", "bumpy_plastic", {}, 101),
    ("plastic_teal_fine", "bumpy_plastic", {"feature_px": 14.0, "color": (0.05, 0.30, 0.28), "roughness": 0.3}, 102),
    ("leather_brown", "leather", {}, 201),
    ("leather_black", "leather", {"feature_px": 22.0, "color": (0.04, 0.035, 0.03), "roughness": 0.35}, 202),
    ("fabric_denim_twill", "woven_fabric", {"weave": "twill"}, 301),
    ("fabric_red_plain", "woven_fabric", {"feature_px": 10.0, "warp_color": (0.45, 0.05, 0.04),
                                          "weft_color": (0.55, 0.40, 0.10), "anisotropy": 0.4}, 302),
    ("metal_aluminium", "brushed_metal", {}, 401),
    ("metal_gold_diagonal", "brushed_metal", {"brushing_deg": 35.0, "f0": (1.0, 0.71, 0.29),
                                               "roughness": 0.25}, 402),
    ("tiles_white_grid", "ceramic_tiles", {}, 501),
    ("tiles_green_running", "ceramic_tiles", {"feature_px": 48.0, "bond": "running",
                                              "color": (0.10, 0.30, 0.18), "roughness": 0.1}, 502),
    ("wood_oak", "wood_grain", {}, 601),
    ("wood_walnut_diagonal", "wood_grain", {"grain_deg": 60.0, "feature_px": 18.0, "earlywood": (0.30, 0.17, 0.09),
                                            "latewood": (0.12, 0.06, 0.03), "roughness": 0.3}, 602),
    ("paint_blue", "paint", {}, 701),
    ("paint_ochre_speckled", "paint", {"color": (0.55, 0.35, 0.08), "stroke_deg": -20.0,
                                       "speckle_density": 4e-3, "speckle_color": (0.05, 0.05, 0.05)}, 702),
    # A period of 1/4 (1/5) of the short side, comparable to a 192 px two-shot tile, with a brushed gold foil.
    ("mosaic_gold_scales", "periodic_mosaic", {"pattern": "scales", "period_px": 192.0, "relief": 3.0,
                                               "bevel_px": 6.0, "anisotropy": (0.0, 0.4, 0.0)}, 801),
    ("mosaic_glass_squares", "periodic_mosaic", {
        "pattern": "squares", "period_px": 150.0, "grout_px": 6.0, "relief": 3.0, "bevel_px": 4.0,
        "diffuse": ((0.02, 0.02, 0.02), (0.35, 0.35, 0.34), (0.40, 0.17, 0.02), (0.010, 0.0071, 0.0029)),
        "specular": (0.04, 0.04, 0.045, (1.0, 0.71, 0.29)), "roughness": (0.15, 0.3, 0.2, 0.2)}, 802),
    # Bumps 8 px across at 768 rows (2 px at 192) on a rough, nearly uniform plaster.
    ("plaster_fine_bumps", "bumpy_plastic", {"feature_px": 8.0, "bump_height": 1.0, "octaves": 2,
                                             "color": (0.62, 0.60, 0.56), "color_variation": 0.04,
                                             "roughness": 0.65, "roughness_variation": 0.03, "mottle_scale": 2.0,
                                             "roughness_scale": 1.0}, 901),
)


def standard_benchmark_set(size=(768, 1024)):
    """The benchmark's fixed, seeded materials: two variants of most families, and a rough plaster with fine bumps.

    Parameters
    ----------
    size : (int, int)
        (rows, cols) the maps will be generated at. Pixel lengths are chosen
        for 768 rows (a 192-pixel tile holds a few repetitions) and rescaled by
        ``rows / 768`` with :func:`scale_params` otherwise, so a smaller
        benchmark sees the same texture, downscaled.

    Returns
    -------
    list of BenchmarkCase
        ``(name, material_fn, params, seed)``; make the maps with
        ``material_fn(size, rng=seed, **params)``.
    """
    try:
        rows, cols = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be (rows, cols), got {size!r}") from None
    if rows < 2 or cols < 2:
        raise ValueError(f"size must be at least (2, 2), got {size!r}")
    scale = rows / _REFERENCE_ROWS
    return [BenchmarkCase(name, MATERIALS[family], params if scale == 1 else scale_params(family, params, scale), seed)
            for name, family, params, seed in _BENCHMARK]
