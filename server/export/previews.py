"""Preview images: the result relit, and a contact sheet of its maps.

``preview_relight.png`` is one strip, left to right: the input flash photo
(when given), then re-renderings of the maps (:func:`server.material.render`)
with the viewer at the camera and the light at each of :data:`PREVIEW_LIGHTS`:

============  ===================  =========================================
name          position (x, y, z)   what it shows
============  ===================  =========================================
``input``     the camera (flash)   the capture's own lighting
``left``      (-1, 0, 1)           light moved one camera height left: 45 deg
``top_right`` (0.7, 0.7, 1)        light up and to the right: about 45 deg
``grazing``   (0, 2, 0.35)         from the top edge at 10 deg elevation
============  ===================  =========================================

Positions are in camera heights (world frame of docs/conventions.md: x to the
image's right, y up the image, z toward the camera). Each new light's
intensity is ``|position|**2`` (times the camera distance squared), so it
delivers the same ``I / r**2`` at the sample centre as the unit flash at the
camera does; what changes is direction. ``preview_maps.png`` shows diffuse
and specular (sRGB), roughness (grey), the OpenGL normal map and, when
anisotropic, the KHR anisotropy texture, as written to the PNG files.

Display: linear images are scaled so that their 99th-percentile luminance
is 1 (the photo by its own exposure; all renderings by the exposure of the
``input`` rendering, so relit panels keep their brightness relative to the
capture lighting), then sRGB-encoded and clipped to [0, 1]. Panels are at most
:data:`PREVIEW_MAX_SIDE` pixels on their long side; maps are area-averaged
down before rendering (normals renormalised, rotations nearest-neighbour).

Examples
--------
>>> import numpy as np
>>> print(tone_map(np.array([[[0.5, 1.0, 2.0]]], np.float32), 1.0).round(3))
[[[0.735 1.    1.   ]]]
"""

from __future__ import annotations

import os
import pathlib
import threading

import cv2
import numpy as np

from server.capture import linear_to_srgb, luminance, srgb_to_linear
from server.material import Camera, PointLight, flash_light, render

from ._files import file_name
from ._layout import encode_anisotropy, encode_color, encode_normal
from ._size import reduced
from .png import quantise, write_png

PREVIEW_LIGHTS = {
    "input": None,
    "left": (-1.0, 0.0, 1.0),
    "top_right": (0.7, 0.7, 1.0),
    "grazing": (0.0, 2.0, 0.35),
}
"""Preview light positions in camera heights; ``None`` is the flash at the camera."""

PREVIEW_MAX_SIDE = 384
"""Long side of a preview panel, pixels."""

EXPOSURE_PERCENTILE = 99.0
"""Luminance percentile mapped to display white."""

_GAP = 4
_GAP_LEVEL = 51


def preview_camera(shape, camera=None):
    """The camera to relight maps of (H, W) ``shape`` with.

    Parameters
    ----------
    shape : (int, int)
        (H, W) of the maps.
    camera : Camera, optional
        The capture camera. Used rescaled when its aspect ratio is the maps'
        (maps of a resized photo); otherwise, or when None, the maps are seen
        by a default 28 mm-equivalent camera (e.g. for a one-shot tile).

    Returns
    -------
    Camera
        Of size (W, H).
    """
    rows, cols = shape
    if camera is not None and abs(camera.width * rows - camera.height * cols) <= 0.01 * camera.height * cols:
        return Camera(cols, rows, camera.focal_px * cols / camera.width, camera.distance)
    return Camera.from_focal_35mm(cols, rows)


def preview_lights(camera):
    """The :data:`PREVIEW_LIGHTS` for ``camera``: name -> PointLight (unit flash at the camera)."""
    d = camera.distance
    lights = {}
    for name, position in PREVIEW_LIGHTS.items():
        if position is None:
            lights[name] = flash_light(camera)
        else:
            p = d * np.asarray(position, np.float64)
            lights[name] = PointLight(tuple(p), float(p @ p))
    return lights


def relight(svbrdf, camera=None, *, max_side=PREVIEW_MAX_SIDE):
    """Render ``svbrdf`` under each preview light.

    Parameters
    ----------
    svbrdf : SVBRDF
    camera : Camera, optional
        See :func:`preview_camera`.
    max_side : int
        The maps are downscaled to at most this long side first.

    Returns
    -------
    dict
        Light name -> (h, w, 3) float32 linear radiance, in :data:`PREVIEW_LIGHTS` order.
    """
    small, cam = _downscaled(svbrdf, preview_camera(svbrdf.shape, camera), max_side)
    lights = preview_lights(cam)
    images = render(small, cam.surface_points(), cam.position, list(lights.values()))
    return dict(zip(lights, images))


def display_exposure(image, *, percentile=EXPOSURE_PERCENTILE):
    """Factor mapping the ``percentile`` luminance of a linear (H, W, 3) image to 1 (1 for a black image)."""
    level = float(np.percentile(luminance(image), percentile))
    return 1.0 / level if level > 0 else 1.0


def tone_map(image, exposure):
    """Linear (H, W, 3) image -> display values in [0, 1]: ``srgb(clip(image * exposure))``."""
    return linear_to_srgb(np.asarray(image, np.float32) * np.float32(exposure))


