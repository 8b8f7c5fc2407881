"""Synthetic inputs for the capture tests: textures, flash pairs, encoded files."""

import io
import struct
import types
import zlib

import cv2
import numpy as np
import pytest
from PIL import Image


def texture(shape, rng):
    """Band-limited log-normal noise albedo (H, W, 3) in [0, 1], structure at three scales."""
    detail = np.zeros(shape, np.float32)
    for sigma, weight in ((1.0, 0.5), (3.0, 1.0), (8.0, 1.0)):
        noise = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), sigma)
        detail += weight * noise / noise.std()
    albedo = 0.25 * np.exp(0.35 * detail)
    return np.clip(albedo[:, :, None] * np.float32([1.0, 0.8, 0.6]), 0, 1).astype(np.float32)


def similarity(shape, *, shift=(14.0, -9.0), angle_deg=2.0, scale=1.02, perspective=(1e-5, -2e-5)):
    """Homography rotating and scaling about the image centre, then shifting (col, row)."""
    rows, cols = shape
    centre = np.array([(cols - 1) / 2, (rows - 1) / 2])
    angle = np.deg2rad(angle_deg)
    rotation = scale * np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    h = np.eye(3)
    h[:2, :2] = rotation
    h[:2, 2] = centre - rotation @ centre + np.asarray(shift)
    h[2, :2] = perspective
    return h


def flash_lighting(shape, *, centre=(0.45, 0.55), highlight=2.5):
    """(H, W, 1) flash fall-off plus a specular-like bump, centre as fractions (row, col)."""
    rows, cols = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float32)
    r2 = ((rows - shape[0] * centre[0]) ** 2 + (cols - shape[1] * centre[1]) ** 2) / (0.5 * min(shape)) ** 2
    return (1.0 / (1.0 + r2) ** 2 + highlight * np.exp(-r2 / 0.02))[:, :, None]


def flash_pair(shape, h, *, seed=0, margin=48, gain=1.6):
    """(flash, noflash) linear float32 of one textured plane; ``h`` maps no-flash to flash pixels.

    The flash photo carries fall-off and a highlight; the no-flash one is dimmer,
    flatly lit and has a little noise.
    """
    rng = np.random.default_rng(seed)
    canvas = texture((shape[0] + 2 * margin, shape[1] + 2 * margin), rng)
    offset = np.array([[1.0, 0, margin], [0, 1.0, margin], [0, 0, 1.0]])
    flash = canvas[margin : margin + shape[0], margin : margin + shape[1]] * gain * flash_lighting(shape)
    noflash = cv2.warpPerspective(canvas, offset @ h, shape[::-1], flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    noflash = 0.6 * noflash + rng.normal(0, 0.003, noflash.shape)
    return np.clip(flash, 0, 1).astype(np.float32), np.clip(noflash, 0, 1).astype(np.float32)


def flash_photo(shape, *, seed=0, centre=(0.45, 0.55), highlight=1.0, gain=1.6):
    """A plausible linear flash photo (H, W, 3) float32."""
    albedo = texture(shape, np.random.default_rng(seed))
    return np.clip(albedo * gain * flash_lighting(shape, centre=centre, highlight=highlight), 0, 1).astype(np.float32)


def encode(array, fmt, *, exif=None, **options):
    """Bytes of ``array`` (uint8 (H, W, 3) or (H, W)) saved by Pillow as ``fmt``."""
    buffer = io.BytesIO()
    kwargs = dict(options)
    if exif is not None:
        kwargs["exif"] = exif.tobytes()
    Image.fromarray(array).save(buffer, fmt, **kwargs)
    return buffer.getvalue()


def png_chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_header_only(width, height):
    """A tiny PNG declaring a ``width`` x ``height`` RGB image (a decompression-bomb header)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 64)
    return b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", idat) + png_chunk(b"IEND", b"")


def with_exif_chunk(png, exif):
    """Insert an eXIf chunk after IHDR (8-byte signature + 25-byte IHDR chunk)."""
    tiff = exif.tobytes().removeprefix(b"Exif\x00\x00")  # eXIf holds the bare TIFF structure
    return png[:33] + png_chunk(b"eXIf", tiff) + png[33:]


def make_exif(*, orientation=None, focal_mm=None, focal_35mm=None, exposure_s=None, iso=None, flash=None,
              make=None, model=None):
    exif = Image.Exif()
    sub = exif.get_ifd(0x8769)
    for tag, value, ifd in (
        (0x0112, orientation, exif), (0x010F, make, exif), (0x0110, model, exif),
        (0x920A, focal_mm, sub), (0xA405, focal_35mm, sub), (0x829A, exposure_s, sub),
        (0x8827, iso, sub), (0x9209, flash, sub),
    ):
        if value is not None:
            ifd[tag] = value
    return exif


@pytest.fixture
def synth():
    """The synthetic-input helpers of this module, as one namespace."""
    return types.SimpleNamespace(
        texture=texture, similarity=similarity, flash_lighting=flash_lighting, flash_pair=flash_pair,
        flash_photo=flash_photo, encode=encode, png_header_only=png_header_only,
        with_exif_chunk=with_exif_chunk, make_exif=make_exif,
    )
