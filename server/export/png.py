"""PNG map files: 8- or 16-bit, in the layouts of :mod:`server.export._layout`.

Files written by :func:`write_map_pngs` (docs/conventions.md, "Result files";
their names come from :data:`server.export.RESULT_FILES`):

=========================  ========  ===========================================
file                       channels  encoding
=========================  ========  ===========================================
``diffuse.png``            RGB       sRGB-encoded linear albedo
``specular.png``           RGB       sRGB-encoded F0 colour
``roughness.png``          grey      linear perceptual roughness
``normal.png``             RGB       ``0.5 * (n + 1)``, OpenGL (or DirectX)
``anisotropy.png``         RGB       KHR_materials_anisotropy: (cos, sin) -> RG, strength -> B
``metallicRoughness.png``  RGB       glTF: R = 1, G = roughness, B = metalness 0
=========================  ========  ===========================================

``anisotropy.png`` exists only for anisotropic materials;
``metallicRoughness.png`` is written by :func:`write_metallic_roughness_png`
for the glTF. Quantisation rounds to the nearest code, so a value read back is
within half a code step of the value written (before the sRGB curve for colour
maps). Pixel order is RGB in memory; OpenCV's BGR order stays inside this
module.

Examples
--------
>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "grey.png"
>>> _ = write_png(path, np.array([[0.0, 0.5, 1.0]], np.float32), bits=8)
>>> read_png(path)
array([[  0, 128, 255]], dtype=uint8)
"""

from __future__ import annotations

import pathlib

import cv2
import numpy as np

from ._files import file_name, map_file_name
from ._layout import (
    check_convention, decode_anisotropy, decode_color, decode_normal, encode_anisotropy, encode_color,
    encode_metallic_roughness, encode_normal, unit_float,
)

PNG_BITS = (8, 16)
"""Supported bit depths."""


def write_png(path, image, *, bits=16):
    """Quantise a [0, 1] float image and write it as a PNG.

    Parameters
    ----------
    path : str or Path
        Output file.
    image : (H, W) or (H, W, 3) ndarray of float
        Values in [0, 1] (clipped), RGB order.
    bits : {8, 16}
        Bit depth per channel.

    Returns
    -------
    Path
        ``path``.
    """
    path = pathlib.Path(path)
    path.write_bytes(encode_png(image, bits=bits))
    return path


_PNG_PARAMS = (cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_DEFAULT)
"""Fast deflate with its default strategy, which finds repeats. OpenCV's default run-length strategy does
not: a 64 px tile repeated to 2048 x 2048 (one-shot's ``expanded/``) was 24.5 MB as 16-bit RGB, 1.0 MB with
these, while a photograph-like map grows by about 1 %."""


def encode_png(image, *, bits=16):
    """The PNG file bytes of a [0, 1] float image (what :func:`write_png` writes).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) ndarray of float
        Values in [0, 1] (clipped), RGB order.
    bits : {8, 16}
        Bit depth per channel.

    Returns
    -------
    bytes
    """
    if bits not in PNG_BITS:
        raise ValueError(f"bits must be one of {PNG_BITS}, got {bits!r}")
    image = np.asarray(image, np.float32)
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(f"image must have shape (H, W) or (H, W, 3), got {image.shape}")
    codes = quantise(image, bits)
    if codes.ndim == 3:
        codes = codes[..., ::-1]
    ok, data = cv2.imencode(".png", np.ascontiguousarray(codes), _PNG_PARAMS)
    if not ok:
        raise OSError("could not encode the image as PNG")
    return data.tobytes()


def read_png(path):
    """Read a PNG written by :func:`write_png`.

    Returns
    -------
    codes : (H, W) or (H, W, 3) ndarray of uint8 or uint16
        Raw code values, RGB order (an alpha channel is dropped).
    """
    path = pathlib.Path(path)
    codes = cv2.imdecode(np.frombuffer(path.read_bytes(), np.uint8), cv2.IMREAD_UNCHANGED)
    if codes is None:
        raise ValueError(f"{path} is not a readable PNG")
    if codes.ndim == 3:
        codes = np.ascontiguousarray(codes[..., 2::-1])
    return codes


def quantise(image, bits):
    """[0, 1] float values -> nearest uint8 / uint16 codes (values outside [0, 1] are clipped)."""
    top = 2**bits - 1
    dtype = np.uint8 if bits == 8 else np.uint16
    return np.rint(np.clip(image, 0.0, 1.0) * top).astype(dtype)