def relight_strip(svbrdf, *, photo=None, camera=None, max_side=PREVIEW_MAX_SIDE):
    """The ``preview_relight.png`` image: photo, then renderings under each preview light.

    Parameters
    ----------
    svbrdf : SVBRDF
    photo : (H, W, 3) ndarray, optional
        The input flash photo: float linear RGB, or uint8 / uint16 sRGB codes.
        Resized to the panel height.
    camera : Camera, optional
        See :func:`preview_camera`.
    max_side : int
        Long side of a rendered panel.

    Returns
    -------
    (h, w, 3) ndarray of uint8
        sRGB display image, labelled.
    """
    renders = relight(svbrdf, camera, max_side=max_side)
    exposure = display_exposure(renders["input"])
    panels = [(name.replace("_", "-") + " light", tone_map(img, exposure)) for name, img in renders.items()]
    if photo is not None:
        linear = linear_photo(photo)
        height = panels[0][1].shape[0]
        width = max(1, round(linear.shape[1] * height / linear.shape[0]))
        small = cv2.resize(linear, (width, height), interpolation=cv2.INTER_AREA)
        panels.insert(0, ("photo", tone_map(small, display_exposure(linear))))
    return _row(panels)


def maps_sheet(svbrdf, *, max_side=PREVIEW_MAX_SIDE):
    """The ``preview_maps.png`` image, (h, w, 3) uint8: the maps as in their PNGs, side by side, labelled."""
    small, _ = _downscaled(svbrdf, preview_camera(svbrdf.shape), max_side)
    panels = [
        ("diffuse", encode_color(small.diffuse, srgb=True)),
        ("specular", encode_color(small.specular, srgb=True)),
        ("roughness", np.repeat(np.clip(small.roughness, 0, 1)[..., None], 3, axis=-1)),
        ("normal", encode_normal(small.normal, "opengl")),
    ]
    if small.is_anisotropic:
        panels.append(("anisotropy", encode_anisotropy(small.anisotropy, small.anisotropy_rotation)))
    return _row(panels)


def write_previews(svbrdf, folder, *, photo=None, camera=None, max_side=PREVIEW_MAX_SIDE):
    """Write ``preview_relight.png`` and ``preview_maps.png`` (8-bit sRGB) into ``folder``.

    Returns
    -------
    dict
        ``{"preview_relight": Path, "preview_maps": Path}``, keyed by their rows of
        :data:`server.export.RESULT_FILES`.
    """
    folder = pathlib.Path(folder)
    images = {"preview_relight": relight_strip(svbrdf, photo=photo, camera=camera, max_side=max_side),
              "preview_maps": maps_sheet(svbrdf, max_side=max_side)}
    return {key: write_png(folder / file_name(key), image / np.float32(255), bits=8)
            for key, image in images.items()}


def viewer_texture(source, target, *, max_side=1024):
    """Write an 8-bit copy of a map file, long side at most ``max_side``, for viewers on phones.

    Parameters
    ----------
    source : str or Path
        A map PNG of a result folder (8 or 16 bits; sRGB colour maps, linear
        otherwise: the encoding is kept, only the bit depth and size change).
    target : str or Path
        The PNG to write; written to a temporary name in the same folder and
        renamed, so a reader never sees half a file.
    max_side : int
        Longest side in pixels (area-averaged down; never enlarged).

    Returns
    -------
    Path or None
        ``target``, or None if ``source`` cannot be read.
    """
    image = cv2.imread(str(source), cv2.IMREAD_UNCHANGED)
    if image is None:
        return None
    scale = max_side / max(image.shape[:2])
    if scale < 1:
        size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    if image.dtype != np.uint8:
        image = np.round(image.astype(np.float32) * (255.0 / np.iinfo(image.dtype).max)).astype(np.uint8)
    target = pathlib.Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(f".{target.stem}.{os.getpid()}.{threading.get_ident()}{target.suffix}")
    cv2.imwrite(str(partial), image)
    os.replace(partial, target)
    return target


def linear_photo(photo):
    """Validate a photo: (H, W, 3) float linear RGB as float32, or uint8 / uint16 sRGB codes linearised."""
    photo = np.asarray(photo)
    if photo.ndim != 3 or photo.shape[2] != 3:
        raise ValueError(f"photo must have shape (H, W, 3), got {photo.shape}")
    if photo.dtype in (np.uint8, np.uint16):
        return srgb_to_linear(photo)
    if photo.dtype.kind != "f":
        raise ValueError(f"photo must be float linear RGB or uint8/uint16 sRGB, got dtype {photo.dtype}")
    return np.nan_to_num(photo.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)


def _downscaled(svbrdf, camera, max_side):
    """Maps and camera reduced so the long side is at most ``max_side`` (unchanged if already small)."""
    if max_side < 1:
        raise ValueError(f"max_side must be a positive integer, got {max_side!r}")
    small = reduced(svbrdf, max_side)
    if small is svbrdf:
        return svbrdf, camera
    rows, cols = small.shape
    return small, Camera(cols, rows, camera.focal_px * cols / svbrdf.shape[1], camera.distance)


def _row(panels):
    """Labelled [0, 1] panels of equal height side by side, grey gaps between: (h, w, 3) uint8."""
    height = panels[0][1].shape[0]
    gap = np.full((height, _GAP, 3), _GAP_LEVEL, np.uint8)
    parts = []
    for label, image in panels:
        image = np.ascontiguousarray(quantise(image, 8))
        for colour, thickness in (((0, 0, 0), 3), ((255, 255, 255), 1)):
            cv2.putText(image, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, thickness, cv2.LINE_AA)
        parts += [image, gap]
    return np.concatenate(parts[:-1], axis=1)
