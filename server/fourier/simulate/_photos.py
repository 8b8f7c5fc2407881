"""Part photos of the simulated measurements, camera noise and their recombination.

:func:`part_photos` makes the four part photos of each frequency, with a
constant ambient term (it cancels in the recombination) and, optionally,
the display's own error (:func:`~server.fourier.simulate.display_error`:
frame dither and pixel hold of the binary frames); :func:`expose` adds read
noise and shot noise (variance ``read_noise**2 + shot_noise * I``) and
clips at ``white_level``, flagging what saturated; :func:`capture` does
both and recombines the photos as the rig software does. For a session
photographed off axis, :func:`~server.fourier.simulate.photograph` turns
the part photos into the camera's before the noise is added, per photo
pixel.
"""

from __future__ import annotations

import numpy as np

from server.capture import clipped_mask

from ..patterns import PART_SIGNS


def part_photos(z, dc, *, ambient=0.0, photo_error=None):
    """Noise-free part photos of every frequency: what the camera sees under the four parts (module notes).

    Parameters
    ----------
    z : (H, W, J, 3) complex ndarray
        Noise-free measurements (:func:`simulate`).
    dc : (H, W, 3) ndarray
        The window-only measurement.
    ambient : float or (H, W, 3) array_like
        Constant ambient radiance added to every photo (it cancels in the recombination).
    photo_error : (J, 4, H, W, 3) array_like, optional
        Added to the photos: the display's deviation from the ideal parts (:func:`display_error`).

    Returns
    -------
    (J, 4, H, W, 3) float64 ndarray
        ``I1..I4`` per frequency, with ``I1 - I2 = Re z`` and ``I3 - I4 = -Im z`` (without ``photo_error``).
    """
    z = np.asarray(z)
    dc = np.asarray(dc, np.float64)
    if z.ndim != 4 or dc.shape != z.shape[:2] + (3,):
        raise ValueError(f"z must be (H, W, J, 3) and dc (H, W, 3), got {z.shape} and {dc.shape}")
    amb = np.broadcast_to(np.asarray(ambient, np.float64), dc.shape)
    c, s = z.real, -z.imag
    half = 0.5 * dc[:, :, None]
    photos = np.stack([half + 0.5 * c, half - 0.5 * c, half + 0.5 * s, half - 0.5 * s]) + amb[None, :, :, None]
    photos = np.moveaxis(photos, 3, 0)                                            # (J, 4, H, W, 3)
    if photo_error is not None:
        err = np.asarray(photo_error, np.float64)
        if err.shape != photos.shape:
            raise ValueError(f"photo_error must have shape {photos.shape}, got {err.shape}")
        photos = photos + err
    return np.maximum(photos, 0.0)


def expose(photos, *, rng=None, read_noise=0.0, shot_noise=0.0, white_level=np.inf):
    """Camera noise and clipping of linear photos (any shape): ``(noisy, saturated)``.

    Each value I gets Gaussian noise of variance ``read_noise**2 + shot_noise * I``
    and is clipped at ``white_level``; ``saturated`` marks values that reached it.
    """
    photos = np.asarray(photos, np.float64)
    if not (read_noise >= 0 and shot_noise >= 0 and white_level > 0):
        raise ValueError(f"read_noise and shot_noise must be >= 0 and white_level > 0, got {read_noise!r}, "
                         f"{shot_noise!r}, {white_level!r}")
    rng = np.random.default_rng(rng)
    noisy = photos + rng.standard_normal(photos.shape) * np.sqrt(read_noise ** 2 + shot_noise * photos)
    saturated = clipped_mask(noisy, white_level)
    return np.minimum(noisy, white_level), saturated


def capture(z, dc, *, rng=None, read_noise=0.0, shot_noise=0.0, ambient=0.0, white_level=np.inf,
            photo_error=None, return_photos=False):
    """Simulated part photos of every frequency, recombined as the rig software does.

    Parameters
    ----------
    z : (H, W, J, 3) complex ndarray
        Noise-free measurements (:func:`simulate`).
    dc : (H, W, 3) ndarray
        The window-only measurement.
    rng : Generator or int, optional
    read_noise : float
        Standard deviation of each photo's additive noise.
    shot_noise : float
        Photon noise: each photo value I has extra variance ``shot_noise * I``.
    ambient : float or (H, W, 3) array_like
        Constant ambient radiance added to every photo (it cancels).
    white_level : float
        Photos are clipped here; texels at or above it are flagged invalid.
    photo_error : (J, 4, H, W, 3) array_like, optional
        The display's deviation from the ideal parts (:func:`display_error`).
    return_photos : bool
        Also return the (J, 4, H, W, 3) float32 photos.

    Returns
    -------
    (z, sigma, valid) or (z, sigma, valid, photos)
        Noisy complex measurements (complex64), the per-texel noise standard
        deviation of Re z and Im z (H, W, 3) and the (H, W, J) validity mask.
    """
    photos = part_photos(z, dc, ambient=ambient, photo_error=photo_error)
    noisy, saturated = expose(photos, rng=rng, read_noise=read_noise, shot_noise=shot_noise,
                              white_level=white_level)
    recombined = np.moveaxis(np.tensordot(PART_SIGNS, noisy, axes=(0, 1)), 0, 2).astype(np.complex64)
    amb = np.broadcast_to(np.asarray(ambient, np.float64), photos.shape[2:])
    var = 2 * read_noise ** 2 + shot_noise * (np.asarray(dc, np.float64) + 2 * amb)
    sigma = np.sqrt(np.maximum(var, 1e-30)).astype(np.float32)
    result = (recombined, sigma, ~np.moveaxis(np.any(saturated, axis=(1, 4)), 0, 2))
    if return_photos:
        result += (noisy.astype(np.float32),)
    return result
