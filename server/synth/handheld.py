"""Synthetic hand-held multi-flash captures: a few phone flash photos of a flat sample, from different places.

Conventions, stated once here (the frame of :mod:`server.multiflash`):

- **World frame.** The sample is the plane z = 0; x runs along the truth
  map's columns (left to right), y up its rows (toward row 0), z toward the
  cameras; the origin is the map's centre; lengths are metres. The truth is a
  square (S, S) SVBRDF covering ``sample_size_m``: texel size
  ``t = sample_size_m / S``, texel (row, col) at
  ``((col - (S - 1) / 2) t, ((S - 1) / 2 - row) t, 0)``
  (:func:`server.material.geometry.texel_points`). The procedural maps are
  periodic, and the sample is the truth repeated over the plane, so every
  photo sees only sample (:mod:`server.synth._perspective`); the truth square
  is one period.
- **Cameras.** Pinhole, OpenCV axes: ``R`` maps world to camera
  coordinates, ``x_cam = R (X - C)``, pixel ``(x, y) = K x_cam / z`` (x
  right, y down, pixel centres at integers), principal point at the image
  centre ``((W - 1) / 2, (H - 1) / 2)``, ``f_px = focal_35mm / 36 * max(W, H)``
  (the EXIF FocalLengthIn35mmFilm of the photo files). A camera straight
  above the sample with the image x along world x has ``R = diag(1, -1, -1)``.
- **Flash.** A point light of intensity :data:`FLASH_INTENSITY` at
  ``C + R.T @ flash_offset_m`` (the offset in camera axes, metres, shared by
  every photo).
- **Homography.** ``homography`` maps truth texel (col, row, 1) to photo pixel
  (x, y, 1): :math:`H = K\\,[r_1\\; r_2\\; -R C]\\,A` with r_1, r_2 the first
  two columns of R and A the texel-to-plane map
  (:func:`server.material.geometry.texel_to_plane`), scaled to H[2, 2] = 1.
- **Poses.** Photo 0 is the reference: :data:`REFERENCE_ANGLE_DEG` off the
  normal, aimed within :data:`REFERENCE_AIM_JITTER` of the sample size of the
  centre ("above the centre"); the others :data:`OTHER_ANGLE_DEG` off the
  normal at evenly spread, jittered azimuths, aimed within
  :data:`AIM_JITTER` of the sample size of the centre; every camera
  :data:`DISTANCE_RANGE_M` from its aim point, looking at it, with a uniform
  random roll about its axis.
- **Photos.** The perspective render of :func:`~server.synth._perspective.render_perspective`
  (eye C, the flash), then one shot other than the first blurred (Gaussian,
  :data:`BLUR_SIGMA_PX` at a 1024 px long side, scaled with the photo), then
  the photo pipeline of :mod:`server.synth.degradations`: auto exposure
  (the shot's mean linear value made ``exposure_mean`` times a factor drawn
  from :data:`EXPOSURE_RANGE`, so the exposures differ), vignetting,
  Poisson-Gaussian noise, clipping, the sRGB curve, 8-bit JPEG with the EXIF
  focal length. ``exposure`` is the factor the radiance was multiplied by.
- **Guide.** The optional no-flash photo is taken from photo 0's place under
  a :class:`~server.synth.DomeLight` (:data:`GUIDE_DOME`, rendered :data:`GUIDE_LOD_BIAS`
  octaves softer, and no sharper than at :data:`GUIDE_DETAIL_PX`), moved by a small random hand-held
  homography (:func:`~server.synth.degradations.random_homography`, composed
  into its own ``homography``) and auto-exposed.
- **Held-out shots.** Texture-space renders (S, S, 3) of the truth at its
  texel points, under :func:`handheld_heldout`: eyes and lights none of the
  photos had (lights opposite the eye and grazing from the side).
- **Rectified variant** (``rectified=True``): each photo as a fronto-parallel
  view of exactly the truth square, i.e. the texture-space render (S, S, 3)
  of the truth from the same camera and flash, blurred and degraded as the
  photo (same exposure; no vignetting, which belongs to the lens); texel
  (col, row) is its pixel (x, y).

Examples
--------
>>> from server.synth import MATERIALS
>>> cap = synth_handheld(MATERIALS["paint"]((64, 64), rng=0), n_photos=2, rng=0, photo_size=(96, 72),
...                      guide=False, n_heldout=1)
>>> len(cap.perspective.photos), cap.perspective.photos[0].shape, cap.shots[0].homography.shape
(2, (72, 96, 3), (3, 3))
>>> geometry_document(cap)["photos"][0]["file"]
'00.jpg'
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from server.material import render
from server.material.geometry import Camera, PointLight
from server.material.svbrdf import SVBRDF
from server.synth._noise import as_generator
from server.material.geometry import texel_points, texel_to_plane
from server.synth._perspective import MapPyramid, render_perspective
from server.synth.capture import DomeLight, HeldOut, heldout_geometry
from server.synth.degradations import Degradations, decode_photo, develop, encode_photo, random_homography

REFERENCE_ANGLE_DEG = (9.0, 11.0)
"""Range of the reference photo's angle off the normal (degrees)."""
OTHER_ANGLE_DEG = (15.0, 40.0)
"""Range of the other photos' angles off the normal (degrees)."""
DISTANCE_RANGE_M = (0.20, 0.40)
"""Range of the camera's distance to its aim point (metres)."""
REFERENCE_AIM_JITTER = 0.02
"""Largest distance of the reference photo's aim point from the centre, as a fraction of the sample size."""
AIM_JITTER = 0.10
"""Largest distance of the other photos' aim points from the centre, as a fraction of the sample size."""
AZIMUTH_JITTER = 0.25
"""Largest azimuth jitter of the other photos, as a fraction of their spacing 360 / (n - 1) degrees."""
EXPOSURE_RANGE = (0.7, 1.4)
"""Range of the random factor on each shot's auto exposure."""
BLUR_SIGMA_PX = 1.0
"""Gaussian sigma (px) of the blurred shot at a 1024 px long side (scaled with the photo)."""
FLASH_INTENSITY = 1.0
"""Radiant intensity of the flash (the photos are auto-exposed, so its scale is arbitrary)."""
HELDOUT_DISTANCE_M = 0.30
"""Distance (metres) of the held-out eyes from the centre; the lights are at this scale too."""
GUIDE_DOME = DomeLight(n_lights=16)
"""The guide's default light: a 16-light dome (each light stands for a 29 degree patch of sky)."""
GUIDE_LOD_BIAS = 1.0
"""Pyramid bias (octaves) of the guide's render: its many lights are shaded on four times fewer texels than a
flash photo's (:data:`~server.synth._perspective.LOD_BIAS`), so the guide is a little softer."""
GUIDE_DETAIL_PX = 1024
"""Long side (px) above which the guide gets no more detail: its bias grows by log2(long side / this), so a
12 MP guide costs what a 1024 px one does (and is as soft, upsampled)."""
MAX_RAY_ANGLE_DEG = 85.0
"""Largest angle off the normal of the ray through a photo corner (beyond it the photo nears the horizon)."""


