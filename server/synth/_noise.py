"""Stationary random fields and height-field tools for the procedural materials.

Conventions, stated once here:

- Fields are float arrays indexed ``[row, col]``; lengths are in pixels
  (texels), heights too: a height of 1 is one texel width.
- Random fields are periodic over the array (built by FFT filtering of white
  noise), hence exactly stationary: shifting the array cyclically leaves their
  statistics unchanged.
- Normals follow the SVBRDF convention (OpenGL tangent space, world x along
  columns, world y up the image, i.e. toward row 0), so for a height field h,

  .. math:: n \\propto (-\\partial h / \\partial x,\\; -\\partial h / \\partial y,\\; 1),
            \\quad \\partial / \\partial x = \\partial / \\partial col,
            \\quad \\partial / \\partial y = -\\partial / \\partial row

  with ``np.gradient`` differences (central inside, one-sided at the border).
  The two difference operators act on different axes and commute, so the
  slope field of such a normal map has exactly zero discrete curl.

Examples
--------
>>> h = np.zeros((4, 5)); h[:, 3:] = 1.0          # a step up toward +x
>>> n = height_to_normal(h)
>>> bool(n[2, 2, 0] < 0 and abs(n[2, 2, 1]) < 1e-7)   # tilts toward -x
True
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import spatial


def as_generator(rng):
    """A ``np.random.Generator`` from a Generator, an int seed or None."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    raise ValueError(f"rng must be a numpy Generator, an int seed or None, got {type(rng).__name__}")


def _frequencies(shape):
    """Row and column frequencies (cycles per pixel) of an rfft2 grid."""
    fr = np.fft.fftfreq(shape[0])[:, None]
    fc = np.fft.rfftfreq(shape[1])[None, :]
    return fr, fc


def _standardise(field):
    field = field - field.mean()
    std = field.std()
    return field / std if std > 0 else field


def gaussian_noise(shape, sigma_px, rng, *, sigma_across_px=None, angle=0.0):
    """Periodic Gaussian random field, blurred white noise of unit variance.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols).
    sigma_px : float
        Gaussian blur standard deviation in pixels (along ``angle`` when
        ``sigma_across_px`` is given). Blobs are about ``4 * sigma_px`` across.
    rng : np.random.Generator
    sigma_across_px : float, optional
        Standard deviation across ``angle``; gives streaks elongated along
        ``angle`` when smaller than ``sigma_px``. Default: isotropic.
    angle : float
        Direction of ``sigma_px`` in radians, counter-clockwise from world +x
        (image right) toward world +y (image up).

    Returns
    -------
    (rows, cols) float64 ndarray
        Zero mean, unit standard deviation.
    """
    fr, fc = _frequencies(shape)
    if sigma_across_px is None:
        sigma_across_px = sigma_px
    # World frequencies: x along columns, y up the image (against rows).
    fx, fy = fc, -fr
    f_along = fx * np.cos(angle) + fy * np.sin(angle)
    f_across = -fx * np.sin(angle) + fy * np.cos(angle)
    transfer = np.exp(-2.0 * np.pi**2 * ((sigma_px * f_along) ** 2 + (sigma_across_px * f_across) ** 2))
    white = rng.standard_normal(shape)
    return _standardise(np.fft.irfft2(np.fft.rfft2(white) * transfer, s=shape))


def fbm_noise(shape, feature_px, rng, *, octaves=4, persistence=0.5):
    """Periodic fractal (fBm-like) noise: octaves of :func:`gaussian_noise`.

    Octave ``k`` has blobs ``feature_px / 2**k`` across and weight
    ``persistence**k``. Returns a zero-mean, unit-variance float64 field.
    """
    total = np.zeros(shape)
    for k in range(octaves):
        sigma = max(feature_px / 4.0 / 2.0**k, 0.5)
        total += persistence**k * gaussian_noise(shape, sigma, rng)
    return _standardise(total)