def write_map_pngs(svbrdf, folder, *, bits=16, normal_convention="opengl"):
    """Write the map PNGs of ``svbrdf`` into ``folder``.

    Parameters
    ----------
    svbrdf : SVBRDF
        GGX maps.
    folder : str or Path
        Existing output folder.
    bits : {8, 16}
        Bit depth of every file.
    normal_convention : {"opengl", "directx"}
        Y direction of ``normal.png``.

    Returns
    -------
    dict
        Map name -> written Path (``anisotropy`` only when anisotropic).
    """
    folder = pathlib.Path(folder)
    return {name: write_png(folder / map_file_name(name, "png"), image, bits=bits)
            for name, image in map_images(svbrdf, normal_convention=normal_convention).items()}


def map_images(svbrdf, *, normal_convention="opengl"):
    """The [0, 1] images of the map PNGs, before quantisation (the table above).

    Returns
    -------
    dict
        Map name -> (H, W) or (H, W, 3) float32 image: ``diffuse``,
        ``specular``, ``roughness``, ``normal`` and, when anisotropic,
        ``anisotropy``.
    """
    check_convention(normal_convention)
    images = {
        "diffuse": encode_color(svbrdf.diffuse, srgb=True),
        "specular": encode_color(svbrdf.specular, srgb=True),
        "roughness": svbrdf.roughness,
        "normal": encode_normal(svbrdf.normal, normal_convention),
    }
    if svbrdf.is_anisotropic:
        images["anisotropy"] = encode_anisotropy(svbrdf.anisotropy, svbrdf.anisotropy_rotation)
    return images


def write_normal_png(svbrdf, path, *, bits=16, normal_convention="opengl"):
    """Write only the normal map of ``svbrdf`` to ``path`` (e.g. the glTF's OpenGL copy); return the Path."""
    return write_png(path, encode_normal(svbrdf.normal, normal_convention), bits=bits)


def write_metallic_roughness_png(svbrdf, folder, *, bits=16):
    """Write ``metallicRoughness.png`` (R = 1, G = roughness, B = 0) into ``folder``; return the Path."""
    return write_png(pathlib.Path(folder) / file_name("metallic_roughness_png"),
                     encode_metallic_roughness(svbrdf.roughness), bits=bits)


def read_map_pngs(folder, *, normal_convention="opengl"):
    """Read the map PNGs of a result folder back into linear maps.

    Parameters
    ----------
    folder : str or Path
        Folder holding at least diffuse, specular, roughness and normal PNGs.
    normal_convention : {"opengl", "directx"}
        Convention ``normal.png`` was written in.

    Returns
    -------
    dict
        ``diffuse``, ``specular`` (H, W, 3), ``roughness`` (H, W), ``normal``
        (H, W, 3, unit, OpenGL) and, when ``anisotropy.png`` exists,
        ``anisotropy`` and ``anisotropy_rotation`` (H, W; radians in (-pi, pi]),
        all float32 (the keyword arguments of :class:`SVBRDF`).
    """
    check_convention(normal_convention)
    folder = pathlib.Path(folder)
    required = [map_file_name(name, "png") for name in ("diffuse", "specular", "roughness", "normal")]
    missing = [name for name in required if not (folder / name).is_file()]
    if missing:
        raise ValueError(f"folder {folder} lacks {', '.join(missing)}")
    read = lambda name: read_png(folder / map_file_name(name, "png"))
    maps = {
        "diffuse": decode_color(_rgb(read("diffuse"), "diffuse"), srgb=True),
        "specular": decode_color(_rgb(read("specular"), "specular"), srgb=True),
        "roughness": unit_float(_grey(read("roughness"))),
        "normal": decode_normal(_rgb(read("normal"), "normal"), normal_convention),
    }
    if (folder / map_file_name("anisotropy", "png")).is_file():
        strength, rotation = decode_anisotropy(_rgb(read("anisotropy"), "anisotropy"))
        maps["anisotropy"], maps["anisotropy_rotation"] = strength, rotation
    return maps


def _rgb(codes, name):
    if codes.ndim != 3:
        raise ValueError(f"{map_file_name(name, 'png')} must be an RGB image, got shape {codes.shape}")
    return codes


def _grey(codes):
    """A grey map; an RGB file (edited in a paint program) is read from its first channel."""
    return codes if codes.ndim == 2 else codes[..., 0]