@dataclasses.dataclass(frozen=True)
class HandheldShot:
    """The truth of one flash photo.

    Attributes
    ----------
    file : str
        The photo's file name (``00.jpg``, ...).
    K : (3, 3) ndarray
        Intrinsics (pixels).
    R : (3, 3) ndarray
        World-to-camera rotation.
    C : (3,) ndarray
        Camera centre (metres).
    aim : (3,) ndarray
        The plane point the camera looks at (on its optical axis).
    light : PointLight
        The flash.
    exposure : float
        Factor the linear radiance was multiplied by before the sensor (auto exposure).
    homography : (3, 3) ndarray
        Truth texel (col, row, 1) -> photo pixel (x, y, 1).
    blur_sigma_px : float
        Gaussian blur of the shot (pixels); 0 for a sharp shot.
    """

    file: str
    K: np.ndarray
    R: np.ndarray
    C: np.ndarray
    aim: np.ndarray
    light: PointLight
    exposure: float
    homography: np.ndarray
    blur_sigma_px: float

    @property
    def viewing_angle_deg(self):
        """Angle (degrees) between the plane's normal and the direction from the aim point to the camera."""
        d = self.C - self.aim
        return float(np.degrees(np.arccos(d[2] / np.linalg.norm(d))))

    @property
    def distance_m(self):
        """Distance (metres) from the camera to its aim point."""
        return float(np.linalg.norm(self.C - self.aim))


