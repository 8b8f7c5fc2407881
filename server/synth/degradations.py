"""Phone-like degradations of the synthetic photos: the photo pipeline and its settings.

Conventions, stated once here:

- Photo pipeline, in this order (each step switchable in :class:`Degradations`):
  auto exposure (the mean linear value of the shot becomes
  ``exposure_mean``; :func:`server.synth.synth_capture` applies it),
  hand-held misalignment (no-flash shot only), vignetting, Poisson-Gaussian
  sensor noise and clipping at 1 (:func:`develop`), then the sRGB tone curve,
  quantisation to ``bits`` and JPEG compression (:func:`encode_photo`). A
  photo file always holds a clipped, quantised image; the clean renders keep
  everything above 1.
- Misalignment: ``homography`` H (3 x 3) maps pixel coordinates (x = col,
  y = row) of the flash photo to those of the no-flash photo: the surface point
  seen at p in the flash photo is seen at H p in the no-flash photo. The
  no-flash photo is ``cv2.warpPerspective(clean, H, (W, H))`` with reflected
  borders; ``cv2.warpPerspective(noflash, H, (W, H), flags=cv2.WARP_INVERSE_MAP)``
  aligns it back. (:func:`server.capture.align_pair` estimates the inverse,
  no-flash to flash, so its homography should approach ``inv(H)``.)
- Photos as a loader sees them (:func:`decode_photo`): float32 linear RGB in
  [0, 1], i.e. the decoded file passed through the inverse sRGB curve when
  the tone curve is on.

Examples
--------
>>> import numpy as np
>>> from server.material import Camera
>>> from server.synth.degradations import Degradations, decode_photo, encode_photo
>>> clean = Degradations.none()
>>> linear = np.full((2, 3, 3), 0.25, np.float32)
>>> data = encode_photo(linear, clean, Camera.from_focal_35mm(3, 2))
>>> photo = decode_photo(data, srgb=clean.srgb, bits=clean.bits)
>>> clean.extension, photo.dtype, bool(np.abs(photo - linear).max() <= 0.5 / 65535)
('.png', dtype('float32'), True)
"""

from __future__ import annotations

import dataclasses
import io

import cv2
import numpy as np
from PIL import ExifTags, Image

from server.capture import linear_to_srgb, srgb_to_linear
from server.synth._noise import as_generator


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

