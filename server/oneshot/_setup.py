"""From a flash photo to the fitting problem: working image, lighting, highlight, tiles, input checks.

Geometry (docs/conventions.md): the camera looks straight down from
``(0, 0, 1)``; a pixel's surface point is ``camera.surface_points()``. A
hand-held phone is never exactly head-on, and the flash sits beside the lens,
so the highlight (the mirror point of the co-located flash and eye) is seldom
at the photo's centre. The set-up fits one *homogeneous* material under the
flash to a 32-pixel copy of the photo (constant diffuse RGB, grey specular,
roughness, and the world offset ``(ox, oy)`` of the mirror point, within 40%
of the half-width and half-height; residuals of the tone-mapped radiance of
:mod:`server.oneshot._data`, robust loss), and then lights the fit from
``eye = light = (ox, oy, 1)``: the head-on model moved over the highlight.
Where the fitted highlight is weaker than a quarter of the diffuse level it
cannot locate the mirror point, and the camera's foot is used. Every tile keeps its own window of surface points
(``camera.surface_points(rows, cols)``), so each one sees the near-field
directions and ``1 / r**2`` fall-off of its place in the photo.

Scale (issue #13): the texture's repeat and correlation length are measured
on a 512-px copy of the photo (:func:`measure_texture_scale`,
:func:`server.capture.texture_scale`), and :func:`choose_scale` sizes the
tile to hold two repeats and four correlation lengths, 64 to 128 px at the
256-px working size, shrinking the working image for larger patterns and
warning ``pattern_too_large`` where even that cannot hold two repeats. A
tile that holds one repeat gets filled with smaller copies of the pattern.

Specular colour (issue #13): the fit uses a grey specular unless the
highlight is coloured like a metal's (:func:`highlight_colour`,
:func:`choose_specular`); the manifest says which and why.

Tiles (the thesis, 6.3.2: "15 tiles scattered around the specular
highlight"): candidate centres on a fine grid are taken in order of distance
from the highlight and kept when at least ``spacing * tile`` pixels from every
tile kept so far, until ``n_tiles`` are placed.

Checks, each with a message the user can act on:

=====================  =========  ==========================================================
finding                severity   measure
=====================  =========  ==========================================================
no highlight           error      log(peak / median) of the blurred luminance < 0.05
weak highlight         warning    the same < 0.25
clipped highlight      error      > 30% of the tile at the highlight saturated (>= 0.98)
clipped highlight      warning    > 2% of the tiles' pixels saturated
too small              error      fewer than ``MIN_TILES`` tiles fit, or the photo is
                                  smaller than one tile
few tiles              warning    fewer than ``n_tiles`` fit at the spacing (spacing halved)
highlight off centre   warning    mirror point farther than 35% of the half-diagonal
not stationary         warning    :func:`stationarity_measure` (relative spread of the
                                  descriptor's Gram matrices) of the tiles of the photo over
                                  the homogeneous fit's shading > 0.22
=====================  =========  ==========================================================

The stationarity warning level is calibrated on synthetic 256 x 256 flash
photos (45 degree field of view, the default 15 tiles of 64 pixels), not on
real ones. Stationary: 36 captures of 12 of the 14 benchmark materials of
:mod:`server.synth` (each clean, degraded, and degraded with another seed
and an offset flash; the two metals aside, see below). The measure stays at
or below 0.195 (median 0.085; fabrics 0.01-0.02; the bumpiest materials,
black leather, paint and plastic, 0.16-0.195, partly because their bumps are
lit from a different side in every tile). Non-stationary: two materials side
by side, a large printed disk, triangle or ring, a carved (grooved and
darkened) star, ring or disk on each material, and the rig's printed label,
tape, foil and mix: 32 of 46 are above 0.22 (median 0.27; the misses are
shapes and halves on the fabrics, ceramic tiles and wood grain, regular
textures whose tiles stay alike once the per-tile mean and contrast are
normalised away). The level is 13% above the stationary maximum, about four
times the spread of that maximum over the three captures of one material.
Brushed aluminium (0.27-0.34) is left out of the stationary set and warns:
its highlight is a streak that the isotropic fit can neither correct nor
reproduce, so its tiles do differ (polished gold is rejected as
overexposed).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from server.capture import (CLIP_LEVEL, HIGHLIGHT_SIGMA, PATTERN_TOO_LARGE, TILE_CORRELATIONS, TILE_REPEATS,
                            CaptureError, ImageTooSmall, Issue, OverExposed, clipped_mask, find_highlight, luminance,
                            off_centre_distance, scale_structure, texture_scale)
from server.material import SVBRDF, Camera, PointLight, render
from server.material.microfacet import roughness_from_logit, roughness_logit
from server.oneshot._data import TileTransform, tone

MIN_TILES = 4
"""Fewest tiles a fit runs with."""

NO_HIGHLIGHT_CONTRAST = 0.05
WEAK_HIGHLIGHT_CONTRAST = 0.25
CLIPPED_TILE_ERROR = 0.30
CLIPPED_WARNING = 0.02
OFF_CENTRE_WARNING = 0.35
STATIONARITY_WARNING = 0.22
"""Warning level of :func:`stationarity_measure`, calibrated on synthetic photos (module docstring)."""
INITIAL_FIT_SIDE = 32
PULL = 0.05
"""Weak pull of the homogeneous fit's log specular toward log 0.04 and roughness toward 0.4 (per residual)."""
MIN_LOBE_RATIO = 0.25
"""A fitted highlight weaker than this times the diffuse level does not locate the mirror point: use the centre."""
OFFSET_BOUND = 0.4
"""The fitted mirror point stays within this fraction of the half-width and half-height of the photo."""
ALBEDO_TARGET = 0.5
"""The light intensity is chosen so that the brightest albedo of the homogeneous fit is this."""
SPECULAR_CHOICES = ("auto", "grey", "rgb")
"""Values of the ``specular`` option: decided from the photo (:func:`choose_specular`), or given."""
WORKING_SIDE = 256
"""Default long side of the working image (px)."""
SCALE_SIDE = 512
"""Long side (px) of the copy of the photo whose texture scale is measured."""
MIN_TILE = 64
"""Smallest automatic tile (px at the working size): VGG's deeper layers need that much context."""
MAX_TILE = 128
"""Largest automatic tile (px at the working size): the descriptor's cost grows with its area."""
REPEATS = TILE_REPEATS
"""An automatic tile holds this many repeats of a periodic texture, and ``TILE_CORRELATIONS`` correlation lengths."""
MAX_TILE_FRACTION = 0.75
"""An automatic tile is at most this fraction of the working image's short side."""
METAL_SATURATION = 0.3
"""A coloured specular is chosen when the highlight's colour, or the RGB homogeneous fit's F0, is this saturated."""
METAL_COST_RATIO = 0.9
"""... and explains the photo this much better (cost over the grey fit's)."""
PERIOD_STRENGTH = 0.5
"""Least autocorrelation at a repeat for the texture to count as periodic: the synthetic mosaics, weaves and
tiles reach 0.59-1.0; a crack across painted plaster and a printed sign 0.41-0.44."""
HIGHLIGHT_MASK = 0.5
"""The texture scale is measured where the homogeneous fit's lobe is below this fraction of its diffuse level."""
METAL_RESIDUAL = 0.05
"""A highlight whose colour departs this much from white plus the diffuse colour is a metal's ..."""
METAL_HIGHLIGHT = 0.5
"""... when what it adds is at least this fraction of the diffuse level there (it is measured, not a residue)."""
METAL_DOMINANT = 4.0
"""A coloured highlight (saturation at least :data:`METAL_DOMINANT_SATURATION`) this many times the diffuse
level is a metal's: a dielectric's that strong is white (black leather, aluminium-like lacquers: below 0.02)."""
METAL_DOMINANT_SATURATION = 0.15
"""Least saturation of a highlight :data:`METAL_DOMINANT` times the diffuse level for it to be a metal's."""
MIN_SCALE_SIDE = 16
"""The texture scale is measured on photos with at least twice this short side (the autocorrelation's least)."""