@dataclasses.dataclass(frozen=True)
class GuideShot:
    """The truth of the no-flash guide: its file, eye (photo 0's camera), homography, exposure and light."""

    file: str
    eye: np.ndarray
    homography: np.ndarray
    exposure: float
    dome: DomeLight


@dataclasses.dataclass(frozen=True)
class PhotoSet:
    """One variant of the capture's photos: the encoded files and the images a loader decodes from them.

    Attributes
    ----------
    rectified : bool
        Whether each photo is a fronto-parallel view of exactly the truth square.
    files : dict
        File name -> encoded bytes: the flash photos in order, then the guide.
    photos : tuple of (H, W, 3) float32 ndarray
        The decoded flash photos (linear, [0, 1]).
    guide : (H, W, 3) float32 ndarray or None
        The decoded guide.
    """

    rectified: bool
    files: dict
    photos: tuple
    guide: np.ndarray | None


@dataclasses.dataclass
class HandheldCapture:
    """A synthetic hand-held multi-flash capture with its ground truth (module notes).

    Attributes
    ----------
    material : SVBRDF
        The (S, S) truth.
    texel_size : float
        Metres per truth texel.
    focal_35mm : float
        The cameras' 35 mm-equivalent focal length (mm).
    flash_offset_m : (3,) tuple
        The flash's offset from the camera, in camera axes (metres).
    degradations : Degradations
    shots : tuple of HandheldShot
        One per flash photo, in order.
    guide : GuideShot or None
    blurred : int or None
        Index of the blurred shot.
    heldout : list of HeldOut
        Texture-space renders (S, S, 3) of the truth under held-out eyes and lights.
    perspective : PhotoSet
        The photos as the phone took them.
    rectified : PhotoSet or None
        The rectified variant, where asked for.
    """

    material: SVBRDF
    texel_size: float
    focal_35mm: float
    flash_offset_m: tuple
    degradations: Degradations
    shots: tuple
    guide: GuideShot | None
    blurred: int | None
    heldout: list
    perspective: PhotoSet
    rectified: PhotoSet | None = None

    @property
    def sample_size_m(self):
        """Side of the truth square (metres)."""
        return self.texel_size * self.material.shape[0]

    def photo_set(self, rectified=False):
        """The perspective photos, or the rectified variant (ValueError where it was not made)."""
        if not rectified:
            return self.perspective
        if self.rectified is None:
            raise ValueError("this capture has no rectified variant: make it with synth_handheld(..., rectified=True)")
        return self.rectified


def handheld_heldout(n, *, distance_m=HELDOUT_DISTANCE_M):
    """Held-out (eye, PointLight) pairs at the photos' scale: :func:`server.synth.heldout_geometry` in metres.

    The eyes sit ``distance_m`` from the centre at 55 degrees elevation;
    even shots put the light opposite the eye at 45 degrees elevation (the
    mirror direction), odd shots 90 degrees to the side at 30 degrees
    elevation and 4/3 the distance (grazing). Positions are those of
    :func:`~server.synth.heldout_geometry` times ``distance_m / 1.5``;
    intensities are the squared light distance in metres (unit irradiance at
    normal incidence).

    Parameters
    ----------
    n : int
        Number of shots (>= 0).
    distance_m : float
        Eye distance (metres).

    Returns
    -------
    list of (tuple, PointLight)
    """
    if not distance_m > 0:
        raise ValueError(f"distance_m must be positive, got {distance_m!r}")
    scale = distance_m / 1.5
    shots = []
    for eye, light in heldout_geometry(n):
        position = np.asarray(light.position) * scale
        shots.append((tuple(float(v) * scale for v in eye),
                      PointLight(tuple(position), float(np.sum(position**2)))))
    return shots


