"""EXIF metadata of a photo: the summary the pipeline uses, focal length, exposure.

The summary (:func:`read_exif`) is a plain dict with fixed keys; a key whose
tag is absent, unreadable or implausible is ``None``, so damaged metadata
never stops a capture:

======================  =========  ===================================================
key                     type       EXIF tag
======================  =========  ===================================================
``focal_length_mm``     float      FocalLength (0x920A), the real lens focal length
``focal_length_35mm``   float      FocalLengthIn35mmFilm (0xA405)
``exposure_time_s``     float      ExposureTime (0x829A), seconds
``iso``                 float      ISOSpeedRatings / PhotographicSensitivity (0x8827)
``flash_fired``         bool       Flash (0x9209), bit 0
``make``, ``model``     str        Make (0x010F), Model (0x0110)
``orientation``         int        Orientation (0x0112), 1..8: the rotation that was applied
======================  =========  ===================================================

Focal length in pixels follows docs/conventions.md: the 36 mm side of the
35 mm frame spans the image's long side, ``f_px = f35 / 36 * max(W, H)``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from server.material.geometry import DEFAULT_FOCAL_35MM

__all__ = ["read_exif", "focal_px", "exposure_scale", "FocalLength", "EXIF_KEYS"]

EXIF_KEYS = (
    "focal_length_mm",
    "focal_length_35mm",
    "exposure_time_s",
    "iso",
    "flash_fired",
    "make",
    "model",
    "orientation",
)
"""The keys of every EXIF summary, in order."""

_EXIF_IFD = 0x8769
_TAGS = {
    "make": 0x010F,
    "model": 0x0110,
    "orientation": 0x0112,
    "exposure_time_s": 0x829A,
    "iso": 0x8827,
    "flash_fired": 0x9209,
    "focal_length_mm": 0x920A,
    "focal_length_35mm": 0xA405,
}
# Plausible ranges; values outside are treated as missing.
_RANGES = {
    "focal_length_mm": (0.5, 2000.0),
    "focal_length_35mm": (5.0, 2000.0),
    "exposure_time_s": (1e-6, 3600.0),
    "iso": (1.0, 1e7),
}


def empty_exif():
    """An EXIF summary with every value missing (``orientation`` 1)."""
    summary = dict.fromkeys(EXIF_KEYS)
    summary["orientation"] = 1
    return summary


def _number(value):
    """A finite float from an EXIF value (rational, int, 1-tuple), else None."""
    if isinstance(value, (tuple, list)):
        if len(value) == 2 and all(isinstance(v, int) for v in value):
            value = value[0] / value[1] if value[1] else None
        else:
            value = value[0] if value else None
    try:
        number = float(value)
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        return None
    return number if math.isfinite(number) else None


def _text(value):
    if isinstance(value, bytes):
        value = value.decode("latin-1")
    if not isinstance(value, str):
        return None
    value = value.replace("\x00", "").strip()
    return value or None


def read_exif(image):
    """Summarise a PIL image's EXIF metadata.

    Parameters
    ----------
    image : PIL.Image.Image
        An opened image, before any orientation is applied.

    Returns
    -------
    summary : dict
        The keys of :data:`EXIF_KEYS` (see the module docstring); missing or
        implausible values are ``None``, ``orientation`` defaults to 1.
    """
    summary = empty_exif()
    try:
        ifd0 = image.getexif()
        sub = ifd0.get_ifd(_EXIF_IFD)
    except Exception:  # damaged metadata must never stop a capture
        return summary

    def tag(key):
        number = _TAGS[key]
        return sub.get(number, ifd0.get(number))

    for key in ("make", "model"):
        summary[key] = _text(tag(key))
    for key, (low, high) in _RANGES.items():
        number = _number(tag(key))
        summary[key] = number if number is not None and low <= number <= high else None
    flash = _number(tag("flash_fired"))
    summary["flash_fired"] = None if flash is None else bool(int(flash) & 1)
    orientation = _number(ifd0.get(_TAGS["orientation"]))
    if orientation is not None and orientation in range(1, 9):
        summary["orientation"] = int(orientation)
    return summary


class FocalLength(NamedTuple):
    """Focal length of a photo (result of :func:`focal_px`)."""

    px: float
    """Focal length in pixels of the photo as decoded (orientation applied)."""
    focal_35mm: float
    """The 35 mm-equivalent focal length used (mm)."""
    from_exif: bool
    """True if it came from FocalLengthIn35mmFilm, False if the default was used."""


def focal_px(photo, *, default_35mm=None):
    """Focal length of a photo in pixels.

    Parameters
    ----------
    photo : Photo
        A decoded photo.
    default_35mm : float, optional
        35 mm-equivalent focal length (mm) assumed when the photo's EXIF has no
        FocalLengthIn35mmFilm. None uses
        ``server.material.geometry.DEFAULT_FOCAL_35MM`` (28 mm, a typical
        phone main camera).

    Returns
    -------
    FocalLength
        ``(px, focal_35mm, from_exif)``; ``from_exif`` is False when the
        default was used.

    Notes
    -----
    ``f_px = f35 / 36 * max(width, height)`` (docs/conventions.md). The real
    FocalLength tag alone is not used: without the sensor size it does not
    give a field of view. A photo cropped after capture keeps its EXIF, so
    its focal length is then underestimated.
    """
    if default_35mm is None:
        default_35mm = DEFAULT_FOCAL_35MM
    if not (isinstance(default_35mm, (int, float)) and math.isfinite(default_35mm) and default_35mm > 0):
        raise ValueError(f"default_35mm must be a positive number of millimetres, got {default_35mm!r}")
    f35 = photo.exif.get("focal_length_35mm")
    from_exif = f35 is not None
    f35 = float(f35) if from_exif else float(default_35mm)
    return FocalLength(f35 / 36.0 * max(photo.width, photo.height), f35, from_exif)


def exposure_scale(photo):
    """Exposure of a photo, ``exposure time x ISO``, from EXIF.

    Parameters
    ----------
    photo : Photo
        A decoded photo.

    Returns
    -------
    scale : float or None
        ``exposure_time_s * iso`` (second x ISO); None if either is missing.
        Dividing linear pixel values by it gives a quantity proportional to
        scene radiance, comparable between photos of the same camera (the
        aperture of a phone is fixed).
    """
    time, iso = photo.exif.get("exposure_time_s"), photo.exif.get("iso")
    if time is None or iso is None:
        return None
    return float(time) * float(iso)
