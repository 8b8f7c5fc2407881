"""A sample lying on a table: the scene of a hand-held capture of a swatch.

A user photographs a swatch (a 10 to 20 cm sample) on a desk from 20 to 40 cm:
each photo shows the sample and some of the table around it. The table is
what a marker-free registration of a periodic or glossy sample leans on
(grain and mottling seen alike from every side), and the sample's edges.
:func:`on_table` lays a material's square in the middle of a table top
``scale`` times its side: a matte, mottled, fibrous surface (a painted or
paper-covered desk: diffuse RGB from two octaves of fractal noise, F0 0.04,
roughness 0.7, flat). The composite is one SVBRDF; :func:`sample_window`
says where the sample is in it.

Examples
--------
>>> from server.synth import MATERIALS
>>> scene = on_table(MATERIALS["paint"]((32, 32), rng=0), scale=3, rng=0)
>>> scene.shape, sample_window(scene.shape, 32)
((96, 96), (slice(32, 64, None), slice(32, 64, None)))
"""

from __future__ import annotations

import numpy as np

from server.material.svbrdf import SVBRDF
from server.synth._noise import as_generator, fbm_noise

__all__ = ["on_table", "sample_window", "TABLE_COLOUR"]

TABLE_COLOUR = (0.42, 0.36, 0.29)
"""Mean linear diffuse albedo of the table (a light brown)."""
TABLE_ROUGHNESS = 0.7
TABLE_F0 = 0.04


def sample_window(shape, side):
    """(rows, cols) slices of the ``side`` x ``side`` sample in the middle of a scene of ``shape``."""
    top, left = (shape[0] - side) // 2, (shape[1] - side) // 2
    return slice(top, top + side), slice(left, left + side)


def on_table(sample, *, scale=4, rng=None):
    """The square ``sample`` in the middle of a table top ``scale`` times its side (module docstring).

    Parameters
    ----------
    sample : SVBRDF
        A square (S, S) material.
    scale : int
        Side of the scene in sample sides, >= 1.
    rng : Generator or int, optional
        Drives the table's texture.

    Returns
    -------
    SVBRDF
        (scale S, scale S) maps: the table, the sample at :func:`sample_window`;
        ``metadata`` is the sample's plus ``"table_scale"``.
    """
    side = sample.shape[0]
    if sample.shape != (side, side):
        raise ValueError(f"the sample must be square, got {sample.shape}")
    if int(scale) < 1:
        raise ValueError(f"scale must be >= 1, got {scale!r}")
    rng = as_generator(rng)
    shape = (int(scale) * side, int(scale) * side)
    mottle = fbm_noise(shape, max(8.0, side / 3.0), rng, octaves=3)
    fibre = fbm_noise(shape, 6.0, rng, octaves=2)
    tint = np.stack([fbm_noise(shape, side / 2.0, rng, octaves=2) for _ in range(3)], axis=-1)
    diffuse = np.asarray(TABLE_COLOUR) * np.exp(0.25 * mottle + 0.12 * fibre)[..., None] * np.exp(0.05 * tint)
    window = sample_window(shape, side)
    maps = {"diffuse": np.clip(diffuse, 0.0, 1.0), "specular": np.full(shape + (3,), TABLE_F0),
            "roughness": np.full(shape, TABLE_ROUGHNESS), "normal": np.zeros(shape + (3,))}
    maps["normal"][..., 2] = 1.0
    for name in maps:
        maps[name][window] = getattr(sample, name)
    anisotropy = rotation = None
    if sample.is_anisotropic:
        anisotropy, rotation = np.zeros(shape), np.zeros(shape)
        anisotropy[window], rotation[window] = sample.anisotropy, sample.anisotropy_rotation
    return SVBRDF(**maps, anisotropy=anisotropy, anisotropy_rotation=rotation, model=sample.model,
                  metadata={**sample.metadata, "table_scale": int(scale)})