class NoHighlight(CaptureError):
    """The flash photo shows no flash highlight: it looks evenly lit."""

    code = "no_highlight"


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
        The 1 x 1 homogeneous fit (at the chosen light intensity).
    scale : float
        Working size over the photo's size.
    contrast : float
        log(peak / median) of the blurred luminance.
    stationarity : float
        :func:`stationarity_measure` of the tiles (0 when every tile has the same statistics).
    warnings : list of dict
        :class:`server.capture.Issue` dicts.
    specular : {"grey", "rgb"}
        The specular colour the fit uses.
    choices : dict
        Why the tile, working size and specular colour are what they are:
        ``"scale"`` (:meth:`ScaleChoice.as_dict`), ``"specular"``
        (:meth:`SpecularChoice.as_dict`) and ``"texture_scale"`` (the
        measured :class:`server.capture.TextureScale` as a dict, None when
        not measured).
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


def _warning(code, message, value=None, threshold=None):
    return Issue(code, "warning", message, None if value is None else float(value),
                 None if threshold is None else float(threshold), "flash").as_dict()


def working_photo(photo, camera, working_side):
    """The photo area-averaged so that its long side is at most ``working_side``; returns (image, camera, scale)."""
    rows, cols = photo.shape[:2]
    scale = min(1.0, working_side / max(rows, cols))
    if scale >= 1.0:
        return np.ascontiguousarray(photo, np.float32), camera, 1.0
    size = (max(1, round(cols * scale)), max(1, round(rows * scale)))
    small = cv2.resize(np.asarray(photo, np.float32), size, interpolation=cv2.INTER_AREA)
    scale = size[0] / cols
    return small, Camera(size[0], size[1], camera.focal_px * scale, camera.distance), scale


def highlight_contrast(photo):
    """log(peak / median) of the luminance blurred by 5% of the long side: 0 for an evenly lit photo.

    :func:`server.capture.find_highlight` with its default sigma, :data:`server.capture.HIGHLIGHT_SIGMA`.
    """
    return find_highlight(luminance(photo), sigma=HIGHLIGHT_SIGMA).contrast


