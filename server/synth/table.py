"""A sample lying on a table: the scene of a hand-held capture of a swatch.

A user photographs a swatch (a 10 to 20 cm sample) on a desk from 20 to 40 cm:
each photo shows the sample and some of the table around it. The table is
what a marker-free registration of a periodic or glossy sample leans on
(grain and mottling seen alike from every side), and the sample's edges.
:func:`on_table` lays a material's square in the middle of a table top
``scale`` times its side: a matte, mottled, fibrous surface (a painted or
paper-covered desk: diffuse RGB from two octaves of fractal noise, F0 0.04,
roughness 0.7, flat). The composite is one SVBRDF; :func:`sample_window`
says where the sample is in it, and :func:`sample_truth` cuts a hand-held
capture of the scene down to the sample: its truth, homographies and
held-out shots are the sample's, the photos stay what the phone saw.

Examples
--------
>>> from server.synth import MATERIALS
>>> scene = on_table(MATERIALS["paint"]((32, 32), rng=0), scale=3, rng=0)
>>> scene.shape, sample_window(scene.shape, 32)
((96, 96), (slice(32, 64, None), slice(32, 64, None)))
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.material.svbrdf import SVBRDF
from server.synth._noise import as_generator, fbm_noise

__all__ = ["on_table", "sample_window", "sample_truth", "TABLE_COLOUR"]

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


def sample_truth(capture, side):
    """A :class:`~server.synth.HandheldCapture` of a scene made by :func:`on_table`, with the sample as its truth.

    The truth maps become the (side, side) sample, each homography (truth
    texel to photo pixel) is composed with the shift of the sample's window,
    the held-out renders are cropped to it; the sample's texels keep their
    world positions (the window is centred, so ``texel_size`` is unchanged
    and the truth square is ``side`` texels wide). The photos are unchanged.

    Parameters
    ----------
    capture : HandheldCapture
        A capture of ``on_table(sample)``.
    side : int
        The sample's side (texels).

    Returns
    -------
    HandheldCapture
    """
    rows, cols = sample_window(capture.material.shape, side)
    shift = np.array([[1.0, 0.0, cols.start], [0.0, 1.0, rows.start], [0.0, 0.0, 1.0]])

    def moved(homography):
        h = np.asarray(homography, np.float64) @ shift
        return h / h[2, 2]

    shots = tuple(dataclasses.replace(shot, homography=moved(shot.homography)) for shot in capture.shots)
    guide = None if capture.guide is None else dataclasses.replace(capture.guide,
                                                                  homography=moved(capture.guide.homography))
    heldout = [dataclasses.replace(shot, image=shot.image[rows, cols]) for shot in capture.heldout]
    material = capture.material
    crop = SVBRDF(diffuse=material.diffuse[rows, cols], specular=material.specular[rows, cols],
                  roughness=material.roughness[rows, cols], normal=material.normal[rows, cols],
                  anisotropy=None if material.anisotropy is None else material.anisotropy[rows, cols],
                  anisotropy_rotation=None if material.anisotropy_rotation is None
                  else material.anisotropy_rotation[rows, cols], model=material.model, metadata=material.metadata)
    return dataclasses.replace(capture, material=crop, shots=shots, guide=guide, heldout=heldout)