def look_at(centre, aim, roll):
    """World-to-camera rotation (OpenCV axes) of a camera at ``centre`` looking at ``aim``.

    With no roll the image x axis is world +x projected onto the image plane;
    ``roll`` (radians) turns the camera about its optical axis, clockwise in
    the image.
    """
    z = np.asarray(aim, np.float64) - centre
    z /= np.linalg.norm(z)
    x0 = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x0 /= np.linalg.norm(x0)
    y0 = np.cross(z, x0)
    x = np.cos(roll) * x0 + np.sin(roll) * y0
    return np.stack([x, np.cross(z, x), z])


def plane_homography(K, R, C, shape, texel_size):
    """Truth texel (col, row, 1) -> pixel (x, y, 1) of camera (K, R, C) (module notes), with H[2, 2] = 1."""
    plane = np.column_stack([R[:, 0], R[:, 1], -R @ np.asarray(C, np.float64)])
    h = K @ plane @ texel_to_plane(shape, texel_size)
    return h / h[2, 2]


def _poses(n, rng, sample_size_m):
    """(C, R, aim) of ``n`` cameras drawn as in the module notes."""
    base = rng.uniform(0.0, 2.0 * np.pi)
    poses = []
    for i in range(n):
        reference = i == 0
        theta = np.radians(rng.uniform(*(REFERENCE_ANGLE_DEG if reference else OTHER_ANGLE_DEG)))
        if reference:
            phi = rng.uniform(0.0, 2.0 * np.pi)
        else:
            spacing = 2.0 * np.pi / (n - 1)
            phi = base + spacing * (i - 1 + rng.uniform(-AZIMUTH_JITTER, AZIMUTH_JITTER))
        jitter = (REFERENCE_AIM_JITTER if reference else AIM_JITTER) * sample_size_m
        radius, heading = jitter * np.sqrt(rng.uniform()), rng.uniform(0.0, 2.0 * np.pi)
        aim = np.array([radius * np.cos(heading), radius * np.sin(heading), 0.0])
        distance = rng.uniform(*DISTANCE_RANGE_M)
        centre = aim + distance * np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
        poses.append((centre, look_at(centre, aim, rng.uniform(-np.pi, np.pi)), aim))
    return poses


def _check_view(K, R, size, index):
    """ValueError where a photo corner's ray runs within 90 - MAX_RAY_ANGLE_DEG degrees of the horizon."""
    width, height = size
    corners = np.array([[0, 0, 1], [width - 1, 0, 1], [0, height - 1, 1], [width - 1, height - 1, 1]], np.float64)
    rays = (R.T @ np.linalg.inv(K) @ corners.T).T
    angles = np.degrees(np.arccos(-rays[:, 2] / np.linalg.norm(rays, axis=1)))
    if angles.max() > MAX_RAY_ANGLE_DEG:
        raise ValueError(f"photo {index} would see (nearly) the horizon: a corner ray runs {angles.max():.1f} deg off "
                         f"the normal (at most {MAX_RAY_ANGLE_DEG}); use a longer focal_35mm")


def _check_inputs(material, n_photos, sample_size_m, photo_size, focal_35mm, flash_offset_m, n_heldout):
    if not isinstance(material, SVBRDF):
        raise ValueError(f"material must be an SVBRDF, got {type(material).__name__}")
    if material.shape[0] != material.shape[1]:
        raise ValueError(f"material must be square (the sample square), got {material.shape}")
    if not (isinstance(n_photos, (int, np.integer)) and n_photos >= 1):
        raise ValueError(f"n_photos must be a positive int, got {n_photos!r}")
    if not sample_size_m > 0:
        raise ValueError(f"sample_size_m must be positive, got {sample_size_m!r}")
    try:
        width, height = (int(v) for v in photo_size)
    except (TypeError, ValueError):
        raise ValueError(f"photo_size must be (width, height), got {photo_size!r}") from None
    if width < 16 or height < 16:
        raise ValueError(f"photo_size must be at least 16 x 16 px, got {photo_size!r}")
    if not focal_35mm > 0:
        raise ValueError(f"focal_35mm must be positive, got {focal_35mm!r}")
    offset = np.asarray(flash_offset_m, np.float64)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise ValueError(f"flash_offset_m must be 3 finite numbers (metres), got {flash_offset_m!r}")
    if not (isinstance(n_heldout, (int, np.integer)) and n_heldout >= 0):
        raise ValueError(f"n_heldout must be a non-negative int, got {n_heldout!r}")
    return (width, height), offset