def homogeneous_fit(photo, camera, *, model, fit_offset=True, specular="grey"):
    """Fit one constant material and the mirror-point offset under the flash to a small copy of the photo.

    Parameters
    ----------
    photo : (H, W, 3) ndarray
        Linear flash photo.
    camera : Camera
        Its camera.
    model : str
        BRDF model name.
    fit_offset : bool
        Fit the world offset of the mirror point (else it stays at the camera's foot).
    specular : {"grey", "rgb"}
        One specular albedo for all channels, or one per channel (a coloured metal).

    Returns
    -------
    material : SVBRDF
        1 x 1 maps at unit light intensity.
    offset : (float, float)
        World (x, y) of the mirror point.
    cost : float
        The fit's robust cost (comparable between ``specular`` settings: same
        residuals, same prior on the mean log specular).
    """
    from scipy.optimize import least_squares

    small, cam, _ = working_photo(photo, camera, INITIAL_FIT_SIDE)
    points = cam.surface_points()
    target = tone(small.astype(np.float64))
    clipped = clipped_mask(small, CLIP_LEVEL)
    half = np.array([(cam.width - 1) / 2.0, (cam.height - 1) / 2.0]) / cam.focal_px
    bound = OFFSET_BOUND * half if fit_offset else np.full(2, 1e-9)
    shape = small.shape[:2]
    n_spec = 3 if specular == "rgb" else 1

    def material(p):
        spec = np.exp(p[3:3 + n_spec])
        return SVBRDF.constant(shape, diffuse=np.exp(p[:3]), specular=spec if n_spec == 3 else float(spec[0]),
                               roughness=float(roughness_from_logit(p[3 + n_spec])), model=model)

    def radiance(p):
        eye = np.array([p[-2], p[-1], cam.distance])
        return render(material(p), points, eye, PointLight(tuple(eye)), dtype=np.float64)

    def residual(p):
        r = tone(radiance(p)) - target
        r = np.where(clipped, np.minimum(r, 0.0), r).ravel()
        pulled = np.array([p[3:3 + n_spec].mean(), p[3 + n_spec]])
        return np.concatenate([r, PULL * np.sqrt(r.size) * (pulled - p_prior)])

    level = np.median(small.reshape(-1, 3), axis=0) * np.pi
    p_prior = np.array([np.log(0.04), roughness_logit(0.4)])
    best = None
    for roughness in (0.15, 0.45):
        p0 = np.concatenate([np.log(np.clip(level, 2e-3, 1e3)), np.full(n_spec, np.log(0.04)),
                             [roughness_logit(roughness)], [0.0, 0.0]])
        lower = np.concatenate([np.full(3 + n_spec, np.log(1e-3)), [roughness_logit(0.06)], -bound])
        upper = np.concatenate([np.full(3 + n_spec, np.log(1e3)), [roughness_logit(0.7)], bound])
        fit = least_squares(residual, p0, bounds=(lower, upper), loss="soft_l1", f_scale=0.05,
                            diff_step=1e-4, max_nfev=30 + 10 * n_spec, tr_solver="lsmr",
                            x_scale=np.r_[np.ones(4 + n_spec), 0.05, 0.05])
        if best is None or fit.cost < best.cost:
            best = fit
    p = best.x
    fitted = material(p).crop(slice(0, 1), slice(0, 1))
    if fit_offset:
        eye = np.array([p[-2], p[-1], cam.distance])
        here = np.array([[[p[-2], p[-1], 0.0]]])
        lobe = render(fitted.replace(diffuse=np.zeros_like(fitted.diffuse)), here, eye, PointLight(tuple(eye)))
        diffuse = render(fitted.replace(specular=np.zeros_like(fitted.specular)), here, eye, PointLight(tuple(eye)))
        if float(lobe.mean()) < MIN_LOBE_RATIO * float(diffuse.mean()):
            return homogeneous_fit(photo, camera, model=model, fit_offset=False, specular=specular)
    return fitted, (float(p[-2]), float(p[-1])), float(best.cost)


@dataclasses.dataclass(frozen=True)
class SpecularChoice:
    """Grey or coloured specular albedo, decided from the photo (:func:`choose_specular`).

    Attributes
    ----------
    mode : {"grey", "rgb"}
    reason : str
        One sentence for the manifest.
    f0_rgb : (float, float, float)
        F0 of the coloured homogeneous fit.
    saturation : float
        ``1 - min / max`` of ``f0_rgb``: 0 for a grey highlight.
    cost_ratio : float
        Cost of the coloured homogeneous fit over the grey one (below 1: it explains the photo better).
    highlight_rgb : (float, float, float)
        Colour the highlight adds (:func:`highlight_colour`), largest channel 1.
    highlight_saturation, highlight_strength : float
        Its ``1 - min/max``, and its luminance over the diffuse level there.

    The measured fields are None when the mode was given, not decided.
    """

    mode: str
    reason: str
    f0_rgb: tuple
    saturation: float | None = None
    cost_ratio: float | None = None
    highlight_rgb: tuple | None = None
    highlight_saturation: float | None = None
    highlight_strength: float | None = None

    def as_dict(self):
        """JSON-ready description."""
        return dataclasses.asdict(self)


