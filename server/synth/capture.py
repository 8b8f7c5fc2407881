"""Synthetic phone captures of a material: flash photo, no-flash guide, held-out shots.

Conventions, stated once here (geometry as in :mod:`server.material.geometry`):

- The camera looks straight down from (0, 0, 1); renders are in texture space
  (pixel [row, col] is texel [row, col]), so the head-on flash render *is* the
  photo. Lengths are in units of the camera height.
- Renders (``*_clean``, held-out images) are linear radiance straight from
  :func:`server.material.render` with the recorded light intensities, before
  any exposure or degradation. Photos (``flash``, ``noflash``) are what a
  loader gets from the written files: float32 linear RGB in [0, 1], i.e. the
  decoded file passed through the inverse sRGB curve when the tone curve is on.
- Photo pipeline, in this order (each step switchable in :class:`Degradations`):
  auto exposure (the mean linear value of the shot becomes
  ``exposure_mean``), hand-held misalignment (no-flash shot only), vignetting,
  Poisson-Gaussian sensor noise, clipping at 1, sRGB tone curve, quantisation
  to ``bits`` and JPEG compression. A photo file always holds a clipped,
  quantised image; the clean renders keep everything above 1.
- Misalignment: ``homography`` H (3 x 3) maps pixel coordinates (x = col,
  y = row) of the flash photo to those of the no-flash photo: the surface point
  seen at p in the flash photo is seen at H p in the no-flash photo. The
  no-flash photo is ``cv2.warpPerspective(clean, H, (W, H))`` with reflected
  borders; ``cv2.warpPerspective(noflash, H, (W, H), flags=cv2.WARP_INVERSE_MAP)``
  aligns it back. (:func:`server.capture.align_pair` estimates the inverse,
  no-flash to flash, so its homography should approach ``inv(H)``.)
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
import io
import json
import os

import cv2
import numpy as np
from PIL import ExifTags, Image

from server.capture import linear_to_srgb, srgb_to_linear
from server.material import render
from server.material.geometry import Camera, PointLight, flash_light
from server.material.svbrdf import MAP_NAMES, SVBRDF
from server.synth._noise import as_generator

FORMAT_VERSION = 1
"""Version of the capture folder layout written by :func:`write_capture`."""

_RENDER_CHUNK = 8
"""Dome lights rendered per call (bounds the (L, H, W, 3) intermediate)."""


@dataclasses.dataclass(frozen=True)
class Degradations:
    """Phone-like degradations of the two photos; each one can be switched off.

    Parameters
    ----------
    exposure_mean : float
        Auto exposure: each clean render is scaled so that its mean linear
        value (over pixels and channels, before vignetting, noise and
        clipping) is this; 0.18 is photographic mid-grey (sRGB ~118/255).
    vignetting : float in [0, 1)
        Relative light loss at the image corners, ``1 - k rho**2`` with rho the
        distance from the centre over the centre-to-corner distance; 0 is off.
    photons : float or None
        Expected photo-electrons at linear value 1 (Poisson shot noise); a
        phone at base ISO collects a few thousand. None is off.
    read_noise : float
        Standard deviation of the Gaussian read noise (linear units); 0 is off.
    srgb : bool
        Store the photos through the sRGB tone curve (else linear values).
    bits : {8, 16}
        Quantisation of the photo files (16 requires ``jpeg_quality=None``).
    jpeg_quality : int or None
        Pillow JPEG quality (1..95) of the photo files; None writes PNG.
    misalign_px : float
        Largest translation of the no-flash shot (pixels); with
        ``misalign_deg`` it also bounds the perspective term, which moves the
        image corners by up to ``misalign_px / 2``. 0 (with ``misalign_deg`` 0)
        is off.
    misalign_deg : float
        Largest in-plane rotation of the no-flash shot (degrees).
    """

    exposure_mean: float = 0.18
    vignetting: float = 0.3
    photons: float | None = 2000.0
    read_noise: float = 0.002
    srgb: bool = True
    bits: int = 8
    jpeg_quality: int | None = 90
    misalign_px: float = 3.0
    misalign_deg: float = 1.0

    def __post_init__(self):
        if not self.exposure_mean > 0:
            raise ValueError(f"exposure_mean must be positive, got {self.exposure_mean!r}")
        if not 0 <= self.vignetting < 1:
            raise ValueError(f"vignetting must be in [0, 1), got {self.vignetting!r}")
        if self.photons is not None and not self.photons > 0:
            raise ValueError(f"photons must be positive or None, got {self.photons!r}")
        if not self.read_noise >= 0:
            raise ValueError(f"read_noise must be non-negative, got {self.read_noise!r}")
        if self.bits not in (8, 16):
            raise ValueError(f"bits must be 8 or 16, got {self.bits!r}")
        if self.jpeg_quality is not None:
            if not 1 <= self.jpeg_quality <= 95:
                raise ValueError(f"jpeg_quality must be in 1..95 or None, got {self.jpeg_quality!r}")
            if self.bits != 8:
                raise ValueError("jpeg_quality requires bits=8 (JPEG is 8-bit)")
        if not (self.misalign_px >= 0 and self.misalign_deg >= 0):
            raise ValueError(f"misalign_px and misalign_deg must be non-negative, got "
                             f"{self.misalign_px!r}, {self.misalign_deg!r}")

    @classmethod
    def none(cls, *, exposure_mean=0.18):
        """No degradation: auto exposure only, linear 16-bit PNG photos, aligned shots."""
        return cls(exposure_mean=exposure_mean, vignetting=0.0, photons=None, read_noise=0.0, srgb=False,
                   bits=16, jpeg_quality=None, misalign_px=0.0, misalign_deg=0.0)

    @property
    def extension(self):
        """File extension of the photos: ``.jpg`` or ``.png``."""
        return ".png" if self.jpeg_quality is None else ".jpg"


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


def random_homography(shape, rng, *, max_shift_px=3.0, max_rotation_deg=1.0):
    """A random small hand-held motion: rotation about the centre, shift and a slight tilt.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols) of the image.
    rng : Generator or int
    max_shift_px : float
        Translation drawn uniformly from the disc of this radius (pixels).
    max_rotation_deg : float
        Rotation drawn uniformly from +-this (degrees).

    Returns
    -------
    (3, 3) float64 ndarray
        H with H[2, 2] = 1, mapping (col, row, 1) of the reference to the moved
        image; the perspective terms move the corners by up to
        ``max_shift_px / 2``. Identity when both bounds are 0.
    """
    rng = as_generator(rng)
    rows, cols = shape
    if max_shift_px == 0 and max_rotation_deg == 0:
        return np.eye(3)
    cx, cy = (cols - 1) / 2.0, (rows - 1) / 2.0
    angle = np.radians(rng.uniform(-max_rotation_deg, max_rotation_deg))
    radius = max_shift_px * np.sqrt(rng.uniform())
    heading = rng.uniform(0.0, 2.0 * np.pi)
    # Perspective term p: x' ~ x / (1 + p x) moves a corner at distance c by ~ p c**2.
    corner = np.hypot(cx, cy)
    tilt = rng.uniform(-1.0, 1.0, 2) * 0.5 * max_shift_px / (np.sqrt(2.0) * corner**2)
    centre = np.array([[1.0, 0.0, cx], [0.0, 1.0, cy], [0.0, 0.0, 1.0]])
    motion = np.array([[np.cos(angle), -np.sin(angle), radius * np.cos(heading)],
                       [np.sin(angle), np.cos(angle), radius * np.sin(heading)],
                       [tilt[0], tilt[1], 1.0]])
    h = centre @ motion @ np.linalg.inv(centre)
    return h / h[2, 2]


def vignette(shape, strength):
    """Multiplicative vignetting (rows, cols) float32: ``1 - strength * rho**2``."""
    rows, cols = shape
    r = np.arange(rows) - (rows - 1) / 2.0
    c = np.arange(cols) - (cols - 1) / 2.0
    rho2 = (r[:, None] ** 2 + c[None, :] ** 2) / max(r[0] ** 2 + c[0] ** 2, 1e-12)
    return (1.0 - strength * rho2).astype(np.float32)


def develop(exposed, degrade, rng, *, homography=None):
    """Sensor side of the pipeline: misalignment, vignetting, noise, clipping.

    Parameters
    ----------
    exposed : (H, W, 3) float ndarray
        Exposure-scaled linear image.
    degrade : Degradations
    rng : Generator
    homography : (3, 3) ndarray, optional
        Warp of a hand-held shot (see the module notes).

    Returns
    -------
    (H, W, 3) float32 ndarray
        Linear values clipped to [0, 1] (before the tone curve and quantisation).
    """
    img = np.asarray(exposed, np.float32)
    rows, cols = img.shape[:2]
    if homography is not None and not np.allclose(homography, np.eye(3)):
        img = cv2.warpPerspective(img, homography, (cols, rows), flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_REFLECT)
    if degrade.vignetting > 0:
        img = img * vignette((rows, cols), degrade.vignetting)[..., None]
    img = np.maximum(img, 0.0)
    if degrade.photons is not None:
        img = (rng.poisson(img.astype(np.float64) * degrade.photons) / degrade.photons).astype(np.float32)
    if degrade.read_noise > 0:
        img = img + rng.normal(0.0, degrade.read_noise, img.shape).astype(np.float32)
    return np.clip(img, 0.0, 1.0).astype(np.float32)


def _exif(camera):
    exif = Image.Exif()
    exif[ExifTags.Base.Make] = "synthetic"
    exif[ExifTags.Base.Model] = "server.synth"
    focal_35mm = camera.focal_px * 36.0 / max(camera.width, camera.height)
    exif.get_ifd(ExifTags.IFD.Exif)[ExifTags.Base.FocalLengthIn35mmFilm] = int(round(focal_35mm))
    return exif


def encode_photo(linear, degrade, camera):
    """Tone curve, quantisation and compression: the bytes of the photo file.

    8-bit photos are written by Pillow with EXIF Make, Model and
    FocalLengthIn35mmFilm (rounded to whole mm); 16-bit PNGs by OpenCV, without
    EXIF (the focal length is in ``capture.json``).
    """
    values = linear_to_srgb(linear) if degrade.srgb else linear
    top = 2**degrade.bits - 1
    q = np.round(np.clip(values, 0.0, 1.0) * top)
    if degrade.bits == 16:
        ok, data = cv2.imencode(".png", cv2.cvtColor(q.astype(np.uint16), cv2.COLOR_RGB2BGR))
        if not ok:
            raise RuntimeError("PNG encoding failed")
        return data.tobytes()
    buf = io.BytesIO()
    image = Image.fromarray(q.astype(np.uint8), "RGB")
    if degrade.jpeg_quality is None:
        image.save(buf, "PNG", exif=_exif(camera))
    else:
        image.save(buf, "JPEG", quality=int(degrade.jpeg_quality), exif=_exif(camera))
    return buf.getvalue()


def decode_photo(data, *, srgb, bits=8):
    """Photo file bytes -> (H, W, 3) float32 linear in [0, 1] (inverse sRGB when ``srgb``).

    8-bit files are decoded by Pillow, 16-bit PNGs by OpenCV.
    """
    if bits == 16:
        arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if arr is None or arr.dtype != np.uint16 or arr.ndim != 3:
            raise ValueError("data is not a 16-bit RGB PNG")
        codes = cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
    else:
        with Image.open(io.BytesIO(data)) as image:
            codes = np.asarray(image.convert("RGB"))
    return np.asarray(srgb_to_linear(codes) if srgb else codes / np.float32(np.iinfo(codes.dtype).max), np.float32)


def _write_linear_png(path, image):
    """16-bit PNG of a linear image scaled by its maximum; returns that maximum."""
    top = float(max(np.max(image), 1e-12))
    q = np.round(np.clip(image / top, 0.0, 1.0) * 65535.0).astype(np.uint16)
    if not cv2.imwrite(path, cv2.cvtColor(q, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return top


def _read_linear_png(path, top):
    arr = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise OSError(f"could not read {path}")
    return (cv2.cvtColor(arr, cv2.COLOR_BGR2RGB).astype(np.float64) / 65535.0 * top).astype(np.float32)


def _light_json(light):
    return {"position": list(light.position), "intensity": list(light.intensity)}


def write_capture(capture, folder):
    """Write a capture folder.

    Layout: ``flash.jpg`` and ``noflash.jpg`` (``.png`` without JPEG), the
    photos; ``flash_clean.png``, ``noflash_clean.png`` and ``heldout_XX.png``,
    16-bit linear PNGs of the clean renders, each scaled by its maximum (the
    ``png_max`` in the manifest: radiance = value / 65535 * png_max);
    ``gt/<map>.npy``, the exact float32 ground-truth maps; ``capture.json``,
    the manifest (geometry, lights, exposure, homography, degradations,
    material provenance, conventions).

    Parameters
    ----------
    capture : SynthCapture
    folder : str or os.PathLike
        Created if missing; existing files of the same names are overwritten.

    Returns
    -------
    str
        The folder.
    """
    if not isinstance(capture, SynthCapture):
        raise ValueError(f"capture must be a SynthCapture, got {type(capture).__name__}")
    folder = os.fspath(folder)
    os.makedirs(os.path.join(folder, "gt"), exist_ok=True)
    for name, data in capture.files.items():
        with open(os.path.join(folder, name), "wb") as fh:
            fh.write(data)
    for name, arr in capture.material.maps().items():
        np.save(os.path.join(folder, "gt", name + ".npy"), arr)
    cam = capture.camera
    ext = capture.degradations.extension
    flash_max = _write_linear_png(os.path.join(folder, "flash_clean.png"), capture.flash_clean)
    noflash_max = _write_linear_png(os.path.join(folder, "noflash_clean.png"), capture.noflash_clean)
    heldout = []
    for k, shot in enumerate(capture.heldout):
        file = f"heldout_{k:02d}.png"
        top = _write_linear_png(os.path.join(folder, file), shot.image)
        heldout.append({"file": file, "eye": list(shot.eye), "light": _light_json(shot.light), "png_max": top})
    manifest = {
        "format": "server.synth capture",
        "version": FORMAT_VERSION,
        "conventions": {
            "world": "sample plane z = 0; x along image columns (right), y up the image (toward row 0), "
                     "z toward the camera; lengths in camera heights (camera distance 1)",
            "pixels": "pixel (row, col) of the reference camera sees ((col - cx) / f, (cy - row) / f, 0), "
                      "(cx, cy) = ((W - 1) / 2, (H - 1) / 2), f = focal_px",
            "renders": "texture space: pixel [row, col] is the radiance leaving map texel [row, col] toward "
                       "the eye; L = f_r * max(0, n.wi) * I / r^2, linear, before exposure",
            "photos": "flash/noflash files: auto-exposed, degraded, clipped, quantised; linear value = "
                      "inverse sRGB of the file value when encoding is 'srgb'",
            "homography": "3x3, maps flash-photo pixel (col, row, 1) to no-flash-photo pixel coordinates",
            "linear_png": "16-bit PNG value v means radiance v / 65535 * png_max",
            "maps": "gt/*.npy float32, SVBRDF conventions of server.material.svbrdf (GGX, alpha = roughness^2, "
                    "OpenGL tangent-space unit normals)",
        },
        "image": {"width": cam.width, "height": cam.height},
        "camera": {"focal_px": cam.focal_px, "focal_35mm": cam.focal_px * 36.0 / max(cam.width, cam.height),
                   "distance": cam.distance, "position": [float(v) for v in cam.position]},
        "flash": {"file": "flash" + ext, "light": _light_json(capture.flash_light),
                  "offset": [float(a - b) for a, b in zip(capture.flash_light.position, cam.position)],
                  "exposure_scale": capture.flash_exposure, "clean_file": "flash_clean.png", "png_max": flash_max},
        "noflash": {"file": "noflash" + ext, "dome": dataclasses.asdict(capture.dome),
                    "dome_lights": [_light_json(light) for light in capture.dome.lights()],
                    "exposure_scale": capture.noflash_exposure, "homography": capture.homography.tolist(),
                    "clean_file": "noflash_clean.png", "png_max": noflash_max},
        "heldout": heldout,
        "degradations": dict(dataclasses.asdict(capture.degradations),
                             encoding="srgb" if capture.degradations.srgb else "linear"),
        "material": {"family": capture.material.metadata.get("family"),
                     "params": capture.material.metadata.get("params"),
                     "seed": capture.material.metadata.get("seed"), "model": capture.material.model,
                     "metadata": capture.material.metadata,
                     "maps": {name: f"gt/{name}.npy" for name in capture.material.maps()}},
    }
    with open(os.path.join(folder, "capture.json"), "w") as fh:
        json.dump(manifest, fh, indent=2)
    return folder


def read_capture(folder):
    """Load a folder written by :func:`write_capture` back into a :class:`SynthCapture`.

    Ground-truth maps, geometry, lights, homography and photo files come back
    exactly; the clean renders to 16-bit precision.
    """
    folder = os.fspath(folder)
    path = os.path.join(folder, "capture.json")
    if not os.path.isfile(path):
        raise ValueError(f"folder has no capture.json: {folder!r}")
    with open(path) as fh:
        manifest = json.load(fh)
    if manifest.get("version") != FORMAT_VERSION:
        raise ValueError(f"unsupported capture version {manifest.get('version')!r} in {folder!r}")
    mat = manifest["material"]
    maps = {name: np.load(os.path.join(folder, file)) for name, file in mat["maps"].items()}
    material = SVBRDF(**{name: maps.get(name) for name in MAP_NAMES}, model=mat["model"],
                      metadata=mat["metadata"])
    cam = manifest["camera"]
    camera = Camera(manifest["image"]["width"], manifest["image"]["height"], cam["focal_px"], cam["distance"])
    settings = {k: v for k, v in manifest["degradations"].items() if k != "encoding"}
    degrade = Degradations(**settings)
    files = {}
    for key in ("flash", "noflash"):
        with open(os.path.join(folder, manifest[key]["file"]), "rb") as fh:
            files[manifest[key]["file"]] = fh.read()
    light = lambda d: PointLight(tuple(d["position"]), tuple(d["intensity"]))
    heldout = [HeldOut(tuple(s["eye"]), light(s["light"]),
                       _read_linear_png(os.path.join(folder, s["file"]), s["png_max"]))
               for s in manifest["heldout"]]
    fl, nf = manifest["flash"], manifest["noflash"]
    return SynthCapture(
        material=material, camera=camera, flash_light=light(fl["light"]), dome=DomeLight(**nf["dome"]),
        degradations=degrade, flash=decode_photo(files[fl["file"]], srgb=degrade.srgb, bits=degrade.bits),
        noflash=decode_photo(files[nf["file"]], srgb=degrade.srgb, bits=degrade.bits),
        flash_clean=_read_linear_png(os.path.join(folder, fl["clean_file"]), fl["png_max"]),
        noflash_clean=_read_linear_png(os.path.join(folder, nf["clean_file"]), nf["png_max"]),
        flash_exposure=fl["exposure_scale"], noflash_exposure=nf["exposure_scale"],
        homography=np.asarray(nf["homography"], np.float64), heldout=heldout, files=files)
