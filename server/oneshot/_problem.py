"""From a flash photo to the fitting problem: working image, homogeneous fit, tiles and input checks.

:func:`build_problem` sets up the fit, in this order:

1. the working image (:mod:`~server.oneshot._working`): the photo reduced to
   ``working_side``; the input checks of :mod:`~server.oneshot._checks` run
   as soon as they can, first whether the photo shows a flash highlight at all;
2. the homogeneous fit (:mod:`~server.oneshot._homogeneous`): one constant
   material and the mirror point of the flash, fitted to a small copy of the
   photo, grey or with a coloured specular where the highlight is coloured
   like a metal's (:mod:`~server.oneshot._specular_colour`);
3. the tile and working size from the texture's lattice or scale, measured on
   the photo with the homogeneous fit's shading divided out
   (:mod:`~server.oneshot._texture_scale`): whole lattice cells
   (:func:`~server.oneshot._tiles.lattice_scale`) for a periodic texture,
   else a few repeats or correlation lengths (:func:`~server.oneshot._tiles.choose_scale`);
4. the tiles placed around the highlight (:func:`~server.oneshot._tiles.place_tiles`),
   fewer or smaller where the photo holds too few;
5. the homogeneous fit lit over the mirror point
   (:func:`~server.oneshot._homogeneous.flash_lighting`), and the tiles'
   stationarity of the photo over its shading (:func:`server.capture.stationarity_map`,
   the measure every method warns with);
6. the photo's materials and the start tile cut from it
   (:func:`~server.oneshot._start_tile.start_tile`): a metal found among them
   makes an automatic specular colour RGB.

Geometry (docs/conventions.md): the camera looks straight down from
``(0, 0, 1)``; the fit is lit from ``eye = light = (ox, oy, 1)``, the
head-on model moved over the highlight, and every tile keeps its own window
of surface points, so each one sees the near-field directions and
``1 / r**2`` fall-off of its place in the photo.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.material import SVBRDF, Camera, PointLight, render
from server.capture import stationarity_issue, stationarity_map
from server.oneshot._anisotropy import choose_anisotropy
from server.oneshot._checks import (MIN_TILES, _too_small, check_clipped, check_highlight, check_off_centre,
                                    check_tile_count, highlight_contrast)
from server.oneshot._homogeneous import _spread, flash_lighting, homogeneous_fit
from server.oneshot._specular_colour import SPECULAR_CHOICES, SpecularChoice, choose_specular, highlight_colour
from server.oneshot._start_tile import MaterialChoice, start_tile
from server.oneshot._texture_scale import MIN_SCALE_SIDE, measure_texture_scale
from server.oneshot._tiles import MIN_TILE, _smaller_tile, choose_scale, lattice_scale, place_tiles
from server.oneshot._working import WORKING_SIDE, _offset_pixel, _pixel_offset, working_photo


@dataclasses.dataclass(frozen=True)
class Problem:
    """The fitting problem at the working resolution.

    Attributes
    ----------
    photo : (H, W, 3) float32 ndarray
        The working flash photo, linear RGB.
    camera : Camera
        The camera of the working photo.
    eye : (3,) float32 ndarray
        Viewer position: the camera moved over the fitted mirror point.
    light : PointLight
        The flash at ``eye`` with the chosen intensity.
    tile : int
        Tile side in pixels.
    origins : (K, 2) int ndarray
        (row, col) of each tile's top-left pixel, nearest to the highlight first.
    highlight : (float, float)
        (row, col) pixel of the fitted mirror point.
    homogeneous : SVBRDF
        The 1 x 1 homogeneous fit (at the chosen light intensity); anisotropic where the
        ``"anisotropy"`` choice is.
    scale : float
        Working size over the photo's size.
    contrast : float
        log(peak / median) of the blurred luminance.
    stationarity : float
        The share of the photo over its shading in tiles unlike the rest
        (:func:`server.capture.stationarity_map`; 0 when every tile looks alike).
    warnings : list of dict
        :class:`server.capture.Issue` dicts.
    specular : {"grey", "rgb"}
        The specular colour the fit uses.
    start : SVBRDF or None
        The tile the fit starts from (:func:`~server.oneshot._start_tile.start_tile`).
    materials : MaterialChoice or None
        The photo's materials, their metalness, and where the start was cut.
    choices : dict
        Why the tile, working size and specular colour are what they are:
        ``"scale"`` (:meth:`~server.oneshot._tiles.ScaleChoice.as_dict`), ``"specular"``
        (:meth:`~server.oneshot._specular_colour.SpecularChoice.as_dict`) and ``"texture_scale"`` (the
        measured :class:`server.capture.TextureScale` as a dict, None when
        not measured), ``"lattice"`` (the :class:`server.capture.Lattice`
        as a dict in pixels of the input photo, None when not periodic) and ``"anisotropy"``
        (:meth:`~server.oneshot._anisotropy.AnisotropyChoice.as_dict`).
    """

    photo: np.ndarray
    camera: Camera
    eye: np.ndarray
    light: PointLight
    tile: int
    origins: np.ndarray
    highlight: tuple
    homogeneous: SVBRDF
    scale: float
    contrast: float
    stationarity: float
    warnings: list
    specular: str = "grey"
    choices: dict = dataclasses.field(default_factory=dict)
    start: SVBRDF | None = None
    materials: MaterialChoice | None = None

    def window(self, k):
        """(rows, cols) slices of tile ``k``."""
        r, c = (int(v) for v in self.origins[k])
        return slice(r, r + self.tile), slice(c, c + self.tile)

    def photo_tiles(self):
        """(K, S, S, 3) float32: the photo's tiles."""
        return np.stack([self.photo[self.window(k)] for k in range(len(self.origins))])

    def tile_points(self):
        """(K, S, S, 3) float32: the surface points of every tile's window."""
        return np.stack([self.camera.surface_points(*self.window(k)) for k in range(len(self.origins))])