def highlight_colour(photo, camera, material, offset):
    """The colour of what the highlight adds to the photo, beyond the homogeneous fit's diffuse shading.

    On a copy :data:`INITIAL_FIT_SIDE` px wide, over the unclipped pixels
    where the fitted lobe is at least 5% of its peak: the photo less the
    fit's diffuse rendering, summed. A dielectric adds the light's (white)
    colour, plus some of its diffuse colour where the constant fit is off; a
    metal adds its own colour; a mosaic with a metal foil mostly the foil's,
    whose lobe is many times a dielectric's.

    Returns
    -------
    rgb : (3,) ndarray
        The excess, divided by its largest channel (zeros when there is none).
    strength : float
        The excess's luminance over the diffuse rendering's there.
    """
    small, cam, _ = working_photo(photo, camera, INITIAL_FIT_SIDE)
    lobe, diffuse = _shading(material, cam, offset, small.shape[:2])
    lobe = lobe.sum(-1)
    core = (lobe >= 0.05 * lobe.max()) & ~clipped_mask(small, CLIP_LEVEL, axis=-1)
    if not core.any():
        return np.zeros(3), 0.0
    excess = np.maximum((small[core] - diffuse[core]).sum(axis=0), 0.0)
    rgb = excess / max(float(excess.max()), 1e-12)
    return rgb, float(luminance(excess[None, None])[0, 0] / max(float(luminance(diffuse[core][None]).sum()), 1e-12))


def choose_specular(grey, grey_cost, coloured, coloured_cost, highlight):
    """Grey or RGB specular: RGB where the photo's highlight is coloured, as a metal's is.

    A dielectric's highlight has the light's colour, a metal's the metal's.
    What the highlight adds (:func:`highlight_colour`) is written as
    ``a * white + b * diffuse colour + residual`` (least squares); a
    dielectric's is white plus some of its diffuse colour (``b >= 0``, a
    residual of 1-2%). Everyday coloured metals are warm (gold, copper,
    brass, bronze: red >= green >= blue); a bluish or greenish excess is the
    camera's white balance or the constant diffuse's error, not a metal (on
    real photos of wood, plaster and leather the excess is that, and
    ill-conditioned where the diffuse is near grey). Any of three warm signs
    says metal:

    - the excess is saturated (``1 - min/max`` at least
      :data:`METAL_SATURATION`), strong (at least :data:`METAL_HIGHLIGHT` of
      the diffuse level there), and its residual reaches
      :data:`METAL_RESIDUAL` of its top channel, or ``b < 0`` by as much: a
      colour neither the light nor the diffuse has (a gold foil among grey
      and teal cards);
    - the highlight is :data:`METAL_DOMINANT` times the diffuse level and
      coloured (saturation at least :data:`METAL_DOMINANT_SATURATION`): a
      metal filling the frame, whose "diffuse" is its own lobe's tail;
    - the coloured homogeneous fit (:func:`homogeneous_fit` with
      ``specular="rgb"``) has a saturated warm F0 and explains the photo
      clearly better (cost at most :data:`METAL_COST_RATIO` of the grey fit's).

    A grey specular otherwise: a free colour would only pick up the diffuse
    colour's noise.

    Parameters
    ----------
    grey : SVBRDF
        The grey homogeneous fit (1 x 1).
    grey_cost : float
        Its cost.
    coloured : SVBRDF
        The coloured homogeneous fit (1 x 1).
    coloured_cost : float
        Its cost.
    highlight : ((3,) ndarray, float)
        :func:`highlight_colour` of the grey fit.

    Returns
    -------
    SpecularChoice
    """
    f0 = np.asarray(coloured.specular, np.float64).reshape(-1, 3)[0]
    saturation = float(1.0 - f0.min() / max(f0.max(), 1e-12))
    ratio = float(coloured_cost / max(grey_cost, 1e-12))
    excess, strength = highlight
    diffuse = np.asarray(grey.diffuse, np.float64).reshape(-1, 3)[0]
    basis = np.stack([np.ones(3), diffuse / max(float(diffuse.max()), 1e-12)], axis=1)
    coefficients = np.linalg.lstsq(basis, excess, rcond=None)[0]
    b = float(coefficients[1])
    residual = float(np.abs(excess - basis @ coefficients).max())
    excess_saturation = float(1.0 - excess.min()) if excess.max() > 0 else 0.0
    colour = "(" + ", ".join(f"{v:.2f}" for v in excess) + ")"
    def warm(rgb):
        return bool(rgb[0] >= rgb[1] - 0.02 and rgb[1] >= rgb[2] - 0.02)

    signs = []
    departure = max(residual, -b)
    if (departure >= METAL_RESIDUAL and excess_saturation >= METAL_SATURATION and strength >= METAL_HIGHLIGHT
            and warm(excess)):
        signs.append(f"it adds the colour {colour}, which neither the light nor the diffuse colour has "
                     f"(departure {departure:.2f})")
    if strength >= METAL_DOMINANT and excess_saturation >= METAL_DOMINANT_SATURATION and warm(excess):
        signs.append(f"it is {strength:.1f} times the diffuse level and coloured {colour}")
    if saturation >= METAL_SATURATION and ratio <= METAL_COST_RATIO and warm(f0):
        signs.append(f"a coloured specular explains the photo {1 - ratio:.0%} better than a grey one")
    if signs:
        mode, reason = "rgb", "the highlight is coloured like a metal's: " + "; ".join(signs)
    else:
        mode = "grey"
        reason = (f"the highlight has the light's colour, as a dielectric's: it adds {colour} (saturation "
                  f"{excess_saturation:.2f}, {strength:.2f} of the diffuse level), white plus the diffuse colour to "
                  f"within {departure:.2f}; a warm metal's is saturated, strong and departs by {METAL_RESIDUAL} or more")
    return SpecularChoice(mode, reason, tuple(float(v) for v in f0), saturation, ratio,
                          tuple(float(v) for v in excess), excess_saturation, strength)


