"""Geometry of the monitor rig: sample plane, camera, monitor pose and emission.

Conventions, stated once here (docs/conventions.md, the thesis figure 5.1):

- World frame: the sample is the plane z = 0, x along the texel columns, y up
  the texel rows (toward row 0), z out of the sample. Lengths are metres.
- The camera's centre of projection is ``eye``. Measurements are *rectified*:
  texel [row, col] holds the radiance leaving the world point
  ``points[row, col]`` toward ``eye`` (:func:`sample_points` makes the grid).
- The monitor is the rectangle ``centre + u U + v V``, |u| <= width / 2,
  |v| <= height / 2, with U along its pixel columns (left to right as the
  sample sees it) and V up its pixel rows. Its normal N = U x V points to the
  sample's side (the constructor checks this). Pattern coordinates
  (:mod:`server.fourier.patterns`) are ``x = s (u, v)``, s = 2 pi / width
  (radians per metre), so ``x1`` spans [-pi, pi].
- Emission: a white pixel's radiance along the monitor normal is ``radiance``
  (in the camera's linear units after exposure), falling off with the angle
  theta from the normal as :class:`Emission` (rotationally symmetric,
  1 at theta = 0). Patterns scale it by their grey level.

Examples
--------
>>> rig = default_rig()
>>> x = rig.to_pattern(rig.monitor_centre + 0.5 * rig.monitor_size_m[0] * np.asarray(rig.monitor_u))
>>> np.round(x, 6) + 0.0
array([3.141593, 0.      ])
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .patterns import WINDOW_FRACTION

RESULT_UNITS = ("world frame: sample plane z = 0, x along image columns, y up the image, z out of the sample; "
                "lengths in metres")
"""``conventions.units`` of a rig result's manifest."""


@dataclasses.dataclass(frozen=True)
class Emission:
    """Relative emission of a white monitor pixel against the angle from the monitor normal.

    Parameters
    ----------
    angle_deg : sequence of float
        Increasing angles from 0 (degrees, below 90).
    value : sequence of float
        Relative radiance at those angles, positive, ``value[0] == 1``.
        Linear interpolation between samples; the last value holds beyond.
    """

    angle_deg: tuple
    value: tuple

    def __post_init__(self):
        a = np.asarray(self.angle_deg, np.float64).reshape(-1)
        v = np.asarray(self.value, np.float64).reshape(-1)
        if a.size < 2 or a.shape != v.shape:
            raise ValueError("emission angle_deg and value must be equal-length sequences of at least 2 numbers")
        if a[0] != 0 or np.any(np.diff(a) <= 0) or a[-1] >= 90:
            raise ValueError("emission angle_deg must increase from 0 and stay below 90 degrees")
        if not np.all(np.isfinite(v)) or np.any(v <= 0) or not np.isclose(v[0], 1.0):
            raise ValueError("emission values must be positive with value[0] == 1")
        object.__setattr__(self, "angle_deg", tuple(float(x) for x in a))
        object.__setattr__(self, "value", tuple(float(x) for x in v))

    @classmethod
    def cosine_power(cls, exponent, *, samples=46):
        """``cos(theta) ** exponent`` sampled every 2 degrees up to 89 degrees (0 = no falloff)."""
        if not exponent >= 0:
            raise ValueError(f"exponent must be non-negative, got {exponent!r}")
        a = np.linspace(0.0, 89.0, int(samples))
        return cls(tuple(a), tuple(np.cos(np.radians(a)) ** exponent))

    def __call__(self, cos_theta):
        """Relative emission for direction cosines to the monitor normal (any shape)."""
        theta = np.degrees(np.arccos(np.clip(np.asarray(cos_theta, np.float64), 0.0, 1.0)))
        return np.interp(theta, self.angle_deg, self.value)

    def to_dict(self):
        return {"angle_deg": list(self.angle_deg), "value": list(self.value)}


