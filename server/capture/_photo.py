"""The decoded photo: pixels in linear and encoded form, with its metadata.

A :class:`Photo` is what every method receives. ``linear`` is the project's
working form, float32 linear RGB in [0, 1], shape (H, W, 3), already in
display orientation (EXIF orientation applied). ``srgb`` holds the pixels as
encoded for display: the file's own uint8 values for 8-bit sRGB photos, float32
encoded values in [0, 1] otherwise (16-bit files, linear files, arrays).

Examples
--------
>>> import numpy as np
>>> photo = Photo.from_array(np.full((4, 6, 3), 0.18, dtype=np.float32))
>>> photo.size, photo.linear.dtype, round(float(photo.srgb[0, 0, 0]), 4)
((6, 4), dtype('float32'), 0.4614)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._colour import linear_to_srgb, srgb_to_linear
from ._exif import EXIF_KEYS, empty_exif

__all__ = ["Photo", "COLORSPACES"]

COLORSPACES = ("srgb", "linear")
"""How a file's values are encoded: the sRGB curve, or already linear."""


def _readonly(array):
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


def check_colorspace(colorspace):
    if colorspace not in COLORSPACES:
        raise ValueError(f"colorspace must be one of {COLORSPACES}, got {colorspace!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Photo:
    """A decoded photograph.

    Build one with :func:`server.capture.load_photo` (files) or
    :meth:`Photo.from_array` (arrays, e.g. synthetic captures). The arrays
    are read-only; copy them to modify.

    Attributes
    ----------
    linear : (H, W, 3) ndarray of float32
        Linear RGB in [0, 1], display orientation.
    srgb : (H, W, 3) ndarray of uint8 or float32
        The same pixels sRGB-encoded: the file's own values (uint8) for 8-bit
        sRGB files, float32 in [0, 1] otherwise.
    exif : dict
        EXIF summary (keys in :data:`server.capture.EXIF_KEYS`; missing values
        are None). ``exif["orientation"]`` is the orientation that was applied.
    source_name : str
        File name (no directories) or a placeholder such as ``"<bytes>"``.
    colorspace : {'srgb', 'linear'}
        How the source's values were encoded.
    format : str or None
        Decoder format (``"JPEG"``, ``"PNG"``, ``"HEIF"``), None for arrays.
    bit_depth : int
        Bits per channel of the source (8 or 16; 32 for float arrays).
    """

    linear: np.ndarray
    srgb: np.ndarray
    exif: dict = dataclasses.field(default_factory=empty_exif)
    source_name: str = "<array>"
    colorspace: str = "srgb"
    format: str | None = None
    bit_depth: int = 8

    def __post_init__(self):
        linear = np.asarray(self.linear)
        if linear.ndim != 3 or linear.shape[2] != 3 or linear.dtype != np.float32:
            raise ValueError(f"linear must be a (H, W, 3) float32 array, got {linear.dtype} {linear.shape}")
        if np.shape(self.srgb) != linear.shape:
            raise ValueError(f"srgb must have the shape of linear {linear.shape}, got {np.shape(self.srgb)}")
        check_colorspace(self.colorspace)
        object.__setattr__(self, "linear", _readonly(linear))
        object.__setattr__(self, "srgb", _readonly(self.srgb))
        object.__setattr__(self, "exif", {**empty_exif(), **dict(self.exif)})

    @property
    def height(self):
        """Rows of the image (pixels)."""
        return self.linear.shape[0]

    @property
    def width(self):
        """Columns of the image (pixels)."""
        return self.linear.shape[1]

    @property
    def size(self):
        """``(width, height)`` in pixels, width first as in Pillow and ``Camera``."""
        return (self.width, self.height)

    @classmethod
    def from_array(cls, image, *, colorspace="linear", exif=None, source_name="<array>"):
        """A photo from an array already in display orientation.

        Parameters
        ----------
        image : (H, W, 3) or (H, W) ndarray
            uint8, uint16, or float with values in [0, 1] (clipped to it).
            Grey images are replicated to three channels.
        colorspace : {'linear', 'srgb'}, optional
            Encoding of ``image``. The default suits renderings (linear float).
        exif : dict, optional
            EXIF summary values to attach (unknown keys are rejected).
        source_name : str, optional
            Name to report in messages.

        Returns
        -------
        Photo
        """
        check_colorspace(colorspace)
        image = np.asarray(image)
        if image.ndim == 2:
            image = np.repeat(image[:, :, None], 3, axis=2)
        if image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < 1:
            raise ValueError(f"image must have shape (H, W, 3) or (H, W), got {image.shape}")
        if image.dtype.kind == "f" and not np.isfinite(image).all():
            raise ValueError("image must not contain NaN or infinite values")
        if image.dtype.kind == "f":
            bit_depth = 32
        elif image.dtype in (np.uint8, np.uint16):
            bit_depth = 8 * image.dtype.itemsize
        else:
            raise ValueError(f"image must be float, uint8 or uint16, got dtype {image.dtype}")
        exif = dict(exif or {})
        unknown = set(exif) - set(EXIF_KEYS)
        if unknown:
            raise ValueError(f"exif has unknown keys {sorted(unknown)}; allowed: {EXIF_KEYS}")
        if colorspace == "srgb":
            linear = srgb_to_linear(image)
            srgb = image if image.dtype == np.uint8 else np.clip(image.astype(np.float32) / _scale(image), 0, 1)
        else:
            linear = np.clip(image.astype(np.float32) / _scale(image), 0.0, 1.0)
            srgb = linear_to_srgb(linear)
        return cls(linear, srgb, exif, source_name, colorspace, None, bit_depth)


def _scale(image):
    return np.float32(np.iinfo(image.dtype).max) if image.dtype.kind == "u" else np.float32(1.0)