@dataclasses.dataclass(frozen=True)
class ScaleChoice:
    """Tile and working size chosen from the texture's scale (:func:`choose_scale`).

    Attributes
    ----------
    tile : int
        Tile side at the working resolution (px).
    working_side : int
        Long side of the working image (px).
    period_px, correlation_px : float or None
        The texture's repeat (None when aperiodic) and correlation length, in
        pixels of the input photo (:func:`server.capture.texture_scale`);
        None when not measured (tile and working side both given).
    repeats : float or None
        Repeats of the pattern one tile holds.
    reason : str
        One sentence for the manifest.
    warning : dict or None
        ``pattern_too_large`` (an :class:`server.capture.Issue` dict) when a
        tile that fits the frame cannot hold :data:`REPEATS` repeats.
    """

    tile: int
    working_side: int
    period_px: float | None
    correlation_px: float | None
    repeats: float | None
    reason: str
    warning: dict | None = None

    def as_dict(self):
        """JSON-ready description."""
        return dataclasses.asdict(self)


def _too_large(tile, period):
    """The ``pattern_too_large`` warning for a ``tile`` and a ``period`` (px at the working size; None: aperiodic).

    None when the tile holds :data:`REPEATS` repeats (to 5 %); the warning's value is the side needed, its
    threshold the tile's.
    """
    if period is None or tile >= 0.95 * REPEATS * period:
        return None
    return _warning("pattern_too_large", PATTERN_TOO_LARGE + f" (a tile holds {tile / period:.1f} repeats; "
                    f"{REPEATS:.0f} are needed to learn the pattern)", REPEATS * period, tile)


def _smaller_tile(choice, tile, scale):
    """``choice`` with a smaller ``tile`` (so that enough tiles fit the frame), its repeats and warning updated."""
    period = None if choice.period_px is None else choice.period_px * scale
    repeats = None if period is None else tile / period
    return dataclasses.replace(choice, tile=int(tile), repeats=repeats, warning=_too_large(tile, period),
                               reason=choice.reason + f"; made {tile} px so that {MIN_TILES} tiles fit the frame")


def _spread(material, shape):
    """The 1 x 1 ``material`` repeated to (rows, cols) ``shape``."""
    return material.replace(**{k: np.broadcast_to(v, tuple(shape) + v.shape[2:]).copy()
                               for k, v in material.maps().items()})


def _shading(material, camera, offset, shape):
    """(lobe, diffuse): the homogeneous fit's specular and diffuse renderings at ``camera``'s pixels, float64."""
    eye = np.array([offset[0], offset[1], camera.distance])
    full = _spread(material, shape)
    light = PointLight(tuple(eye))
    points = camera.surface_points()
    lobe = render(full.replace(diffuse=np.zeros_like(full.diffuse)), points, eye, light, dtype=np.float64)
    diffuse = render(full.replace(specular=np.zeros_like(full.specular)), points, eye, light, dtype=np.float64)
    return lobe, diffuse


def measure_texture_scale(photo, camera, material, offset):
    """The texture scale of a flash photo, lengths in its own pixels (:func:`server.capture.texture_scale`).

    Measured on a copy :data:`SCALE_SIDE` px on the long side, shading-corrected:
    divided by the homogeneous fit's rendering, with the highlight (where the
    fitted lobe exceeds both :data:`HIGHLIGHT_MASK` of the diffuse level and a
    tenth of its own peak, so that a metal, all lobe, keeps its tails) and
    clipped pixels left out, so neither the flash's fall-off nor a sharp
    highlight reads as texture. Where that leaves under a quarter of the
    frame, every pixel is used. The structure image is its log luminance less a local mean an
    eighth of the long side wide (:func:`server.capture.scale_structure`),
    which keeps repeats up to about a third of the frame. A repeat counts when
    the autocorrelation there reaches :data:`PERIOD_STRENGTH`.

    Parameters
    ----------
    photo : (H, W, 3) ndarray
        Linear flash photo.
    camera : Camera
        Its camera.
    material : SVBRDF
        The 1 x 1 homogeneous fit (:func:`homogeneous_fit`).
    offset : (float, float)
        Its mirror-point offset.

    Returns
    -------
    server.capture.TextureScale
    """
    small, cam, factor = working_photo(photo, camera, SCALE_SIDE)
    lobe, diffuse = _shading(material, cam, offset, small.shape[:2])
    corrected = small / np.maximum(lobe + diffuse, 1e-6)
    strength = lobe.sum(-1)
    valid = (((strength < HIGHLIGHT_MASK * diffuse.sum(-1)) | (strength < HIGHLIGHT_MASK * 0.2 * strength.max()))
             & ~clipped_mask(small, CLIP_LEVEL, axis=-1))
    if valid.mean() < 0.25:                 # a highlight over most of the frame: measure everywhere
        valid = np.ones(valid.shape, bool)
    scale = texture_scale(scale_structure(corrected), valid, min_strength=PERIOD_STRENGTH)
    return dataclasses.replace(scale, **{name: None if getattr(scale, name) is None else getattr(scale, name) / factor
                                         for name in ("period_px", "period_rows_px", "period_cols_px",
                                                      "correlation_px")})


