"""The registered photos of a multi-flash capture, on the maps' texel grid.

Registration (:mod:`server.multiflash._register`) turns the photos into one
:class:`Observations`; the photometric fit (:mod:`server.multiflash._fit`)
reads nothing else.

World frame (docs/conventions.md): the sample is the plane z = 0, x along
the map's columns (left to right), y up its rows (toward row 0), z toward
the cameras; the map's centre is the origin. Texel (row, col) is the plane
point ``((col - (W - 1) / 2) t, ((H - 1) / 2 - row) t, 0)`` with t the
texel size. Lengths are metres where the geometry was given
(``capture.json``), else units of the reference photo's camera distance to
the map's centre (the scene is known up to one scale, which the flash
intensity absorbs). Cameras follow OpenCV's axes: ``R`` maps world to camera
coordinates, ``x_cam = R (X - C)``, x right, y down, z along the view.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from server.material.geometry import texel_points

__all__ = ["Observations"]


@dataclasses.dataclass
class Observations:
    """N photos resampled onto one (H, W) texel grid, with each photo's camera and flash.

    Attributes
    ----------
    images : (N, H, W, 3) ndarray of float32
        Linear RGB of every photo at every texel, at the photo's own exposure
        (vignetting divided out where known); meaningless where ``seen`` is 0.
    seen : (N, H, W) ndarray of float32
        Weight in [0, 1] of each observation: 0 where the photo does not see
        the texel (outside its frame, masked), falling to 0 toward its edge.
    clipped : (N, H, W) ndarray of bool
        Observations with a channel at the clip level: lower bounds, not data.
    texel_size : float
        World units per texel.
    eyes : (N, 3) ndarray of float64
        Camera centres.
    lights : (N, 3) ndarray of float64
        Flash positions (at the camera plus the nominal flash offset, or as given).
    rotations : (N, 3, 3) ndarray of float64
        World-to-camera rotations; a flash offset ``o`` in camera axes puts the
        flash at ``eye + R.T @ o``.
    lights_known : bool
        The flash positions were given (``capture.json``); nothing to fit.
    exposures : (N,) ndarray of float64
        Relative exposure of each photo (EXIF, or ones): the starting values.
    names : tuple of str
        Photo names, for reports.
    units : str
        ``"m"`` or ``"reference distance"``.
    guide : (H, W, 3) ndarray of float32, optional
        The no-flash guide photo on the grid (linear).
    guide_seen : (H, W) ndarray of float32, optional
        Its weight, as ``seen``.
    radii : (N, H, W) ndarray of float32, optional
        Distance of each observation's pixel from its photo's centre, in
        half-diagonals (for a vignetting model).
    """

    images: np.ndarray
    seen: np.ndarray
    clipped: np.ndarray
    texel_size: float
    eyes: np.ndarray
    lights: np.ndarray
    rotations: np.ndarray
    lights_known: bool = False
    exposures: np.ndarray | None = None
    names: tuple = ()
    units: str = "reference distance"
    guide: np.ndarray | None = None
    guide_seen: np.ndarray | None = None
    radii: np.ndarray | None = None

    def __post_init__(self):
        n, rows, cols, _ = np.shape(self.images)
        if np.shape(self.seen) != (n, rows, cols) or np.shape(self.clipped) != (n, rows, cols):
            raise ValueError(f"seen and clipped must be {(n, rows, cols)}, got {np.shape(self.seen)} and "
                             f"{np.shape(self.clipped)}")
        for name in ("eyes", "lights"):
            if np.shape(getattr(self, name)) != (n, 3):
                raise ValueError(f"{name} must be ({n}, 3), got {np.shape(getattr(self, name))}")
        if np.shape(self.rotations) != (n, 3, 3):
            raise ValueError(f"rotations must be ({n}, 3, 3), got {np.shape(self.rotations)}")
        if self.exposures is None:
            self.exposures = np.ones(n)
        if not self.names:
            self.names = tuple(f"photo {i + 1}" for i in range(n))

    @property
    def count(self):
        """Number of photos N."""
        return self.images.shape[0]

    @property
    def shape(self):
        """(H, W) of the texel grid."""
        return self.images.shape[1:3]

    def points(self):
        """World positions (H, W, 3) of the texel centres (:func:`server.material.geometry.texel_points`)."""
        return texel_points(self.shape, self.texel_size)

    def resized(self, shape):
        """The same observations on a grid of ``shape`` (H, W) covering the same square (area averaging)."""
        rows, cols = shape
        factor = self.shape[1] / cols
        size = (cols, rows)

        def each(stack, interpolation=cv2.INTER_AREA):
            return np.stack([cv2.resize(np.ascontiguousarray(a), size, interpolation=interpolation) for a in stack])

        seen = each(self.seen.astype(np.float32))
        clipped = each(self.clipped.astype(np.float32)) > 0
        guide = None if self.guide is None else cv2.resize(self.guide, size, interpolation=cv2.INTER_AREA)
        guide_seen = None if self.guide_seen is None else cv2.resize(self.guide_seen, size,
                                                                      interpolation=cv2.INTER_AREA)
        radii = None if self.radii is None else each(self.radii, cv2.INTER_LINEAR)
        return dataclasses.replace(self, images=each(self.images), seen=seen, clipped=clipped,
                                   texel_size=self.texel_size * factor, guide=guide, guide_seen=guide_seen,
                                   radii=radii)
