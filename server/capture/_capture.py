"""A capture: the photos one reconstruction takes, decoded and checked, with the camera.

:func:`read_capture` is the one place that turns what a user handed in (file
paths, uploaded bytes or decoded :class:`Photo` objects) into a
:class:`Capture`: one or more flash photos in order, an optional no-flash
guide photo, optional known geometry, and the camera of the flash photos
from EXIF (35 mm-equivalent focal length, else 28 mm) or the caller's focal
length. Every photo is checked (:func:`validate_capture`): an error raises a
:class:`CaptureError` naming the photo; warnings travel with the capture.

>>> import numpy as np
>>> photo = Photo.from_array(np.full((8, 12, 3), 0.2, np.float32))
>>> capture = Capture(photo, camera=Camera.from_focal_35mm(12, 8))
>>> len(capture.flash), capture.guide is None, capture.photo is photo
(1, True, True)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from server.material import Camera

from ._checks import validate_capture
from ._decode import load_photo
from ._errors import CaptureError
from ._exif import focal_px
from ._geometry import CaptureGeometry, read_geometry
from ._photo import Photo

__all__ = ["Capture", "read_capture"]


@dataclasses.dataclass(frozen=True, eq=False)
class Capture:
    """The photos of one reconstruction and what is known about them.

    Parameters
    ----------
    flash : Photo or sequence of Photo
        The flash photos, in the order taken (at least one; a single photo
        is taken as a sequence of one).
    guide : Photo, optional
        The no-flash guide photo, taken from the first flash photo's place.
    camera : server.material.Camera
        The camera of the flash photos (size and focal length in pixels;
        :mod:`server.material.geometry`).
    geometry : CaptureGeometry, optional
        Known geometry, one entry per flash photo in their order (camera and
        light positions, the ``capture.json`` of a multi-photo capture,
        :func:`server.capture.read_geometry`), for the methods that use it;
        None when unknown.
    issues : tuple of dict
        What the checks found that did not stop the capture (warnings
        ``{"code", "severity", "message", ...}``), flash photos first.
    focal_35mm : float or None
        The 35 mm-equivalent focal length of ``camera``.
    focal_from_exif : bool
        Whether it came from the photos' EXIF.
    """

    flash: tuple
    guide: Photo | None = None
    camera: Camera | None = None
    geometry: CaptureGeometry | None = None
    issues: tuple = ()
    focal_35mm: float | None = None
    focal_from_exif: bool = False

    def __post_init__(self):
        flash = (self.flash,) if isinstance(self.flash, Photo) else tuple(self.flash)
        if not flash or not all(isinstance(photo, Photo) for photo in flash):
            raise ValueError("a capture needs one or more flash photos, each a server.capture.Photo")
        if self.guide is not None and not isinstance(self.guide, Photo):
            raise ValueError(f"guide must be a server.capture.Photo, got {type(self.guide).__name__}")
        object.__setattr__(self, "flash", flash)
        object.__setattr__(self, "issues", tuple(self.issues))
        if not isinstance(self.camera, Camera):
            raise ValueError(f"camera must be a server.material.Camera, got {type(self.camera).__name__}")

    @property
    def photo(self):
        """The first (reference) flash photo."""
        return self.flash[0]

    def record(self):
        """The manifest's ``capture`` entry: every photo's name, size, colour space and EXIF, and the focal length."""
        return {"flash": [_photo_record(photo) for photo in self.flash],
                "guide": _photo_record(self.guide) if self.guide is not None else None,
                "focal_35mm": self.focal_35mm, "focal_from_exif": bool(self.focal_from_exif),
                "geometry": self.geometry.as_dict() if self.geometry is not None else None}


def read_capture(flash, guide=None, *, geometry=None, colorspace="srgb", focal_35mm=None, max_pixels=None):
    """Decode and check the photos of one capture.

    Parameters
    ----------
    flash : Photo, path, bytes or file object, or a sequence of them
        The flash photo(s), in the order taken.
    guide : Photo, path, bytes or file object, optional
        The no-flash guide photo.
    geometry : CaptureGeometry, dict, str or bytes, optional
        Known geometry (``capture.json``, :func:`server.capture.read_geometry`),
        matched to the flash photos by file name where they have names, else
        in order (:meth:`CaptureGeometry.for_photos`).
    colorspace : {"srgb", "linear"}
        Encoding of the photo files (decoded :class:`Photo` objects are used as they are).
    focal_35mm : float, optional
        35 mm-equivalent focal length overriding EXIF.
    max_pixels : int, optional
        Largest photo (width x height) read.

    Returns
    -------
    Capture

    Raises
    ------
    server.capture.CaptureError
        A photo that cannot be decoded or used, with the reason; with
        several flash photos the message names the photo by its place.
        (Of several flash photos, only the first is warned about an
        off-centre highlight: the others are taken tilted on purpose.)
        :class:`server.capture.BadGeometry` for geometry that cannot be read
        or does not fit the photos.
    """
    geometry = None if geometry is None else read_geometry(geometry)     # a bad document fails before any decoding
    sources = [flash] if isinstance(flash, (Photo, str, Path, bytes, bytearray)) or hasattr(flash, "read") \
        else list(flash)
    many = len(sources) > 1
    photos = tuple(_as_photo(source, colorspace, f"flash photo {index + 1}" if many else "flash", max_pixels)
                   for index, source in enumerate(sources))
    guide = None if guide is None else _as_photo(guide, colorspace, "no-flash", max_pixels)
    issues = []
    for index, photo in enumerate(photos):
        try:
            found = validate_capture(photo, guide if index == 0 else None, strict=True)
        except CaptureError as error:
            if not many:
                raise
            raise type(error)(f"Flash photo {index + 1} of {len(photos)}: {error.message}", issue=error.issue) from None
        if index > 0:        # the later shots of a series are taken tilted on purpose
            found = [issue for issue in found if issue.code != "highlight_off_centre"]
        issues += [dict(issue.as_dict(), photo=index) if many else issue.as_dict() for issue in found]
    if geometry is not None:
        geometry = geometry.for_photos([_file_name(photo) for photo in photos])
    first = photos[0]
    focal = focal_px(first) if focal_35mm is None else None
    camera = (Camera(first.width, first.height, focal.px) if focal is not None
              else Camera.from_focal_35mm(first.width, first.height, focal_35mm))
    return Capture(photos, guide, camera=camera, geometry=geometry, issues=issues,
                   focal_35mm=focal.focal_35mm if focal is not None else focal_35mm,
                   focal_from_exif=bool(focal.from_exif) if focal is not None else False)


def _as_photo(source, colorspace, role, max_pixels):
    if isinstance(source, Photo):
        return source
    if source is None:
        raise ValueError(f"the {role} photo is missing")
    # a file keeps load_photo's name for it, its base name: no directory reaches a message or a manifest
    name = None if isinstance(source, (str, Path)) else role
    limit = {} if max_pixels is None else {"max_pixels": max_pixels}
    return load_photo(source, colorspace=colorspace, name=name, **limit)


def _file_name(photo):
    """The photo's file name where it came from a file (its name has an extension), else None (an upload, an array)."""
    name = Path(photo.source_name).name
    return name if Path(name).suffix else None


def _photo_record(photo):
    return {"name": photo.source_name, "size": list(photo.size), "colorspace": photo.colorspace,
            "exif": photo.exif}
