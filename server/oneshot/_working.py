"""The working image: the flash photo reduced to the size the fit works at, and its plane coordinates.

Geometry (docs/conventions.md): the camera looks straight down from
``(0, 0, d)``; a pixel's surface point is ``camera.surface_points()``, and a
point ``(x, y)`` of the sample plane is seen at the pixel ``(row, col) =
(c_y - y f / d, c_x + x f / d)`` (principal point ``(c_x, c_y)``, focal
length f in pixels). :func:`_pixel_offset` and :func:`_offset_pixel` convert
between the two; the set-up uses them for the mirror point of the flash,
given as a pixel or fitted as a world offset.
"""

from __future__ import annotations

import cv2
import numpy as np

from server.material import Camera

WORKING_SIDE = 256
"""Default long side of the working image (px)."""


def working_photo(photo, camera, working_side):
    """The photo area-averaged so that its long side is at most ``working_side``; returns (image, camera, scale)."""
    rows, cols = photo.shape[:2]
    scale = min(1.0, working_side / max(rows, cols))
    if scale >= 1.0:
        return np.ascontiguousarray(photo, np.float32), camera, 1.0
    size = (max(1, round(cols * scale)), max(1, round(rows * scale)))
    small = cv2.resize(np.asarray(photo, np.float32), size, interpolation=cv2.INTER_AREA)
    scale = size[0] / cols
    return small, Camera(size[0], size[1], camera.focal_px * scale, camera.distance), scale


def _pixel_offset(pixel, camera):
    """World (x, y) of the surface point seen at the (row, col) ``pixel`` of ``camera``'s photo."""
    row, col = (float(v) for v in pixel)
    cx, cy = camera.principal_point
    return ((col - cx) / camera.focal_px * camera.distance, (cy - row) / camera.focal_px * camera.distance)


def _offset_pixel(offset, camera):
    """(row, col) pixel of ``camera``'s photo that sees the surface point at world ``offset`` (x, y)."""
    cx, cy = camera.principal_point
    return (cy - offset[1] * camera.focal_px / camera.distance, cx + offset[0] * camera.focal_px / camera.distance)