def choose_scale(shape, texture, *, tile=None, working_side=None, step=32):
    """Tile side and working size that hold :data:`REPEATS` repeats of the texture.

    A tile (px at the working size) must hold :data:`REPEATS` periods and
    :data:`server.capture.TILE_CORRELATIONS` correlation lengths of the texture, be at least
    :data:`MIN_TILE` (the network's context) and at most :data:`MAX_TILE`
    (cost) and :data:`MAX_TILE_FRACTION` of the short side. When the texture
    asks for more than :data:`MAX_TILE` at the default :data:`WORKING_SIDE`,
    the working image is made smaller instead (the pattern then spans fewer
    pixels). For a periodic texture the working size is then adjusted (unless
    given) so that the tile holds a whole number of repeats, at least
    :data:`REPEATS`: a periodic tile holding 2.56 repeats must stretch the
    pattern to 2 or squeeze it to 3 (by 28% or 15%). When no working size
    gives a tile that holds the pattern, the largest that fits is used with
    the ``pattern_too_large`` warning (:data:`server.capture.PATTERN_TOO_LARGE`).

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the input photo.
    texture : server.capture.TextureScale or None
        Lengths in pixels of the input photo (:func:`measure_texture_scale`);
        None when not measured.
    tile, working_side : int, optional
        Given by the user: kept as they are.
    step : int
        Tiles are multiples of this (the descriptor's poolings at every level).

    Returns
    -------
    ScaleChoice
    """
    rows, cols = (int(v) for v in shape)
    long_side, short_side = max(rows, cols), min(rows, cols)
    side = working_side or WORKING_SIDE
    period = None if texture is None else texture.period_px
    correlation = None if texture is None else texture.correlation_px
    needed = max(REPEATS * (period or 0.0), TILE_CORRELATIONS * (correlation or 0.0))   # photo px

    def fraction(w):
        return min(1.0, w / long_side)

    if tile is None and working_side is None and needed * fraction(side) > MAX_TILE:
        side = max(16, int(np.floor(MAX_TILE * long_side / needed)))
    scale = fraction(side)
    largest = max(step, int(MAX_TILE_FRACTION * short_side * scale) // step * step)
    if tile is None:
        wanted = int(np.ceil(needed * scale / step)) * step
        tile = int(min(max(wanted, MIN_TILE, step), MAX_TILE, largest))
        if tile > short_side * scale:
            tile = max(step, int(short_side * scale) // step * step)
    if period is not None and working_side is None:
        whole = int(np.floor(tile / (period * scale) + 0.05))
        if whole >= REPEATS and tile * long_side / (whole * period) <= long_side:
            side = int(round(tile * long_side / (whole * period)))       # the tile holds whole repeats
            scale = fraction(side)
    repeats = None if period is None else tile / (period * scale)
    warning = None
    if texture is None:
        reason = "the texture's scale was not measured (tile and working size given, or a photo under 32 px)"
    elif period is None:
        reason = (f"no repeat found; the texture's correlation length is {correlation:.1f} px of the photo, "
                  f"{correlation * scale:.1f} px at the working size: a {tile} px tile")
    else:
        reason = (f"the pattern repeats every {period:.0f} px of the photo ({period * scale:.1f} px at the "
                  f"{side} px working size): a {tile} px tile holds {repeats:.1f} repeats")
        warning = _too_large(tile, period * scale)
    return ScaleChoice(int(tile), int(side), None if texture is None else period,
                       None if texture is None else correlation, repeats, reason, warning)


def place_tiles(shape, tile, centre, n_tiles, spacing):
    """Tile origins around ``centre``: (K, 2) int array, K <= n_tiles, nearest first.

    Candidate centres lie on a grid of step ``max(1, tile // 8)`` inside the
    image; they are visited by distance from ``centre`` and kept when at least
    ``spacing * tile`` from every kept one.
    """
    rows, cols = shape
    step = max(1, tile // 8)
    r0 = np.arange(0, rows - tile + 1, step)
    c0 = np.arange(0, cols - tile + 1, step)
    if r0.size == 0 or c0.size == 0:
        return np.zeros((0, 2), int)
    grid = np.stack(np.meshgrid(r0, c0, indexing="ij"), -1).reshape(-1, 2)
    centres = grid + (tile - 1) / 2.0
    distance = np.hypot(centres[:, 0] - centre[0], centres[:, 1] - centre[1])
    angle = np.arctan2(centres[:, 0] - centre[0], centres[:, 1] - centre[1])
    order = np.lexsort((angle, np.round(distance, 6)))
    kept = []
    min_distance = spacing * tile
    for index in order:
        c = centres[index]
        if all(np.hypot(*(c - centres[j])) >= min_distance - 1e-9 for j in kept):
            kept.append(index)
            if len(kept) == n_tiles:
                break
    return grid[kept].astype(int)


def stationarity_measure(tiles, *, model_dir=None, threads=None, provider="auto"):
    """How much the texture statistics the fit matches differ between tiles of an albedo-like image.

    The tiles go through the fit's transform (:class:`server.oneshot._data.TileTransform`: tone
    curve, per-tile mean and contrast) and the descriptor's Gram matrices
    (:func:`server.descriptor.gram_matrices`, zero padding, every layer of the exported models).
    Per layer l, the Gram loss the tiles' mean Gram matrix would leave, relative to the tiles' own
    Gram energy (the normalisation of the fit's data term), averaged over the layers:

    .. math::

        m = \\frac{1}{L} \\sum_l \\frac{\\sum_k \\lVert G^l_k - \\bar G^l \\rVert_F^2}
                                       {\\sum_k \\lVert G^l_k \\rVert_F^2}

    It is the part of the photo's statistics that no single stationary tile can match. The
    per-tile mean and contrast are normalised away, so a flash beam, lens shading or exposure drift
    does not count, and neither do regions that differ only in brightness or colour (their borders
    do).

    Parameters
    ----------
    tiles : (K, S, S, 3) float ndarray
        K >= 2 linear tiles, S a multiple of 16 (the descriptor's poolings).
    model_dir, threads, provider
        Passed to :func:`server.descriptor.gram_matrices`.

    Returns
    -------
    float
        In [0, 1): 0 when every tile has the same statistics. See the module docstring for the
        values of stationary and non-stationary photos.
    """
    from server.descriptor import gram_matrices

    tiles = np.asarray(tiles, np.float64)
    if tiles.ndim != 4 or tiles.shape[0] < 2 or tiles.shape[3] != 3 or tiles.shape[1] != tiles.shape[2]:
        raise ValueError(f"tiles must be (K, S, S, 3) with K >= 2 (got shape {tiles.shape})")
    grams = gram_matrices(TileTransform(tiles)(tiles).astype(np.float32), padding="zero", model_dir=model_dir,
                          threads=threads, provider=provider)
    spreads = []
    for gram in grams.values():
        gram = gram.astype(np.float64)
        energy = np.sum(gram ** 2)
        spreads.append(np.sum((gram - gram.mean(axis=0)) ** 2) / max(energy, 1e-300))
    return float(np.mean(spreads))


def _too_small(shape, tile):
    """The :class:`ImageTooSmall` error for a working image of ``shape`` and a tile of ``tile`` px."""
    rows, cols = shape[:2]
    return ImageTooSmall(
        f"The photo is {cols} x {rows} pixels at the working resolution, smaller than one {tile}-pixel tile. "
        "Use a smaller tile size or a larger photo (or a larger working size).")


def _pixel_offset(pixel, camera):
    """World (x, y) of the surface point seen at the (row, col) ``pixel`` of ``camera``'s photo."""
    row, col = (float(v) for v in pixel)
    cx, cy = camera.principal_point
    return ((col - cx) / camera.focal_px * camera.distance, (cy - row) / camera.focal_px * camera.distance)


def build_problem(photo, camera, *, tile=None, n_tiles, spacing, working_side=None, model, highlight,
                  specular="auto", step=32, descriptor_options=None):
    """Set up the fit; see the module docstring.

    Parameters
    ----------
    photo : (H, W, 3) float ndarray
        Linear flash photo.
    camera : Camera
        Its camera.
    tile : int, optional
        Tile side at the working resolution, pixels; None: from the texture's
        scale (:func:`choose_scale`).
    n_tiles : int
        Tiles wanted.
    spacing : float
        Smallest distance between tile centres, in tiles.
    working_side : int, optional
        Long side of the working image; None: :data:`WORKING_SIDE`, or smaller
        for a large pattern (:func:`choose_scale`).
    model : str
        BRDF model.
    specular : {"auto", "grey", "rgb"}
        The specular colour; "auto" decides from the photo (:func:`choose_specular`).
    step : int
        An automatic tile is a multiple of this.
    highlight : {"fit", "centre"} or (float, float)
        Where the mirror point is: fitted, the camera's foot, or a (row, col)
        pixel of the photo.
    descriptor_options : dict, optional
        ``model_dir``, ``threads``, ``provider`` of :mod:`server.descriptor`
        for the stationarity check.

    Returns
    -------
    Problem

    Raises
    ------
    NoHighlight, OverExposed, ImageTooSmall
        See the module docstring.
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
    if contrast < NO_HIGHLIGHT_CONTRAST:
        raise NoHighlight(
            "The flash photo shows no flash highlight: it looks evenly lit, so the method cannot tell how "
            "shiny the surface is. Turn the phone's flash on, hold the phone parallel to the surface about "
            "20 cm above it, and take the photo again.")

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
    measured = (None if (tile is not None and working_side is not None) or min(photo.shape[:2]) < 2 * MIN_SCALE_SIDE
                else measure_texture_scale(photo, camera, *grey_fit))
    scale_choice = choose_scale(photo.shape[:2], measured, tile=tile, working_side=working_side, step=step)
    enlarged = tile is None and scale_choice.tile > MIN_TILE     # fewer tiles fit, by choice
    tile = scale_choice.tile
    image, cam, scale = (preview if scale_choice.working_side == first_side
                         else working_photo(photo, camera, scale_choice.working_side))
    rows, cols = image.shape[:2]
    warnings = [] if scale_choice.warning is None else [scale_choice.warning]
    if min(rows, cols) < tile:
        raise _too_small(image.shape, tile)
    if contrast < WEAK_HIGHLIGHT_CONTRAST:
        warnings.append(_warning(
            "weak_highlight", "The flash highlight is faint, so the shininess (specular and roughness) is "
            "poorly determined. A closer photo with the flash, or a darker room, helps.",
            contrast, WEAK_HIGHLIGHT_CONTRAST))

    cx, cy = cam.principal_point
    centre = (cy - offset[1] * cam.focal_px / cam.distance, cx + offset[0] * cam.focal_px / cam.distance)
    distance = off_centre_distance(centre, (cam.height, cam.width))
    if distance > OFF_CENTRE_WARNING:
        warnings.append(_warning(
            "highlight_off_centre", "The flash highlight is far from the photo's centre, so the camera was "
            "tilted; the lighting model is less accurate. Hold the phone parallel to the surface.",
            distance, OFF_CENTRE_WARNING))

    def placed(side):
        origins = place_tiles((rows, cols), side, centre, n_tiles, spacing)
        return origins if len(origins) >= n_tiles else place_tiles((rows, cols), side, centre, n_tiles, spacing / 2)

    origins = placed(tile)
    while enlarged and len(origins) < MIN_TILES and tile - step >= MIN_TILE:
        tile -= step
        origins = placed(tile)
    if tile != scale_choice.tile:
        scale_choice = _smaller_tile(scale_choice, tile, scale)
        warnings = [w for w in warnings if w["code"] != "pattern_too_large"] + [scale_choice.warning] * bool(
            scale_choice.warning)
    if len(origins) < MIN_TILES:
        raise ImageTooSmall(
            f"Only {len(origins)} tiles of {tile} pixels fit in the {cols} x {rows} working image; the fit needs "
            f"at least {MIN_TILES}. Use a smaller tile size or a larger photo.")
    if len(origins) < n_tiles and not enlarged:
        warnings.append(_warning(
            "few_tiles", f"Only {len(origins)} of the {n_tiles} tiles asked for fit in the photo (overlapping); "
            "a larger photo or smaller tiles give the fit more views.", len(origins), n_tiles))

    clipped = clipped_mask(image, CLIP_LEVEL, axis=-1)
    first = clipped[origins[0][0]:origins[0][0] + tile, origins[0][1]:origins[0][1] + tile].mean()
    if first > CLIPPED_TILE_ERROR:
        raise OverExposed(
            f"{first:.0%} of the flash highlight is overexposed (pure white), so the surface's shine cannot be "
            "measured. Hold the phone a little farther away, or lower the exposure, and take it again.")
    in_tiles = np.mean([clipped[r:r + tile, c:c + tile].mean() for r, c in origins])
    if in_tiles > CLIPPED_WARNING:
        warnings.append(_warning(
            "clipped_highlight", f"{in_tiles:.0%} of the fitted tiles is overexposed; the fit treats those pixels "
            "as 'at least white', so the highlight's strength is uncertain.", in_tiles, CLIPPED_WARNING))

    top = max(float(material.diffuse.max()), float(material.specular.max()), 1e-6)
    factor = ALBEDO_TARGET / top
    material = material.replace(diffuse=material.diffuse * factor, specular=material.specular * factor)
    eye = np.array([offset[0], offset[1], cam.distance], np.float32)
    light = PointLight(tuple(float(v) for v in eye), 1.0 / factor)

    shading = render(_spread(material, (rows, cols)), cam.surface_points(), eye, light)
    albedo = image / np.maximum(shading, 1e-6) * material.diffuse[0, 0]
    stationarity = stationarity_measure(np.stack([albedo[r:r + tile, c:c + tile] for r, c in origins]),
                                        **(descriptor_options or {}))
    if stationarity > STATIONARITY_WARNING:
        warnings.append(_warning(
            "not_stationary", "The material does not look the same everywhere in the photo (large patterns, "
            "separate regions or objects); the result is a tile that averages them and will not reproduce the "
            "layout. The method works best on uniform textures such as fabric, leather, wood grain or stone.",
            stationarity, STATIONARITY_WARNING))

    return Problem(photo=image, camera=cam, eye=eye, light=light, tile=int(tile), origins=origins,
                   highlight=(float(centre[0]), float(centre[1])), homogeneous=material, scale=float(scale),
                   contrast=float(contrast), stationarity=float(stationarity), warnings=warnings,
                   specular=specular_choice.mode,
                   choices={"scale": scale_choice.as_dict(), "specular": specular_choice.as_dict(),
                            "texture_scale": None if measured is None else measured.as_dict()})