def _as_degradations(degrade):
    if degrade is True:
        return Degradations()
    if degrade is False:
        return Degradations.none()
    if isinstance(degrade, Degradations):
        return degrade
    raise ValueError(f"degrade must be a bool or a Degradations, got {type(degrade).__name__}")


def _develop(clean, exposure, degrade, rng, camera, sigma):
    """Blur, expose, degrade and encode one shot; returns (file bytes, decoded image)."""
    if sigma > 0:
        clean = cv2.GaussianBlur(clean, (0, 0), sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
    data = encode_photo(develop(clean * np.float32(exposure), degrade, rng), degrade, camera)
    return data, decode_photo(data, srgb=degrade.srgb, bits=degrade.bits)


def synth_handheld(material, *, n_photos=5, rng=None, sample_size_m=0.15, photo_size=(1024, 768), focal_35mm=26.0,
                   degrade=True, flash_offset_m=(0.008, 0.004, 0.0), n_heldout=4, guide=True, blurred=True,
                   rectified=False, dome=None):
    """Photograph a flat sample hand-held with a phone's flash from ``n_photos`` places (module notes).

    Parameters
    ----------
    material : SVBRDF
        The truth, square (S, S) periodic maps (e.g. from :data:`server.synth.MATERIALS`).
    n_photos : int
        Number of flash photos (>= 1).
    rng : Generator or int, optional
        Drives the poses, the exposures, the blurred shot, the guide's motion and the noise.
    sample_size_m : float
        Side of the truth square (metres).
    photo_size : (int, int)
        (width, height) of the photos (pixels).
    focal_35mm : float
        35 mm-equivalent focal length (mm) of the cameras.
    degrade : bool or Degradations
        True: the default :class:`Degradations`; False: ``Degradations.none()``
        (linear 16-bit PNG photos, auto exposure only). Its misalignment
        settings move the guide.
    flash_offset_m : (3,) float
        The flash's position relative to the camera, in camera axes (metres).
    n_heldout : int
        Number of held-out shots (:func:`handheld_heldout`).
    guide : bool
        Also take the no-flash guide.
    blurred : bool
        Blur one shot other than the first (needs two photos or more).
    rectified : bool
        Also make the rectified variant of the photos.
    dome : DomeLight, optional
        The guide's light; default :data:`GUIDE_DOME`.

    Returns
    -------
    HandheldCapture

    Raises
    ------
    ValueError
        For a bad argument, or a focal length so short that a photo would see the horizon.
    """
    (width, height), offset = _check_inputs(material, n_photos, sample_size_m, photo_size, focal_35mm,
                                            flash_offset_m, n_heldout)
    degrade = _as_degradations(degrade)
    dome = GUIDE_DOME if dome is None else dome
    if not isinstance(dome, DomeLight):
        raise ValueError(f"dome must be a DomeLight, got {type(dome).__name__}")
    rng = as_generator(rng)
    shape = material.shape
    texel = sample_size_m / shape[0]
    focal_px = focal_35mm / 36.0 * max(width, height)
    K = np.array([[focal_px, 0.0, (width - 1) / 2.0], [0.0, focal_px, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
    poses = _poses(n_photos, rng, sample_size_m)
    factors = rng.uniform(*EXPOSURE_RANGE, n_photos)
    blurred = int(rng.integers(1, n_photos)) if blurred and n_photos > 1 else None
    sigma = BLUR_SIGMA_PX * max(width, height) / 1024.0
    streams = [np.random.default_rng(seed) for seed in rng.integers(0, 2**63, size=2 * n_photos + 2)]
    pyramid = MapPyramid(material, texel)
    points = texel_points(shape, texel)
    camera = Camera(width, height, focal_px)
    square = Camera.from_focal_35mm(shape[1], shape[0], focal_35mm)
    flat = dataclasses.replace(degrade, vignetting=0.0)
    ext = degrade.extension
    shots, files, photos, rect_files, rect_photos = [], {}, [], {}, []
    for i, (centre, rotation, aim) in enumerate(poses):
        _check_view(K, rotation, (width, height), i)
        homography = plane_homography(K, rotation, centre, shape, texel)
        light = PointLight(tuple(centre + rotation.T @ offset), FLASH_INTENSITY)
        clean = render_perspective(pyramid, homography, (width, height), lambda m, p: render(m, p, centre, light))
        exposure = degrade.exposure_mean * factors[i] / max(float(np.mean(clean, dtype=np.float64)), 1e-12)
        blur = sigma if i == blurred else 0.0
        name = f"{i:02d}{ext}"
        files[name], image = _develop(clean, exposure, degrade, streams[2 * i], camera, blur)
        photos.append(image)
        if rectified:
            rect_files[name], image = _develop(render(material, points, centre, light), exposure, flat,
                                               streams[2 * i + 1], square, blur)
            rect_photos.append(image)
        shots.append(HandheldShot(name, K, rotation, centre, aim, light, float(exposure), homography, blur))
    guide_shot, guide_image, rect_guide = None, None, None
    if guide:
        eye = poses[0][0]
        motion = random_homography((height, width), rng, max_shift_px=degrade.misalign_px,
                                   max_rotation_deg=degrade.misalign_deg)
        homography = motion @ shots[0].homography
        homography = homography / homography[2, 2]
        bias = GUIDE_LOD_BIAS + max(0.0, float(np.log2(max(width, height) / GUIDE_DETAIL_PX)))
        clean = render_perspective(pyramid, homography, (width, height), lambda m, p: dome.render(m, p, eye),
                                   lod_bias=bias)
        exposure = degrade.exposure_mean / max(float(np.mean(clean, dtype=np.float64)), 1e-12)
        name = f"guide{ext}"
        files[name], guide_image = _develop(clean, exposure, degrade, streams[-2], camera, 0.0)
        if rectified:
            rect_files[name], rect_guide = _develop(dome.render(material, points, eye), exposure, flat, streams[-1],
                                                    square, 0.0)
        guide_shot = GuideShot(name, eye, homography, float(exposure), dome)
    heldout = [HeldOut(eye, light, render(material, points, np.asarray(eye, np.float32), light))
               for eye, light in handheld_heldout(n_heldout)]
    return HandheldCapture(
        material=material, texel_size=texel, focal_35mm=float(focal_35mm),
        flash_offset_m=tuple(float(v) for v in offset), degradations=degrade, shots=tuple(shots), guide=guide_shot,
        blurred=blurred, heldout=heldout, perspective=PhotoSet(False, files, tuple(photos), guide_image),
        rectified=PhotoSet(True, rect_files, tuple(rect_photos), rect_guide) if rectified else None)


def geometry_document(capture, rectified=False):
    """The ``capture.json`` document of a capture (:func:`server.capture.read_geometry` reads it).

    Parameters
    ----------
    capture : HandheldCapture
    rectified : bool
        Describe the rectified variant (``"rectified": true``) rather than the perspective photos.

    Returns
    -------
    dict
        ``{"sample_size_m", "rectified", "photos": [{"file", "camera_m", "light_m"}, ...]}``, metres in the
        world frame of the module notes.
    """
    capture.photo_set(rectified)
    return {"sample_size_m": capture.sample_size_m, "rectified": bool(rectified),
            "photos": [{"file": shot.file, "camera_m": [float(v) for v in shot.C],
                        "light_m": [float(v) for v in shot.light.position]} for shot in capture.shots]}
