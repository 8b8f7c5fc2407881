"""Exceptions for bad capture input.

Every problem with a user's photographs is a :class:`CaptureError`, a
``ValueError`` with a machine-readable ``code`` and a message a user can act
on: what is wrong and what to do about it. The web layer turns them into 4xx
answers (``code`` and ``str(error)`` in the body); the codes of the quality
checks (:func:`server.capture.check_flash_photo`) are the same strings, so a
client can treat a raised error and a reported issue alike.

=====================  ======================  ===============================
exception              ``code``                raised when
=====================  ======================  ===============================
``UnsupportedFormat``  ``unsupported_format``  not a JPEG, PNG or HEIC/HEIF
``CorruptImage``       ``corrupt_image``       empty, truncated or damaged
``ImageTooLarge``      ``image_too_large``     too many pixels (decompression bomb)
``ImageTooSmall``      ``too_small``           short side below the minimum
``TooDark``            ``too_dark``            almost no light in the photo
``OverExposed``        ``clipped_highlight``   a large area is saturated
``Blurred``            ``blurred``             camera shake or out of focus
``SizeMismatch``       ``size_mismatch``       the two photos differ in shape
``AlignmentError``     ``not_aligned``         the two photos do not align
``NoOverlap``          ``no_overlap``          a photo of a series cannot be placed on the others
=====================  ======================  ===============================
"""

from __future__ import annotations

__all__ = [
    "CaptureError",
    "UnsupportedFormat",
    "CorruptImage",
    "ImageTooLarge",
    "ImageTooSmall",
    "TooDark",
    "OverExposed",
    "Blurred",
    "SizeMismatch",
    "AlignmentError",
    "NoOverlap",
]


class CaptureError(ValueError):
    """A problem with the user's photographs.

    Parameters
    ----------
    message : str
        What is wrong and what to do, in words for the person who took the
        photos.
    code : str, optional
        Machine-readable reason; defaults to the class's ``code``.
    issue : Issue, optional
        The quality-check finding this error was raised for, if any.

    Attributes
    ----------
    code : str
        Machine-readable reason (see the module docstring for the table).
    message : str
        The user-facing message, also ``str(error)``.
    issue : Issue or None
        The finding behind the error (its ``value`` and ``threshold``).
    """

    code = "capture_error"

    def __init__(self, message, *, code=None, issue=None):
        super().__init__(message)
        self.message = message
        if code is not None:
            self.code = code
        self.issue = issue

    def as_dict(self):
        """The error as a JSON-ready ``{"code": ..., "message": ...}`` mapping."""
        return {"code": self.code, "message": self.message}


class UnsupportedFormat(CaptureError):
    """The file is not a JPEG, PNG or HEIC/HEIF image (or HEIC support is missing)."""

    code = "unsupported_format"


class CorruptImage(CaptureError):
    """The file is empty, truncated or damaged."""

    code = "corrupt_image"


class ImageTooLarge(CaptureError):
    """The image has more pixels than allowed (a decompression-bomb guard)."""

    code = "image_too_large"


class ImageTooSmall(CaptureError):
    """The image's short side is below the minimum the method needs."""

    code = "too_small"


class TooDark(CaptureError):
    """The photo is too dark to reconstruct from."""

    code = "too_dark"


class OverExposed(CaptureError):
    """A large part of the flash photo is saturated."""

    code = "clipped_highlight"


class Blurred(CaptureError):
    """The photo is blurred by camera shake or focus."""

    code = "blurred"


class SizeMismatch(CaptureError):
    """The two photos of a pair have different shapes."""

    code = "size_mismatch"


class AlignmentError(CaptureError):
    """The no-flash photo cannot be aligned to the flash photo."""

    code = "not_aligned"


class NoOverlap(CaptureError):
    """A photo of a multi-photo series shares too little of the sample with the reference photo to be placed."""

    code = "no_overlap"
