"""Capture geometry: the sample plane, the camera and point lights.

World frame (docs/conventions.md): the sample is the plane z = 0; world x runs
along image columns (left to right), world y runs up the image (toward row 0),
z points to the camera. The reference camera looks straight down from
(0, 0, d) with d = 1, so lengths are in units of the camera height. Pixel
centre (row, col) of the reference camera sees the surface point

.. math:: p = ((col - c_x) / f,\\; (c_y - row) / f,\\; 0)

with f the focal length in pixels and (c_x, c_y) = ((W - 1) / 2, (H - 1) / 2).

Rendered images are in *texture space*: pixel [row, col] of a rendering is the
radiance leaving map texel [row, col] (at ``Camera.surface_points()``) toward
the eye position, whatever the eye position is. For the head-on reference camera
that is exactly the photo; for other eye positions it is the sample's
appearance from there, resampled onto the map grid (no reprojection).

A map of any texel size laid on the plane centred on the origin (the
multi-flash maps, the hand-held captures' truth): texel (row, col) is at
``((col - (W - 1) / 2) t, ((H - 1) / 2 - row) t, 0)``
(:func:`texel_to_plane`, :func:`texel_points`).

Examples
--------
>>> cam = Camera.from_fov(width=5, height=3, fov_deg=90.0)
>>> cam.surface_points()[1, 2]      # the centre pixel looks at the origin
array([0., 0., 0.], dtype=float32)
>>> float(cam.surface_points()[1, 4, 0])   # right edge, 90 deg horizontal FOV
1.0
"""

from __future__ import annotations

import dataclasses

import numpy as np

DEFAULT_FOCAL_35MM = 28.0
"""35 mm-equivalent focal length assumed when EXIF does not say (mm)."""


@dataclasses.dataclass(frozen=True)
class Camera:
    """A pinhole camera looking straight down at the sample plane.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    focal_px : float
        Focal length in pixels.
    distance : float
        Height of the camera above the plane (1 by convention).
    """

    width: int
    height: int
    focal_px: float
    distance: float = 1.0

    def __post_init__(self):
        if self.width < 1 or self.height < 1:
            raise ValueError(f"image size must be positive, got {self.width} x {self.height}")
        if not self.focal_px > 0:
            raise ValueError(f"focal_px must be positive, got {self.focal_px}")
        if not self.distance > 0:
            raise ValueError(f"distance must be positive, got {self.distance}")

    @classmethod
    def from_focal_35mm(cls, width, height, focal_35mm=DEFAULT_FOCAL_35MM, distance=1.0):
        """Camera from a 35 mm-equivalent focal length (mm).

        The 36 mm side of the full frame is mapped to the image's long side:
        ``f_px = f35 / 36 * max(width, height)``.
        """
        if not focal_35mm > 0:
            raise ValueError(f"focal_35mm must be positive, got {focal_35mm}")
        return cls(width, height, focal_35mm / 36.0 * max(width, height), distance)

    @classmethod
    def from_fov(cls, width, height, fov_deg, distance=1.0):
        """Camera whose horizontal field of view, edge to edge of the pixel centres, is ``fov_deg``."""
        if not 0 < fov_deg < 180:
            raise ValueError(f"fov_deg must be in (0, 180), got {fov_deg}")
        half_width = (width - 1) / 2.0
        return cls(width, height, half_width / np.tan(np.radians(fov_deg) / 2.0), distance)

    @property
    def position(self):
        """(3,) world position of the camera's centre of projection."""
        return np.array([0.0, 0.0, self.distance], np.float32)

    @property
    def principal_point(self):
        """(c_x, c_y) in pixels: the image centre."""
        return (self.width - 1) / 2.0, (self.height - 1) / 2.0

    def surface_points(self, rows=slice(None), cols=slice(None)):
        """World positions (H, W, 3) of the plane points seen by the pixels.

        ``rows`` and ``cols`` select a window (slices), e.g. one tile.
        """
        cx, cy = self.principal_point
        r = np.arange(self.height, dtype=np.float64)[rows]
        c = np.arange(self.width, dtype=np.float64)[cols]
        scale = self.distance / self.focal_px
        points = np.zeros((r.size, c.size, 3), np.float32)
        points[..., 0] = ((c - cx) * scale)[None, :]
        points[..., 1] = ((cy - r) * scale)[:, None]
        return points

    def scaled(self, factor):
        """The same camera for an image resized by ``factor`` (focal length scales too)."""
        return Camera(max(1, round(self.width * factor)), max(1, round(self.height * factor)),
                      self.focal_px * factor, self.distance)


@dataclasses.dataclass(frozen=True)
class PointLight:
    """An isotropic point light.

    Parameters
    ----------
    position : (3,) array_like
        World position.
    intensity : float or (3,) array_like
        Radiant intensity per RGB channel; the radiance it produces is
        ``f_r * max(0, n . wi) * intensity / r**2``.
    """

    position: tuple
    intensity: tuple = (1.0, 1.0, 1.0)

    def __post_init__(self):
        pos = np.asarray(self.position, np.float64).reshape(-1)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"light position must be 3 finite numbers, got {self.position!r}")
        inten = np.broadcast_to(np.asarray(self.intensity, np.float64), (3,))
        if not np.all(np.isfinite(inten)) or np.any(inten < 0):
            raise ValueError(f"light intensity must be finite and non-negative, got {self.intensity!r}")
        object.__setattr__(self, "position", tuple(float(v) for v in pos))
        object.__setattr__(self, "intensity", tuple(float(v) for v in inten))


def flash_light(camera, intensity=1.0, offset=(0.0, 0.0, 0.0)):
    """The phone flash: a point light at the camera, optionally offset (world units)."""
    return PointLight(tuple(camera.position + np.asarray(offset, np.float32)), intensity)


def texel_to_plane(shape, texel_size):
    """The 3 x 3 map of texel coordinates (col, row, 1) to plane coordinates (x, y, 1), in world units.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the map.
    texel_size : float
        World units per texel.

    Returns
    -------
    (3, 3) float64 ndarray
        ``x = (col - (cols - 1) / 2) t``, ``y = ((rows - 1) / 2 - row) t``.
    """
    rows, cols = shape
    t = float(texel_size)
    return np.array([[t, 0.0, -(cols - 1) / 2.0 * t], [0.0, -t, (rows - 1) / 2.0 * t], [0.0, 0.0, 1.0]])


def texel_points(shape, texel_size):
    """World positions (rows, cols, 3) float32 of the texel centres of a map (z = 0; see :func:`texel_to_plane`)."""
    rows, cols = shape
    points = np.zeros((rows, cols, 3), np.float32)
    points[..., 0] = ((np.arange(cols) - (cols - 1) / 2.0) * texel_size)[None, :]
    points[..., 1] = (((rows - 1) / 2.0 - np.arange(rows)) * texel_size)[:, None]
    return points