@dataclasses.dataclass(frozen=True)
class Rig:
    """Calibrated geometry of one rig (see the module notes for the frames).

    Parameters
    ----------
    eye : (3,) array_like
        Camera centre of projection (m).
    monitor_centre : (3,) array_like
        Centre of the monitor's active area (m).
    monitor_u, monitor_v : (3,) array_like
        Unit vectors along the monitor's columns and up its rows (orthogonal).
    monitor_size_m : (float, float)
        Active area (width, height) in metres.
    monitor_px : (int, int)
        Resolution (cols, rows) in pixels.
    emission : Emission
        Angular falloff; default no falloff.
    radiance : float
        Radiance of a white pixel along the normal, in the measurements' units.
    window_fraction : float
        Window sigma as a fraction of the half-extents (:func:`~server.fourier.patterns.window_sigma`).
    radiance_calibrated : bool
        Whether ``radiance`` was measured (the app's emission step against a
        reference card of known albedo, or the simulator's own value): then
        the solved albedos are absolute, else relative (:meth:`result_conventions`).
    """

    eye: tuple
    monitor_centre: tuple
    monitor_u: tuple
    monitor_v: tuple
    monitor_size_m: tuple
    monitor_px: tuple = (1920, 1080)
    emission: Emission = Emission.cosine_power(0.0)
    radiance: float = 1.0
    window_fraction: float = WINDOW_FRACTION
    radiance_calibrated: bool = False

    def __post_init__(self):
        vec = {}
        for name in ("eye", "monitor_centre", "monitor_u", "monitor_v"):
            v = np.asarray(getattr(self, name), np.float64).reshape(-1)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be 3 finite numbers, got {getattr(self, name)!r}")
            vec[name] = v
        u, v = vec["monitor_u"], vec["monitor_v"]
        if abs(np.linalg.norm(u) - 1) > 1e-6 or abs(np.linalg.norm(v) - 1) > 1e-6 or abs(u @ v) > 1e-6:
            raise ValueError("monitor_u and monitor_v must be orthogonal unit vectors")
        if vec["eye"][2] <= 0:
            raise ValueError("eye must be above the sample plane (z > 0)")
        normal = np.cross(u, v)
        if normal @ -vec["monitor_centre"] <= 0:
            raise ValueError("the monitor must face the sample: monitor_u x monitor_v has to point toward the origin")
        size = np.asarray(self.monitor_size_m, np.float64).reshape(-1)
        if size.shape != (2,) or not np.all(size > 0):
            raise ValueError(f"monitor_size_m must be (width, height) > 0, got {self.monitor_size_m!r}")
        px = tuple(int(p) for p in self.monitor_px)
        if len(px) != 2 or min(px) < 2:
            raise ValueError(f"monitor_px must be (cols, rows) >= 2, got {self.monitor_px!r}")
        if not isinstance(self.emission, Emission):
            raise ValueError(f"emission must be an Emission, got {type(self.emission).__name__}")
        if not self.radiance > 0:
            raise ValueError(f"radiance must be positive, got {self.radiance!r}")
        if not 0 < self.window_fraction <= 1:
            raise ValueError(f"window_fraction must be in (0, 1], got {self.window_fraction!r}")
        if not isinstance(self.radiance_calibrated, bool):
            raise ValueError(f"radiance_calibrated must be true or false, got {self.radiance_calibrated!r}")
        for name, v in vec.items():
            object.__setattr__(self, name, tuple(float(c) for c in v))
        object.__setattr__(self, "monitor_size_m", tuple(float(c) for c in size))
        object.__setattr__(self, "monitor_px", px)
        object.__setattr__(self, "radiance", float(self.radiance))

    @property
    def normal(self):
        """(3,) unit monitor normal N = U x V, pointing toward the sample."""
        return np.cross(self.monitor_u, self.monitor_v)

    @property
    def scale(self):
        """s = 2 pi / width: pattern-coordinate radians per metre."""
        return 2 * np.pi / self.monitor_size_m[0]

    @property
    def window_sigma(self):
        """(2,) window standard deviations in pattern coordinates."""
        w, h = self.monitor_size_m
        return np.array([np.pi, np.pi * h / w]) * self.window_fraction

    @property
    def half_extent(self):
        """(2,) half-width and half-height of the monitor in pattern coordinates."""
        w, h = self.monitor_size_m
        return np.array([np.pi, np.pi * h / w])

    def to_pattern(self, points):
        """Pattern coordinates (..., 2) of world points (..., 3) on the monitor plane."""
        d = np.asarray(points, np.float64) - np.asarray(self.monitor_centre)
        return self.scale * np.stack([d @ np.asarray(self.monitor_u), d @ np.asarray(self.monitor_v)], axis=-1)

    def to_world(self, x):
        """World points (..., 3) of pattern coordinates (..., 2)."""
        x = np.asarray(x, np.float64) / self.scale
        return (np.asarray(self.monitor_centre) + x[..., :1] * np.asarray(self.monitor_u)
                + x[..., 1:2] * np.asarray(self.monitor_v))

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    def result_conventions(self):
        """The result manifest's statements for maps solved on this rig: ``albedo_scale`` and ``units``.

        One statement each (:func:`server.export.build_manifest` puts them under
        ``conventions``): albedos are absolute exactly when ``radiance_calibrated``,
        and lengths are metres.
        """
        if self.radiance_calibrated:
            note = ("absolute: the rig's white radiance was calibrated (against a reference card of known "
                    "albedo, or exactly known in a simulation), so albedos are reflectances")
        else:
            note = ("relative: the rig's white radiance was not calibrated, so albedos are known up to one "
                    "common factor (the ratio of the true white radiance to the rig's radiance value)")
        return {"albedo_scale": {"calibrated": self.radiance_calibrated, "note": note},
                "units": RESULT_UNITS}

    def to_dict(self):
        """JSON-ready description (``Rig.from_dict`` inverts it)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out = {k: (list(v) if isinstance(v, tuple) else v) for k, v in out.items()}
        out["emission"] = self.emission.to_dict()
        return out

    @classmethod
    def from_dict(cls, data):
        try:
            data = dict(data)
            data["emission"] = Emission(**data["emission"]) if "emission" in data else Emission.cosine_power(0.0)
            return cls(**data)
        except (TypeError, KeyError) as exc:
            raise ValueError(f"not a rig description: {exc}") from None


def default_rig(*, camera_deg=45.0, camera_distance_m=0.5, monitor_deg=45.0, monitor_distance_m=0.35,
                monitor_size_m=(0.531, 0.299), monitor_px=(1920, 1080), emission_exponent=2.0, radiance=1.0,
                radiance_calibrated=False):
    """A 24-inch 16:9 monitor and a camera on opposite sides of the sample, facing each other's mirror image.

    The camera looks at the origin from ``camera_deg`` off the normal on the -y
    side; the monitor's centre sits ``monitor_distance_m`` from the origin,
    ``monitor_deg`` off the normal on the +y side, facing the origin, with its
    columns along world +x. With equal angles the flat sample's mirror image of
    the camera lies at the monitor's centre.
    """
    a, b = np.radians(camera_deg), np.radians(monitor_deg)
    eye = camera_distance_m * np.array([0.0, -np.sin(a), np.cos(a)])
    centre = monitor_distance_m * np.array([0.0, np.sin(b), np.cos(b)])
    return Rig(eye=tuple(eye), monitor_centre=tuple(centre), monitor_u=(1.0, 0.0, 0.0),
               monitor_v=(0.0, -np.cos(b), np.sin(b)), monitor_size_m=monitor_size_m, monitor_px=monitor_px,
               emission=Emission.cosine_power(emission_exponent), radiance=radiance,
               radiance_calibrated=radiance_calibrated)


def sample_points(shape, size_m):
    """World positions (rows, cols, 3) float32 of a texel grid centred on the origin.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols).
    size_m : float
        Width of the grid (metres); texels are square, ``size_m / cols`` wide.
    """
    rows, cols = (int(v) for v in shape)
    if rows < 1 or cols < 1 or not size_m > 0:
        raise ValueError(f"shape must be positive and size_m > 0, got {shape!r}, {size_m!r}")
    h = size_m / cols
    pts = np.zeros((rows, cols, 3), np.float32)
    pts[..., 0] = ((np.arange(cols) - (cols - 1) / 2) * h)[None, :]
    pts[..., 1] = (((rows - 1) / 2 - np.arange(rows)) * h)[:, None]
    return pts