def build_problem(photo, camera, *, tile=None, n_tiles, spacing, working_side=None, model, highlight,
                  specular="auto", step=32, anisotropic="off"):
    """Set up the fit: the steps of the module docstring, in order.

    Parameters
    ----------
    photo : (H, W, 3) float ndarray
        Linear flash photo.
    camera : Camera
        Its camera.
    tile : int, optional
        Tile side at the working resolution, pixels; None: from the texture's
        scale (:func:`~server.oneshot._tiles.choose_scale`).
    n_tiles : int
        Tiles wanted.
    spacing : float
        Smallest distance between tile centres, in tiles.
    working_side : int, optional
        Long side of the working image; None: :data:`~server.oneshot._working.WORKING_SIDE`,
        or smaller for a large pattern (:func:`~server.oneshot._tiles.choose_scale`).
    model : str
        BRDF model.
    specular : {"auto", "grey", "rgb"}
        The specular colour; "auto" decides from the photo
        (:func:`~server.oneshot._specular_colour.choose_specular`).
    step : int
        An automatic tile is a multiple of this.
    anisotropic : {"off", "auto", "on"}
        The lobe: isotropic, decided from the photo's highlight, or anisotropic
        (:func:`~server.oneshot._anisotropy.choose_anisotropy`); an anisotropic
        choice makes ``homogeneous`` anisotropic.
    highlight : {"fit", "centre"} or (float, float)
        Where the mirror point is: fitted, the camera's foot, or a (row, col)
        pixel of the photo.

    Returns
    -------
    Problem

    Raises
    ------
    NoHighlight, OverExposed, ImageTooSmall
        The input checks' errors (:mod:`server.oneshot._checks`).
    ValueError
        For a ``specular`` or ``highlight`` that is not one of the choices.
    """
    if specular not in SPECULAR_CHOICES:
        raise ValueError(f"specular must be one of {SPECULAR_CHOICES} (got {specular!r})")
    if isinstance(highlight, str) and highlight not in ("fit", "centre"):
        raise ValueError(f"highlight must be 'fit', 'centre' or a (row, col) pixel (got {highlight!r})")
    first_side = working_side or WORKING_SIDE
    preview = working_photo(photo, camera, first_side)          # (image, camera, scale), reused when kept
    if tile is not None and min(preview[0].shape[:2]) < tile:
        raise _too_small(preview[0].shape, tile)
    contrast = highlight_contrast(preview[0])
    highlight_warnings = check_highlight(contrast)               # NoHighlight before any fitting

    material, offset, cost = homogeneous_fit(photo, camera, model=model, fit_offset=highlight == "fit")
    if not isinstance(highlight, str):
        offset = _pixel_offset(highlight, camera)
    grey_fit = (material, offset)
    if specular == "grey":
        specular_choice = SpecularChoice("grey", "given", tuple(material.specular[0, 0].tolist()))
    else:
        coloured, coloured_offset, coloured_cost = homogeneous_fit(photo, camera, model=model,
                                                                   fit_offset=highlight == "fit", specular="rgb")
        if specular == "rgb":
            specular_choice = SpecularChoice("rgb", "given", tuple(coloured.specular[0, 0].tolist()))
        else:
            specular_choice = choose_specular(material, cost, coloured, coloured_cost,
                                              highlight_colour(photo, camera, material, offset))
        if specular_choice.mode == "rgb":
            material = coloured
            offset = coloured_offset if isinstance(highlight, str) else offset
    material, anisotropy_choice = choose_anisotropy(photo, camera, material, offset, model=model, mode=anisotropic)
    measured, lattice = ((None, None) if (tile is not None and working_side is not None)
                         or min(photo.shape[:2]) < 2 * MIN_SCALE_SIDE
                         else measure_texture_scale(photo, camera, *grey_fit))
    scale_choice = (lattice_scale(photo.shape[:2], lattice, step=step)
                    if lattice is not None and tile is None and working_side is None else None)
    if scale_choice is None:
        scale_choice = choose_scale(photo.shape[:2], measured, tile=tile, working_side=working_side, step=step)
    enlarged = tile is None and scale_choice.tile > MIN_TILE     # fewer tiles fit, by choice
    whole_cells = scale_choice.cells is not None                 # a smaller tile would cut the lattice's cells
    tile = scale_choice.tile
    image, cam, scale = (preview if scale_choice.working_side == first_side
                         else working_photo(photo, camera, scale_choice.working_side))
    rows, cols = image.shape[:2]
    if min(rows, cols) < tile:
        raise _too_small(image.shape, tile)
    warnings = ([] if scale_choice.warning is None else [scale_choice.warning]) + highlight_warnings
    centre = _offset_pixel(offset, cam)
    warnings += check_off_centre(centre, cam)

    def placed(side):
        origins = place_tiles((rows, cols), side, centre, n_tiles, spacing)
        return origins if len(origins) >= n_tiles else place_tiles((rows, cols), side, centre, n_tiles, spacing / 2)

    origins = placed(tile)
    while enlarged and not whole_cells and len(origins) < MIN_TILES and tile - step >= MIN_TILE:
        tile -= step
        origins = placed(tile)
    if tile != scale_choice.tile:
        scale_choice = _smaller_tile(scale_choice, tile, scale)
        warnings = [w for w in warnings if w["code"] != "pattern_too_large"] + [scale_choice.warning] * bool(
            scale_choice.warning)
    warnings += check_tile_count(origins, n_tiles, tile, (rows, cols), enlarged=enlarged)
    warnings += check_clipped(image, origins, tile)

    material, eye, light = flash_lighting(material, offset, cam.distance)
    shading = render(_spread(material, (rows, cols)), cam.surface_points(), eye, light)
    albedo = image / np.maximum(shading, 1e-6) * material.diffuse[0, 0]
    stationarity = stationarity_map(albedo, int(tile))
    unlike = stationarity_issue(stationarity, photo="flash")
    warnings += [] if unlike is None else [unlike.as_dict()]

    grey_f0 = float(grey_fit[0].specular.mean()) / float(light.intensity[0])
    start, materials = start_tile(image, cam, material, grey_f0, eye, light, tile, centre,
                                  whole_cells=whole_cells and tile == scale_choice.tile)
    if specular == "auto" and materials.has_metal and specular_choice.mode == "grey":
        specular_choice = dataclasses.replace(
            specular_choice, mode="rgb", reason="a material of the photo is a metal (its highlight is coloured "
            "like its own hue, which no albedo plus a white lobe explains): " + specular_choice.reason)

    return Problem(photo=image, camera=cam, eye=eye, light=light, tile=int(tile), origins=origins,
                   highlight=(float(centre[0]), float(centre[1])), homogeneous=material, scale=float(scale),
                   contrast=float(contrast), stationarity=stationarity.fraction, warnings=warnings,
                   specular=specular_choice.mode, start=start, materials=materials,
                   choices={"scale": scale_choice.as_dict(), "specular": specular_choice.as_dict(),
                            "texture_scale": None if measured is None else measured.as_dict(),
                            "lattice": None if lattice is None else lattice.as_dict(),
                            "anisotropy": anisotropy_choice.as_dict()})
