"""Float EXR map files (OpenEXR 3.x ``OpenEXR.File``), linear everywhere.

One 32-bit float, ZIP-compressed scanline file per map, with the channel
layouts of the PNGs (:mod:`server.export._layout`) but no sRGB curve and no
quantisation (names from :data:`server.export.RESULT_FILES`):

==========================  ========  =========================================
file                        channels  content
==========================  ========  =========================================
``diffuse.exr``             R, G, B   linear albedo (not clipped)
``specular.exr``            R, G, B   linear F0 colour (not clipped)
``roughness.exr``           Y         perceptual roughness
``normal.exr``              R, G, B   ``0.5 * (n + 1)``, OpenGL (or DirectX)
``anisotropy.exr``          R, G, B   KHR_materials_anisotropy layout
``anisotropy_rotation.exr`` Y         tangent angle, radians (exact)
==========================  ========  =========================================

Diffuse, specular, roughness, anisotropy strength and rotation read back
bit-exactly (``anisotropy_rotation.exr`` keeps the angle itself, so the reader
needs no atan2 of the (cos, sin) pair); normals pass through
``0.5 * (n + 1)`` and a renormalisation and come back within about 1e-7.

Examples
--------
>>> import tempfile, pathlib, numpy as np
>>> path = pathlib.Path(tempfile.mkdtemp()) / "a.exr"
>>> img = np.array([[[0.25, 2.0, -1.0]]], np.float32)
>>> bool(np.array_equal(read_exr(write_exr(path, img)), img))
True
"""

from __future__ import annotations

import pathlib

import numpy as np
import OpenEXR

from ._files import map_file_name
from ._layout import check_convention, decode_anisotropy, decode_normal, encode_anisotropy

_HEADER = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}


def write_exr(path, image):
    """Write a float32 image to an EXR file.

    Parameters
    ----------
    path : str or Path
    image : (H, W) or (H, W, 3) ndarray
        Stored as channel ``Y`` or channels ``R``, ``G``, ``B`` (float32, any range).

    Returns
    -------
    Path
    """
    image = np.ascontiguousarray(image, dtype=np.float32)
    if image.ndim == 2:
        channels = {"Y": image}
    elif image.ndim == 3 and image.shape[2] == 3:
        channels = {"RGB": image}
    else:
        raise ValueError(f"image must have shape (H, W) or (H, W, 3), got {image.shape}")
    path = pathlib.Path(path)
    with OpenEXR.File(dict(_HEADER), channels) as exr:
        exr.write(str(path))
    return path


def read_exr(path):
    """Read an EXR written by :func:`write_exr`: (H, W) for ``Y``, (H, W, 3) for RGB, float32."""
    path = pathlib.Path(path)
    with OpenEXR.File(str(path)) as exr:
        channels = {name: np.array(ch.pixels) for name, ch in exr.channels().items()}
    if "RGB" in channels:
        image = channels["RGB"]
    elif set("RGB") <= set(channels):
        image = np.stack([channels[c] for c in "RGB"], axis=-1)
    elif "Y" in channels:
        image = channels["Y"]
    else:
        raise ValueError(f"{path} has channels {sorted(channels)}, expected Y or R, G, B")
    return np.ascontiguousarray(image, dtype=np.float32)


def write_map_exrs(svbrdf, folder, *, normal_convention="opengl"):
    """Write the float maps of ``svbrdf`` into ``folder``.

    Parameters
    ----------
    svbrdf : SVBRDF
    folder : str or Path
        Existing output folder.
    normal_convention : {"opengl", "directx"}
        Y direction of ``normal.exr``.

    Returns
    -------
    dict
        Map name -> written Path; ``anisotropy`` and ``anisotropy_rotation``
        only when anisotropic.
    """
    folder = pathlib.Path(folder)
    return {name: write_exr(folder / map_file_name(name, "exr"), image)
            for name, image in map_exr_images(svbrdf, normal_convention=normal_convention).items()}


def map_exr_images(svbrdf, *, normal_convention="opengl"):
    """The float images of the map EXRs (the table above), keyed by map name.

    Returns
    -------
    dict
        ``diffuse``, ``specular``, ``roughness``, ``normal`` and, when
        anisotropic, ``anisotropy`` and ``anisotropy_rotation``; the file
        names are :func:`server.export.map_file_name` ``(name, "exr")``.
    """
    check_convention(normal_convention)
    normal = svbrdf.normal.copy()
    if normal_convention == "directx":
        normal[..., 1] = -normal[..., 1]
    images = {
        "diffuse": svbrdf.diffuse,
        "specular": svbrdf.specular,
        "roughness": svbrdf.roughness,
        "normal": 0.5 * (normal + 1.0),
    }
    if svbrdf.is_anisotropic:
        anisotropy = encode_anisotropy(svbrdf.anisotropy, svbrdf.anisotropy_rotation)
        anisotropy[..., 2] = svbrdf.anisotropy
        images["anisotropy"] = anisotropy
        images["anisotropy_rotation"] = svbrdf.anisotropy_rotation
    return images


def read_map_exrs(folder, *, normal_convention="opengl"):
    """Read the EXR maps of a result folder.

    Returns
    -------
    dict
        Map name -> float32 array, for each map whose EXR exists (normals
        renormalised, OpenGL; ``anisotropy_rotation`` from its own file, or
        from the direction in ``anisotropy.exr`` when that file is absent).
    """
    check_convention(normal_convention)
    folder = pathlib.Path(folder)
    path = lambda name: folder / map_file_name(name, "exr")
    maps = {name: read_exr(path(name)) for name in ("diffuse", "specular", "roughness") if path(name).is_file()}
    if path("normal").is_file():
        maps["normal"] = decode_normal(read_exr(path("normal")), normal_convention)
    if path("anisotropy").is_file():
        anisotropy = read_exr(path("anisotropy"))
        maps["anisotropy"] = np.ascontiguousarray(anisotropy[..., 2])
        maps["anisotropy_rotation"] = (read_exr(path("anisotropy_rotation")) if path("anisotropy_rotation").is_file()
                                       else decode_anisotropy(anisotropy)[1])
    return maps

