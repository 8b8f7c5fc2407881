"""Known geometry of a multi-photo capture: where each photo's camera and flash were (``capture.json``).

The frame is the sample's (docs/conventions.md, "Geometry of a multi-photo
capture"): the sample plane z = 0 with its centre at the origin, +x to the
right and +y to the top of the result maps, z towards the cameras, lengths
in metres. ``capture.json``::

    {"sample_size_m": 0.068, "rectified": true,
     "photos": [{"file": "00.png", "camera_m": [x, y, z], "light_m": [x, y, z]}, ...]}

``rectified: true`` says each photo is already a fronto-parallel view of
exactly the sample square; without it the photos are ordinary perspective
photos and the positions are where registration starts from.
:func:`read_geometry` checks the document and :meth:`CaptureGeometry.for_photos`
matches its entries to the photos (by file name where the photos have
names, else in order); what does not fit raises :class:`BadGeometry`.

>>> geometry = read_geometry({"photos": [{"camera_m": [0, 0, 0.3], "light_m": [0.01, 0, 0.3]}]})
>>> geometry.photos[0].camera_m, geometry.rectified
((0.0, 0.0, 0.3), False)
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import PurePath

from ._errors import CaptureError

__all__ = ["BadGeometry", "PhotoGeometry", "CaptureGeometry", "read_geometry"]


class BadGeometry(CaptureError):
    """A ``capture.json`` that cannot be used: not JSON, a wrong field, or entries that do not fit the photos."""

    code = "bad_geometry"
    field = "geometry"


@dataclasses.dataclass(frozen=True)
class PhotoGeometry:
    """Where one photo was taken from.

    Attributes
    ----------
    camera_m, light_m : (float, float, float)
        The camera's centre and the flash, in metres in the sample's frame (z > 0).
    file : str or None
        The photo's file name, as ``capture.json`` gives it.
    """

    camera_m: tuple
    light_m: tuple
    file: str | None = None


@dataclasses.dataclass(frozen=True)
class CaptureGeometry:
    """The known geometry of a capture: one :class:`PhotoGeometry` per flash photo, in the photos' order.

    Attributes
    ----------
    photos : tuple of PhotoGeometry
    sample_size_m : float or None
        The side of the sample square (metres), where known.
    rectified : bool
        Whether each photo is a fronto-parallel view of exactly the sample square.
    """

    photos: tuple
    sample_size_m: float | None = None
    rectified: bool = False

    def for_photos(self, names):
        """The geometry with one entry per photo, in the photos' order.

        Parameters
        ----------
        names : sequence of str or None
            The photos' file names (paths are reduced to their names), None
            where a photo has none (an upload).

        Returns
        -------
        CaptureGeometry

        Raises
        ------
        BadGeometry
            Another number of entries than photos; by name, a listed file
            that is not among the photos or a photo that is not listed.
        """
        names = [None if n is None else PurePath(str(n)).name for n in names]
        files = [p.file for p in self.photos]
        if all(names) and all(files) and set(names) != set(files):
            missing = sorted(set(files) - set(names))
            unlisted = sorted(set(names) - set(files))
            words = (f"names {', '.join(missing)}, not among the photos" if missing else
                     f"does not list {', '.join(unlisted)}")
            raise BadGeometry(f"capture.json {words}: list every photo once, by its file name.")
        if len(self.photos) != len(names):
            raise BadGeometry(f"capture.json lists {len(self.photos)} photos for {len(names)} flash photos: "
                              "give one entry per photo.")
        if all(names) and all(files):
            by_file = {p.file: p for p in self.photos}
            return dataclasses.replace(self, photos=tuple(by_file[n] for n in names))
        return self

    def as_dict(self):
        """The ``capture.json`` form (lists for the positions)."""
        return {"sample_size_m": self.sample_size_m, "rectified": self.rectified,
                "photos": [{"file": p.file, "camera_m": list(p.camera_m), "light_m": list(p.light_m)}
                           for p in self.photos]}


def read_geometry(source):
    """Read and check a ``capture.json`` document.

    Parameters
    ----------
    source : CaptureGeometry, dict, str or bytes
        The document, or its JSON text.

    Returns
    -------
    CaptureGeometry

    Raises
    ------
    BadGeometry
        Not JSON, not an object, no ``photos`` list, a position that is not
        three finite numbers or lies on or below the sample plane, a
        ``sample_size_m`` that is not a positive number, a ``rectified`` that
        is not true or false, or a file named twice; the message names the
        field.
    """
    if isinstance(source, CaptureGeometry):
        return source
    if isinstance(source, (str, bytes, bytearray)):
        try:
            source = json.loads(source)
        except (ValueError, UnicodeDecodeError) as error:
            raise BadGeometry(f"capture.json is not JSON ({error}).") from None
    if not isinstance(source, dict):
        raise BadGeometry("capture.json must be a JSON object with a 'photos' list.")
    photos = source.get("photos")
    if not isinstance(photos, list) or not photos:
        raise BadGeometry("capture.json needs 'photos': a list with one entry per photo.")
    size = source.get("sample_size_m")
    if size is not None and not (_is_number(size) and size > 0):
        raise BadGeometry(f"capture.json 'sample_size_m' must be a positive number of metres, got {size!r}.")
    rectified = source.get("rectified", False)
    if not isinstance(rectified, bool):
        raise BadGeometry(f"capture.json 'rectified' must be true or false, got {rectified!r}.")
    entries = tuple(_photo(entry, index) for index, entry in enumerate(photos))
    files = [p.file for p in entries if p.file is not None]
    if len(set(files)) != len(files):
        raise BadGeometry("capture.json names a photo file twice: list every photo once.")
    return CaptureGeometry(entries, None if size is None else float(size), rectified)


def _photo(entry, index):
    where = f"capture.json photos[{index}]"
    if not isinstance(entry, dict):
        raise BadGeometry(f"{where} must be an object with 'camera_m' and 'light_m'.")
    positions = {}
    for key, what in (("camera_m", "camera"), ("light_m", "flash")):
        value = entry.get(key)
        if not (isinstance(value, list) and len(value) == 3 and all(_is_number(v) for v in value)):
            raise BadGeometry(f"{where} '{key}' must be three numbers (x, y, z in metres), got {value!r}.")
        if not value[2] > 0:
            raise BadGeometry(f"{where} '{key}': the {what} is on or below the sample plane (z = {value[2]}); "
                              "z points from the sample towards the camera.")
        positions[key] = tuple(float(v) for v in value)
    file = entry.get("file")
    if file is not None and not (isinstance(file, str) and file):
        raise BadGeometry(f"{where} 'file' must be the photo's file name, got {file!r}.")
    return PhotoGeometry(positions["camera_m"], positions["light_m"], file)


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
