"""Capture input: decode photos, read EXIF, linearise, align pairs, check quality.

The front door of every reconstruction method::

    from server.capture import load_photo, align_pair, validate_capture, read_capture

    capture = read_capture(["flash.jpg"], "noflash.jpg")   # Capture: photos, camera, warnings

    flash = load_photo("flash.jpg")              # Photo: linear float32 (H, W, 3) in [0, 1]
    noflash = load_photo("noflash.jpg")
    alignment = align_pair(flash, noflash)       # AlignmentError if they do not match
    warnings = validate_capture(flash, noflash, alignment=alignment)   # raises on errors

Conventions (docs/conventions.md): images are float32 linear RGB, shape
(H, W, 3), upright (EXIF orientation applied). The sRGB curve lives here
(:func:`srgb_to_linear`, :func:`linear_to_srgb`) and nowhere else, and so do
the tests for clipped and dark pixels and the flash highlight that every
method uses (:func:`clipped_mask`, :func:`dark_mask`, :func:`find_highlight`). Focal
length in pixels is ``f35 / 36 * long side`` (:func:`focal_px`). Problems with
the user's photos are :class:`CaptureError` subclasses (``ValueError``) with a
``code`` and a message the user can act on.
"""

from ._capture import Capture, read_capture
from ._clusters import MAX_CLUSTERS, MIN_CLUSTER_SHARE, ColourClusters, colour_clusters, is_metal
from ._geometry import BadGeometry, CaptureGeometry, PhotoGeometry, read_geometry
from ._align import DETECTORS, STRATEGIES, Alignment, align_pair
from ._checks import (DEFAULT_LIMITS, ROLES, CheckLimits, Issue, PhotoCheck, check_flash_photo, check_pair, check_photo,
                      validate_capture)
from ._image_measures import BLUR_FLOOR, BLUR_SCALES, blur_px, texture_contrast
from ._colour import linear_to_srgb, luminance, srgb_to_linear
from ._decode import DEFAULT_MAX_PIXELS, DEFAULT_UPLOAD_LIMIT, heif_supported, load_photo
from ._errors import *  # noqa: F401,F403  the CaptureError family, listed once in _errors.__all__
from ._errors import __all__ as _ERRORS
from ._exif import EXIF_KEYS, FocalLength, exposure_scale, focal_px
from ._masks import (CLIP_LEVEL, HIGHLIGHT_SIGMA, Highlight, clear_of_highlight, clipped_mask, dark_mask, find_highlight,
                     off_centre_distance)
from ._photo import COLORSPACES, Photo
from ._plane import MIN_INLIERS, MIN_OVERLAP, PlaneMatch, feature_mask, match_plane, plane_overlap
from ._stationarity import NOT_STATIONARY_AREA, UNLIKE_LIMITS, Stationarity, stationarity_issue, stationarity_map
from ._lattice import Lattice, SquareTile, Supercell, measure_lattice, reduce_basis, square_tile, supercell
from ._scale import (PATTERN_TOO_LARGE, TILE_CORRELATIONS, TILE_REPEATS, TextureScale, scale_structure,
                     structure_image, texture_scale)

__all__ = [
    # the capture of one reconstruction
    "Capture",
    "read_capture",
    "CaptureGeometry",
    "PhotoGeometry",
    "read_geometry",
    "BadGeometry",
    # decoding
    "Photo",
    "load_photo",
    "heif_supported",
    "COLORSPACES",
    "DEFAULT_MAX_PIXELS",
    "DEFAULT_UPLOAD_LIMIT",
    # colour
    "srgb_to_linear",
    "linear_to_srgb",
    "luminance",
    # metadata
    "EXIF_KEYS",
    "FocalLength",
    "focal_px",
    "exposure_scale",
    # alignment
    "Alignment",
    "align_pair",
    "DETECTORS",
    "STRATEGIES",
    # placing one photo of a flat sample on another
    "PlaneMatch",
    "match_plane",
    "plane_overlap",
    "feature_mask",
    "MIN_INLIERS",
    "MIN_OVERLAP",
    # clipped and dark pixels, the flash highlight
    "CLIP_LEVEL",
    "clipped_mask",
    "clear_of_highlight",
    "dark_mask",
    "HIGHLIGHT_SIGMA",
    "Highlight",
    "find_highlight",
    "off_centre_distance",
    # texture scale
    "PATTERN_TOO_LARGE",
    "TILE_REPEATS",
    "TILE_CORRELATIONS",
    "scale_structure",
    "TextureScale",
    "structure_image",
    "texture_scale",
    # the materials a texture holds
    "ColourClusters",
    "colour_clusters",
    "is_metal",
    "MAX_CLUSTERS",
    "MIN_CLUSTER_SHARE",
    # the 2-D lattice of a periodic texture
    "Lattice",
    "measure_lattice",
    "reduce_basis",
    "Supercell",
    "supercell",
    "SquareTile",
    "square_tile",
    # one material everywhere?
    "Stationarity",
    "stationarity_map",
    "stationarity_issue",
    "UNLIKE_LIMITS",
    "NOT_STATIONARY_AREA",
    # checks
    "Issue",
    "CheckLimits",
    "DEFAULT_LIMITS",
    "ROLES",
    "PhotoCheck",
    "BLUR_SCALES",
    "BLUR_FLOOR",
    "blur_px",
    "texture_contrast",
    "check_photo",
    "check_flash_photo",
    "check_pair",
    "validate_capture",
    # errors
    *_ERRORS,
]
