"""Synthetic phone captures of a material: flash photo, no-flash guide, held-out shots.

Conventions, stated once here (geometry as in :mod:`server.material.geometry`):

- The camera looks straight down from (0, 0, 1); renders are in texture space
  (pixel [row, col] is texel [row, col]), so the head-on flash render *is* the
  photo. Lengths are in units of the camera height.
- Renders (``*_clean``, held-out images) are linear radiance straight from
  :func:`server.material.render` with the recorded light intensities, before
  any exposure or degradation. Photos (``flash``, ``noflash``) are what a
  loader gets from the written files: float32 linear RGB in [0, 1], made by
  the photo pipeline of :mod:`server.synth.degradations` (auto exposure,
  misalignment of the no-flash shot, vignetting, noise, clipping, tone curve,
  quantisation, JPEG), whose module notes also state the ``homography``
  convention.
- The no-flash guide light is a :class:`DomeLight`: many point lights on a
  large hemisphere, standing for a soft, smoothly graded room light.

Examples
--------
>>> from server.synth import MATERIALS, synth_capture
>>> from server.material import Camera
>>> cam = Camera.from_focal_35mm(32, 24)
>>> cap = synth_capture(MATERIALS["paint"]((24, 32), rng=0), camera=cam, rng=0, n_heldout=1)
>>> cap.flash.shape, cap.flash.dtype, len(cap.heldout)
((24, 32, 3), dtype('float32'), 1)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.material import render
from server.material.geometry import Camera, PointLight, flash_light
from server.material.svbrdf import SVBRDF
from server.synth._noise import as_generator
from server.synth.degradations import Degradations, decode_photo, develop, encode_photo, random_homography

_RENDER_CHUNK = 8
"""Dome lights rendered per call (bounds the (L, H, W, 3) intermediate)."""


@dataclasses.dataclass(frozen=True)
class DomeLight:
    """Soft guide light: point lights on a hemisphere standing for a graded sky.

    The hemisphere of radius ``radius`` is centred on the sample; ``n_lights``
    directions follow a Fibonacci spiral (equal solid angles
    :math:`\\Delta\\Omega = 2\\pi / N`). The dome radiance is

    .. math:: L(\\omega) = L_0 \\, (1 + c\\, \\omega \\cdot d)

    with d the direction of the brightest part (a window or ceiling lamp) and
    contrast c < 1, so the lighting is soft but directional enough to show the
    normal shading. Light i gets the intensity
    :math:`L(\\omega_i)\\,\\Delta\\Omega\\,R^2`, which gives a texel at the
    origin the irradiance of the continuous dome.

    A GGX lobe narrower than the light spacing would show every point light as
    a separate glint, so the guide is rendered with a widened specular lobe,
    :math:`\\alpha' = \\sqrt{\\alpha^2 + \\theta^2}` with
    :math:`\\theta = \\arccos(1 - \\Delta\\Omega / 2\\pi)` the angular radius
    of the patch of sky each light stands for (the sphere-light widening of
    Karis, "Real shading in Unreal Engine 4", 2013): the dome's reflection
    is blurred by about one light spacing, the diffuse part is exact up to
    the discretisation.

    Parameters
    ----------
    n_lights : int
        Number of point lights.
    radius : float
        Dome radius (camera heights); large against the sample so every texel
        sees nearly the same sky.
    elevation_deg, azimuth_deg : float
        Direction d of the brightest part of the dome (azimuth from world +x
        toward +y).
    contrast : float in [0, 1)
        c above; 0 is a uniform sky.
    radiance : float
        L_0, the mean sky radiance (the photo is auto-exposed anyway).
    """

    n_lights: int = 32
    radius: float = 20.0
    elevation_deg: float = 55.0
    azimuth_deg: float = 120.0
    contrast: float = 0.6
    radiance: float = 1.0

    def __post_init__(self):
        if int(self.n_lights) < 1:
            raise ValueError(f"n_lights must be >= 1, got {self.n_lights!r}")
        if not self.radius > 0:
            raise ValueError(f"radius must be positive, got {self.radius!r}")
        if not 0 <= self.contrast < 1:
            raise ValueError(f"contrast must be in [0, 1), got {self.contrast!r}")
        if not self.radiance > 0:
            raise ValueError(f"radiance must be positive, got {self.radiance!r}")

    @property
    def patch_radius(self):
        """Angular radius (radians) of the sky patch one light stands for."""
        return float(np.arccos(1.0 - 1.0 / self.n_lights))

    def directions(self):
        """(N, 3) unit directions of the lights (z > 0), a Fibonacci spiral."""
        k = np.arange(self.n_lights) + 0.5
        z = 1.0 - k / self.n_lights
        phi = np.pi * (3.0 - np.sqrt(5.0)) * k
        s = np.sqrt(1.0 - z**2)
        return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)

    def lights(self):
        """The point lights, a list of :class:`PointLight`."""
        el, az = np.radians(self.elevation_deg), np.radians(self.azimuth_deg)
        bright = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        dirs = self.directions()
        power = self.radiance * (1.0 + self.contrast * dirs @ bright) * (2.0 * np.pi / self.n_lights) * self.radius**2
        return [PointLight(tuple(self.radius * d), float(p)) for d, p in zip(dirs, power)]

    def widened(self, material):
        """``material`` with the GGX roughness widened for this dome (see the class notes)."""
        alpha = material.roughness.astype(np.float64) ** 2
        alpha = np.sqrt(alpha**2 + self.patch_radius**2)
        return material.replace(roughness=np.sqrt(np.minimum(alpha, 1.0)).astype(np.float32))

    def render(self, material, points, eye):
        """Linear radiance (H, W, 3) of ``material`` lit by the whole dome."""
        soft = self.widened(material)
        lights = self.lights()
        total = np.zeros(points.shape[:2] + (3,), np.float64)
        for start in range(0, len(lights), _RENDER_CHUNK):
            total += render(soft, points, eye, lights[start:start + _RENDER_CHUNK]).sum(axis=0, dtype=np.float64)
        return total.astype(np.float32)


@dataclasses.dataclass(frozen=True)
class HeldOut:
    """One held-out shot: eye position, light and the clean texture-space render (H, W, 3)."""

    eye: tuple
    light: PointLight
    image: np.ndarray


@dataclasses.dataclass
class SynthCapture:
    """A synthetic capture with its ground truth.

    Attributes
    ----------
    material : SVBRDF
        Ground-truth maps (``metadata`` has family, params and seed).
    camera : Camera
        The reference camera (d = 1).
    flash_light : PointLight
        The flash (at the camera plus ``flash_offset``).
    dome : DomeLight
        The no-flash guide light.
    degradations : Degradations
    flash, noflash : (H, W, 3) float32 ndarray
        The photos as a loader sees them: linear, in [0, 1].
    flash_clean, noflash_clean : (H, W, 3) float32 ndarray
        Clean linear renders (no exposure, aligned, unclipped).
    flash_exposure, noflash_exposure : float
        Auto-exposure scales applied to the clean renders.
    homography : (3, 3) float64 ndarray
        Flash-photo to no-flash-photo pixel mapping (identity when aligned).
    heldout : list of HeldOut
    files : dict
        Photo file name -> encoded bytes (``flash.jpg``, ``noflash.jpg``, or ``.png``).
    """

    material: SVBRDF
    camera: Camera
    flash_light: PointLight
    dome: DomeLight
    degradations: Degradations
    flash: np.ndarray
    noflash: np.ndarray
    flash_clean: np.ndarray
    noflash_clean: np.ndarray
    flash_exposure: float
    noflash_exposure: float
    homography: np.ndarray
    heldout: list
    files: dict


def heldout_geometry(n, *, intensity=1.0):
    """Default held-out shots: ``n`` (eye, PointLight) pairs around the sample.

    Eyes sit 1.5 camera heights from the origin at 55 deg elevation, at
    azimuths ``45 + 360 k / n`` deg. Even shots put the light opposite the eye
    (45 deg elevation, distance 1.5: the mirror direction, highlights in
    view), odd shots 90 deg to the side (30 deg elevation, distance 2: mostly
    diffuse and normal shading). Light intensities are ``intensity * r**2``,
    so the irradiance at normal incidence matches a flash of ``intensity`` at
    distance 1.
    """
    if int(n) < 0:
        raise ValueError(f"n must be non-negative, got {n!r}")
    shots = []
    for k in range(int(n)):
        az = np.radians(45.0) + 2.0 * np.pi * k / n
        eye = 1.5 * _direction(np.radians(55.0), az)
        if k % 2 == 0:
            dist, light = 1.5, 1.5 * _direction(np.radians(45.0), az + np.pi)
        else:
            dist, light = 2.0, 2.0 * _direction(np.radians(30.0), az + np.pi / 2)
        shots.append((tuple(float(v) for v in eye), PointLight(tuple(light), intensity * dist**2)))
    return shots


def _direction(elevation, azimuth):
    return np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])


def synth_capture(material, *, camera=None, rng=None, degrade=True, n_heldout=4, flash_offset=(0.0, 0.0, 0.0),
                  light_intensity=1.0, dome=None):
    """Render a flash / no-flash capture of ``material`` as a hand-held phone would take it.

    Parameters
    ----------
    material : SVBRDF
        Ground-truth maps, (H, W) = the photo size (e.g. from :data:`MATERIALS`).
    camera : Camera, optional
        Must match the map size; default ``Camera.from_focal_35mm(W, H)``
        (28 mm equivalent).
    rng : Generator or int, optional
        Drives the misalignment and the sensor noise.
    degrade : bool or Degradations
        True: the default :class:`Degradations`; False: ``Degradations.none()``.
    n_heldout : int
        Number of held-out shots (:func:`heldout_geometry`).
    flash_offset : (3,) float
        Flash position relative to the camera (camera heights).
    light_intensity : float
        Flash intensity (held-out lights are scaled from it).
    dome : DomeLight, optional
        Guide light; default ``DomeLight()``.

    Returns
    -------
    SynthCapture
    """
    if not isinstance(material, SVBRDF):
        raise ValueError(f"material must be an SVBRDF, got {type(material).__name__}")
    rows, cols = material.shape
    camera = Camera.from_focal_35mm(cols, rows) if camera is None else camera
    if not isinstance(camera, Camera) or (camera.height, camera.width) != (rows, cols):
        raise ValueError(f"camera must be a Camera of the map size {cols} x {rows}, got {camera!r}")
    if degrade is True:
        degrade = Degradations()
    elif degrade is False:
        degrade = Degradations.none()
    elif not isinstance(degrade, Degradations):
        raise ValueError(f"degrade must be a bool or a Degradations, got {type(degrade).__name__}")
    if not (isinstance(n_heldout, (int, np.integer)) and n_heldout >= 0):
        raise ValueError(f"n_heldout must be a non-negative int, got {n_heldout!r}")
    dome = DomeLight() if dome is None else dome
    if not isinstance(dome, DomeLight):
        raise ValueError(f"dome must be a DomeLight, got {type(dome).__name__}")
    rng = as_generator(rng)

    points = camera.surface_points()
    eye = camera.position
    flash = flash_light(camera, light_intensity, flash_offset)
    flash_clean = render(material, points, eye, flash)
    noflash_clean = dome.render(material, points, eye)
    homography = random_homography((rows, cols), rng, max_shift_px=degrade.misalign_px,
                                   max_rotation_deg=degrade.misalign_deg)
    files, photos, exposures = {}, {}, {}
    for name, clean, warp in (("flash", flash_clean, None), ("noflash", noflash_clean, homography)):
        exposures[name] = degrade.exposure_mean / max(float(np.mean(clean, dtype=np.float64)), 1e-12)
        raw = develop(clean * exposures[name], degrade, rng, homography=warp)
        data = encode_photo(raw, degrade, camera)
        files[name + degrade.extension] = data
        photos[name] = decode_photo(data, srgb=degrade.srgb, bits=degrade.bits)
    heldout = [HeldOut(e, light, render(material, points, np.asarray(e, np.float32), light))
               for e, light in heldout_geometry(n_heldout, intensity=light_intensity)]
    return SynthCapture(material=material, camera=camera, flash_light=flash, dome=dome, degradations=degrade,
                        flash=photos["flash"], noflash=photos["noflash"], flash_clean=flash_clean,
                        noflash_clean=noflash_clean, flash_exposure=exposures["flash"],
                        noflash_exposure=exposures["noflash"], homography=homography, heldout=heldout,
                        files=files)
