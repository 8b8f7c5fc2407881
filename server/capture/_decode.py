"""Decoding uploaded photos safely: JPEG, PNG (8 and 16 bit), HEIC/HEIF.

The file type is found by decoding, never from a file name: Pillow identifies
the data, and anything it does not identify as one of the accepted formats is
:class:`UnsupportedFormat`. Decoding is guarded so that no input, however
damaged or hostile, escapes as anything but a :class:`CaptureError`:

- empty, truncated or damaged data -> :class:`CorruptImage`;
- more than ``max_pixels`` pixels, or Pillow's own decompression-bomb guard
  (``PIL.Image.MAX_IMAGE_PIXELS``, its warning turned into an error) ->
  :class:`ImageTooLarge`, decided from the header before pixels are decoded;
- HEIC/HEIF without the optional ``pillow-heif`` package ->
  :class:`UnsupportedFormat` saying so. Its opener is registered with Pillow
  the first time a photo is loaded, not at import.

The EXIF orientation is applied (``PIL.ImageOps.exif_transpose``), so
``Photo.linear`` is upright as the user saw it. Alpha is dropped; grey and
palette images become RGB. 16-bit RGB PNGs, which Pillow reduces to 8 bits,
are decoded by OpenCV at full depth.
"""

from __future__ import annotations

import functools
import io
import os
import warnings

import cv2
import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError

from ._colour import linear_to_srgb, srgb_to_linear
from ._errors import CorruptImage, ImageTooLarge, UnsupportedFormat
from ._exif import read_exif
from ._photo import Photo, check_colorspace

__all__ = ["load_photo", "DEFAULT_MAX_PIXELS", "DEFAULT_UPLOAD_LIMIT", "heif_supported"]

DEFAULT_MAX_PIXELS = 40_000_000
"""Largest accepted image, in pixels (40 megapixels; phones shoot 12 to 50)."""
DEFAULT_UPLOAD_LIMIT = 64 * 2**20
"""The service's default upload limit, bytes (its ``MAX_CONTENT_LENGTH``, raised with ``SVBRDF_MAX_CONTENT_LENGTH``)."""

_FORMATS = ("JPEG", "PNG")  # the JPEG opener also yields "MPO", the multi-picture JPEGs of many phones
_HEIF_BRANDS = (b"heic", b"heix", b"heim", b"heis", b"hevc", b"hevx", b"hevm", b"hevs", b"mif1", b"msf1")
_ACCEPTED = "a JPEG, PNG or HEIC photo"
_RESEND = "Please take or export the photo again and upload the original file."


@functools.cache
def heif_supported():
    """Whether HEIC/HEIF decoding is available; registers pillow-heif's opener once.

    Returns
    -------
    bool
        True if the optional ``pillow-heif`` package is installed.
    """
    try:
        import pillow_heif
    except ImportError:
        return False
    pillow_heif.register_heif_opener()
    return True


def _accepted_formats():
    """Pillow format names to try (HEIF once pillow-heif's opener is registered)."""
    return _FORMATS + (("HEIF",) if heif_supported() else ())


def _looks_like_heif(head):
    """ISO base media file with a HEIF brand (bytes 4..12 are ``ftyp<brand>``)."""
    return head[4:8] == b"ftyp" and head[8:12] in _HEIF_BRANDS


