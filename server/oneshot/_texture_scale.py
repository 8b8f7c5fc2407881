"""How large the texture of a flash photo is: its lattice, repeat and correlation length, the shading divided out.

:func:`server.capture.texture_scale` and :func:`server.capture.measure_lattice`
measure a texture from the autocorrelation of its structure image; a flash
photo first needs its shading removed, or the flash's fall-off and a sharp
highlight read as texture. :func:`measure_texture_scale` divides the photo by
the homogeneous fit's rendering and leaves out the highlight, the clipped
pixels and the halo round them; the tile and working size are chosen from
what it measures (:mod:`server.oneshot._tiles`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.capture import CLIP_LEVEL, clear_of_highlight, clipped_mask, measure_lattice, scale_structure, texture_scale
from server.oneshot._homogeneous import _shading
from server.oneshot._working import working_photo

SCALE_SIDE = 512
"""Long side (px) of the copy of the photo whose texture scale is measured."""
PERIOD_STRENGTH = 0.5
"""Least autocorrelation at a repeat for the texture to count as periodic: the synthetic mosaics, weaves and
tiles reach 0.59-1.0; a crack across painted plaster and a printed sign 0.41-0.44."""
HIGHLIGHT_MASK = 0.5
"""The texture scale is measured where the homogeneous fit's lobe is below this fraction of its diffuse level."""
MIN_SCALE_SIDE = 16
"""The texture scale is measured on photos with at least twice this short side (the autocorrelation's least)."""


def measure_texture_scale(photo, camera, material, offset):
    """The texture scale and lattice of a flash photo, lengths in its own pixels.

    Measured on a copy :data:`SCALE_SIDE` px on the long side, shading-corrected:
    divided by the homogeneous fit's rendering, with the highlight (where the
    fitted lobe exceeds both :data:`HIGHLIGHT_MASK` of the diffuse level and a
    tenth of its own peak, so that a metal, all lobe, keeps its tails) and
    clipped pixels with the halo round them
    (:func:`server.capture.clear_of_highlight`) left out, so neither the flash's
    fall-off nor a sharp highlight reads as texture. Where that leaves under a quarter of the
    frame, every pixel is used. The structure image is its log luminance less a local mean an
    eighth of the long side wide (:func:`server.capture.scale_structure`),
    which keeps repeats up to about a third of the frame. A repeat counts when
    the autocorrelation there reaches :data:`PERIOD_STRENGTH`. The lattice
    (:func:`server.capture.measure_lattice`) is measured on the same structure
    and pixels, and where none is found there, on the structure of the copy
    itself with only the clipped pixels and their halo left out: dividing by
    the isotropic homogeneous fit's shading can leave bright and dark rows of a
    foil's glint that hide its lattice, which the structure image's own local
    mean does not.

    Parameters
    ----------
    photo : (H, W, 3) ndarray
        Linear flash photo.
    camera : Camera
        Its camera.
    material : SVBRDF
        The 1 x 1 homogeneous fit (:func:`~server.oneshot._homogeneous.homogeneous_fit`).
    offset : (float, float)
        Its mirror-point offset.

    Returns
    -------
    scale : server.capture.TextureScale
    lattice : server.capture.Lattice or None
        The 2-D lattice (:func:`server.capture.measure_lattice`), None when the texture is not periodic.
    """
    small, cam, factor = working_photo(photo, camera, SCALE_SIDE)
    lobe, diffuse = _shading(material, cam, offset, small.shape[:2])
    corrected = small / np.maximum(lobe + diffuse, 1e-6)
    strength = lobe.sum(-1)
    clear = ~clipped_mask(small, CLIP_LEVEL, axis=-1) & clear_of_highlight(small)
    valid = (((strength < HIGHLIGHT_MASK * diffuse.sum(-1)) | (strength < HIGHLIGHT_MASK * 0.2 * strength.max()))
             & clear)
    if valid.mean() < 0.25:                 # a highlight over most of the frame: measure everywhere
        valid = np.ones(valid.shape, bool)
    structure = scale_structure(corrected)
    scale = texture_scale(structure, valid, min_strength=PERIOD_STRENGTH)
    lattice = measure_lattice(structure, valid)
    if lattice is None:
        lattice = measure_lattice(scale_structure(small), clear if clear.mean() >= 0.25 else None)
    scale = dataclasses.replace(scale, **{name: None if getattr(scale, name) is None else getattr(scale, name) / factor
                                          for name in ("period_px", "period_rows_px", "period_cols_px",
                                                       "correlation_px")})
    return scale, None if lattice is None else lattice.scaled(1.0 / factor)