def periodic_convolve(field, kernel):
    """Cyclic convolution of ``field`` with a small ``kernel`` centred on its middle texel."""
    rows, cols = field.shape
    kr, kc = kernel.shape
    padded = np.zeros(field.shape)
    padded[:kr, :kc] = kernel
    padded = np.roll(padded, (-(kr // 2), -(kc // 2)), axis=(0, 1))
    return np.fft.irfft2(np.fft.rfft2(field) * np.fft.rfft2(padded), s=field.shape)


def impulses(shape, density, rng):
    """Poisson impulses: ``density`` expected events per pixel, unit heights at random texels."""
    field = np.zeros(shape)
    count = rng.poisson(density * shape[0] * shape[1])
    rows = rng.integers(0, shape[0], count)
    cols = rng.integers(0, shape[1], count)
    np.add.at(field, (rows, cols), 1.0)
    return field


def line_kernel(length_px, width_px, angle):
    """Anti-aliased segment, ``length_px`` long, tent profile ``width_px`` wide, peak 1.

    ``angle`` in radians from world +x toward world +y (image up).
    """
    half = int(np.ceil(length_px / 2.0 + width_px)) + 1
    r, c = np.mgrid[-half:half + 1, -half:half + 1].astype(np.float64)
    x, y = c, -r
    along = x * np.cos(angle) + y * np.sin(angle)
    across = -x * np.sin(angle) + y * np.cos(angle)
    beyond = np.maximum(np.abs(along) - length_px / 2.0, 0.0)
    dist = np.hypot(beyond, across)
    return np.maximum(0.0, 1.0 - dist / width_px)


def disk_kernel(radius_px):
    """Anti-aliased disc of radius ``radius_px`` with a rounded (spherical-cap) profile, peak 1."""
    half = int(np.ceil(radius_px)) + 1
    r, c = np.mgrid[-half:half + 1, -half:half + 1].astype(np.float64)
    rho = np.hypot(r, c) / radius_px
    return np.sqrt(np.clip(1.0 - rho**2, 0.0, 1.0))


def voronoi(shape, cell_px, rng):
    """Periodic Voronoi diagram of uniformly random sites.

    Parameters
    ----------
    shape : (int, int)
    cell_px : float
        Mean cell diameter in pixels (one site per ``cell_px**2`` pixels).
    rng : np.random.Generator

    Returns
    -------
    f1, f2 : (rows, cols) float64 ndarray
        Distances (pixels) to the nearest and second-nearest site, with the
        array's opposite edges identified; ``f2 - f1`` is 0 on cell borders.
    cell : (rows, cols) int ndarray
        Index of the nearest site.
    """
    rows, cols = shape
    count = max(2, rng.poisson(rows * cols / cell_px**2))
    sites = rng.random((count, 2)) * (rows, cols)
    tree = spatial.cKDTree(sites, boxsize=(rows, cols))
    r, c = np.mgrid[0:rows, 0:cols]
    queries = np.stack([r.ravel() + 0.5, c.ravel() + 0.5], axis=1) % (rows, cols)
    dist, index = tree.query(queries, k=2)
    return (dist[:, 0].reshape(shape), dist[:, 1].reshape(shape), index[:, 0].reshape(shape))


def periodic_warp(field, d_row, d_col):
    """Resample ``field`` at (row + d_row, col + d_col), wrapping around the edges (bicubic).

    A stationary displacement keeps a stationary field stationary.
    """
    rows, cols = field.shape
    r, c = np.mgrid[0:rows, 0:cols].astype(np.float32)
    out = cv2.remap(np.asarray(field, np.float32), (c + d_col).astype(np.float32), (r + d_row).astype(np.float32),
                    interpolation=cv2.INTER_CUBIC, borderMode=cv2.BORDER_WRAP)
    return out.astype(np.float64)


def smoothstep(edge0, edge1, x):
    """Hermite step from 0 at ``edge0`` to 1 at ``edge1``."""
    t = np.clip((x - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def height_to_normal(height):
    """Unit tangent-space normals (rows, cols, 3) float32 of a height field in pixel units."""
    d_row, d_col = np.gradient(np.asarray(height, np.float64))
    normal = np.stack([-d_col, d_row, np.ones_like(d_col)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return normal.astype(np.float32)