def _open_source(source, name):
    """(binary file object, display name, whether we must close it)."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        return io.BytesIO(bytes(source)), name or "<bytes>", True
    if isinstance(source, (str, os.PathLike)):
        return open(source, "rb"), name or os.path.basename(os.fspath(source)), True
    if hasattr(source, "read"):
        if isinstance(source, io.TextIOBase):
            raise ValueError("source must be a file opened in binary mode ('rb'), not text mode")
        fallback = getattr(source, "name", None)
        fallback = os.path.basename(fallback) if isinstance(fallback, str) else "<stream>"
        seekable = getattr(source, "seekable", lambda: False)()
        if not seekable:  # Pillow needs to seek; buffer a pipe or socket stream
            data = source.read()
            if not isinstance(data, bytes):
                raise ValueError("source must be a binary file object whose read() returns bytes")
            return io.BytesIO(data), name or fallback, True
        return source, name or fallback, False
    raise ValueError(f"source must be a path, bytes or a binary file object, got {type(source).__name__}")


def _unidentified(fp, head, source_name):
    """The error for data Pillow could not open as an accepted format."""
    if _looks_like_heif(head) and not heif_supported():
        return UnsupportedFormat(
            f"{source_name} is a HEIC/HEIF photo, and HEIC support is not installed on this "
            "server (the optional Python package pillow-heif). Set the phone camera to "
            "'Most compatible' (JPEG) or export the photo as JPEG, or install pillow-heif."
        )
    other = None
    try:  # name the format if Pillow knows it; only the header is read
        fp.seek(0)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with Image.open(fp) as im:
                other = im.format
    except Exception:
        pass
    if other:
        return UnsupportedFormat(f"{source_name} is a {other} image, which is not accepted: upload {_ACCEPTED}.")
    return UnsupportedFormat(f"{source_name} is not an image that can be read: upload {_ACCEPTED}.")


def _check_pixels(size, max_pixels, source_name):
    width, height = size
    if max_pixels is not None and width * height > max_pixels:
        raise ImageTooLarge(
            f"{source_name} is {width} x {height} pixels ({width * height / 1e6:.3g} megapixels), "
            f"more than the {max_pixels / 1e6:g} megapixels accepted. Upload a smaller photo "
            "(most phones have a lower-resolution setting)."
        )


_ORIENT = {  # EXIF orientation -> the transposition that makes the image upright
    2: lambda a: a[:, ::-1],  # mirror left-right
    3: lambda a: a[::-1, ::-1],  # rotate 180
    4: lambda a: a[::-1],  # mirror top-bottom
    5: lambda a: a.transpose(1, 0, 2),  # transpose
    6: lambda a: np.rot90(a, -1),  # rotate 90 clockwise
    7: lambda a: a.transpose(1, 0, 2)[::-1, ::-1],  # transverse
    8: lambda a: np.rot90(a, 1),  # rotate 90 counter-clockwise
}


def _orient(array, orientation):
    """Apply an EXIF orientation (1..8) to an (H, W, C) array, as exif_transpose does."""
    return _ORIENT[orientation](array) if orientation in _ORIENT else array


def _is_16bit_rgb_png(im):
    return im.format == "PNG" and im.mode in ("RGB", "RGBA") and any(";16" in str(t.args) for t in im.tile)


def _decode_pixels(im, fp, orientation, deep_rgb):
    """(H, W, 3) uint8 or uint16 array of an opened image, orientation applied."""
    if deep_rgb:
        fp.seek(0)
        data = np.frombuffer(fp.read(), dtype=np.uint8)
        array = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if array is None or array.dtype != np.uint16 or array.shape[1::-1] != im.size or array.ndim != 3:
            raise OSError("16-bit PNG data could not be decoded")
        rgb = array[:, :, 2::-1] if array.shape[2] >= 3 else np.repeat(array[:, :, :1], 3, axis=2)
        return _orient(rgb, orientation)
    im.load()
    im = ImageOps.exif_transpose(im) if orientation != 1 else im
    if im.mode in ("I;16", "I;16L", "I;16B", "I;16N", "I"):
        grey = np.clip(np.asarray(im), 0, 65535).astype(np.uint16)
        return np.repeat(grey[:, :, None], 3, axis=2)
    return np.asarray(im if im.mode == "RGB" else im.convert("RGB"))


def load_photo(source, *, colorspace="srgb", max_pixels=DEFAULT_MAX_PIXELS, name=None):
    """Decode a photo file into a :class:`Photo`.

    Parameters
    ----------
    source : str, os.PathLike, bytes or binary file object
        The file. A file object is read from its current position to its end;
        it is not closed.
    colorspace : {'srgb', 'linear'}, optional
        How the file's values are encoded. ``'srgb'`` (phone JPEGs, the
        default) removes the sRGB curve; ``'linear'`` takes the values as
        linear already (e.g. ``tests/data/real/flash_single``).
    max_pixels : int or None, optional
        Largest accepted width x height, checked from the header before any
        pixels are decoded. Pillow's own guard (``PIL.Image.MAX_IMAGE_PIXELS``)
        applies in addition, so raising the limit above it needs that raised
        too. None disables this check only.
    name : str, optional
        Name to use in messages and ``Photo.source_name`` (default: the file's
        base name, or ``"<bytes>"``).

    Returns
    -------
    Photo
        Upright (EXIF orientation applied) linear and encoded pixels, EXIF summary.

    Raises
    ------
    UnsupportedFormat
        Not a JPEG, PNG or HEIC/HEIF image, or HEIC without pillow-heif.
    CorruptImage
        Empty, truncated or otherwise undecodable data.
    ImageTooLarge
        More pixels than allowed, or out of memory while decoding.
    ValueError
        ``colorspace``, ``max_pixels`` or the type of ``source`` is invalid.
    OSError
        A path that cannot be opened (missing file, no permission).

    Notes
    -----
    Pillow's decompression-bomb warning is made an error with
    ``warnings.catch_warnings``, which changes the process-wide warning
    filters for the duration of the call.
    """
    check_colorspace(colorspace)
    if max_pixels is not None and (not isinstance(max_pixels, int) or max_pixels < 1):
        raise ValueError(f"max_pixels must be a positive int or None, got {max_pixels!r}")
    fp, source_name, close = _open_source(source, name)
    try:
        return _load(fp, source_name, colorspace, max_pixels)
    finally:
        if close:
            fp.close()


def _load(fp, source_name, colorspace, max_pixels):
    start = fp.tell()
    head = fp.read(16)
    if not head:
        raise CorruptImage(f"{source_name} is empty (0 bytes): the upload may have failed. {_RESEND}")
    if start:  # Pillow expects the image at offset 0
        fp.seek(start)
        fp = io.BytesIO(fp.read())
    formats = _accepted_formats()
    with warnings.catch_warnings():
        warnings.simplefilter("error", Image.DecompressionBombWarning)
        try:
            fp.seek(0)
            with Image.open(fp, formats=formats) as im:
                _check_pixels(im.size, max_pixels, source_name)
                deep_rgb = _is_16bit_rgb_png(im)  # before read_exif, which may load the pixels
                exif = read_exif(im)
                if im.format == "HEIF":  # libheif already rotated the pixels
                    original = im.info.get("original_orientation")
                    exif["orientation"] = original if original in range(1, 9) else 1
                    pixels = _decode_pixels(im, fp, 1, deep_rgb)
                else:
                    pixels = _decode_pixels(im, fp, exif["orientation"], deep_rgb)
                file_format = "JPEG" if im.format == "MPO" else im.format
        except UnidentifiedImageError:
            raise _unidentified(fp, head, source_name) from None
        except (Image.DecompressionBombError, Image.DecompressionBombWarning):
            raise ImageTooLarge(
                f"{source_name} declares more pixels than this server decodes (a possible "
                "decompression bomb). Upload a normal photo straight from the camera."
            ) from None
        except MemoryError:
            raise ImageTooLarge(f"{source_name} is too large to decode on this server. Upload a smaller photo.") from None
        except (ImageTooLarge, UnsupportedFormat):
            raise
        except Exception as error:  # Pillow and OpenCV raise many types for broken data
            raise CorruptImage(
                f"{source_name} is damaged or incomplete and cannot be decoded. {_RESEND}"
            ) from error
    bit_depth = 16 if pixels.dtype == np.uint16 else 8
    if colorspace == "srgb":
        linear = srgb_to_linear(pixels)
        srgb = pixels if bit_depth == 8 else pixels.astype(np.float32) / np.float32(65535)
    else:
        linear = pixels.astype(np.float32) / np.float32(2**bit_depth - 1)
        srgb = linear_to_srgb(linear)
    return Photo(linear, srgb, exif, source_name, colorspace, file_format, bit_depth)
