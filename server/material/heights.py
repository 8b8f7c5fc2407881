"""Normal maps of height fields: the integrable slope field nearest a fitted one.

A normal map fitted texel by texel need not be the normal of any surface;
the nearest one that is (least squares over the slopes) comes from a height
field. Slopes are those of :mod:`server.material.parameters`: the normal is
``~ (p, q, 1)`` with ``p = -dh/dcol`` and ``q = dh/drow`` (y up the image)
for a height h in texel units.

Examples
--------
A height field's own slopes are kept:

>>> import numpy as np
>>> rows, cols = np.mgrid[0:32, 0:40].astype(float)
>>> h = np.sin(rows / 4.0) * np.cos(cols / 5.0)
>>> p, q = -np.gradient(h, axis=1), np.gradient(h, axis=0)
>>> p2, q2 = integrable_slopes(p, q)
>>> bool(np.abs(p2 - p)[4:-4, 4:-4].max() < 0.05 * np.abs(p).max())
True
"""

from __future__ import annotations

import numpy as np
import scipy.fft

__all__ = ["integrable_slopes"]


def integrable_slopes(p, q, *, flat_beyond_px=None):
    """The integrable slope field nearest ``(p, q)`` (least squares), via a height field.

    The field is mirrored to twice its size (even extension of h, so no
    seam at the borders), and in the Fourier domain the gradient is
    projected onto its curl-free part ``k (k . G) / |k|**2`` (Frankot and
    Chellappa 1988).

    Parameters
    ----------
    p, q : (H, W) array_like
        Slopes (module docstring), dimensionless (height and position in texels).
    flat_beyond_px : float, optional
        The sample is flat: height variations slower than this wavelength
        (texels) are removed, by the high-pass ``1 - exp(-(f L)**2)`` at
        frequency f (cycles per texel), and the mean slope with them. Default:
        keep every wavelength and the mean slope.

    Returns
    -------
    p, q : (H, W) ndarray of float64

    References
    ----------
    R. T. Frankot and R. Chellappa, "A method for enforcing integrability in
    shape from shading algorithms", IEEE TPAMI 10(4), 1988.
    """
    gx, gy = -np.asarray(p, np.float64), np.asarray(q, np.float64)      # dh/dcol, dh/drow
    rows, cols = gx.shape
    # even extension of h: dh/dcol is odd across a column mirror, even across a row mirror
    ex = np.block([[gx, -gx[:, ::-1]], [gx[::-1], -gx[::-1, ::-1]]])
    ey = np.block([[gy, gy[:, ::-1]], [-gy[::-1], -gy[::-1, ::-1]]])
    fx, fy = scipy.fft.fft2(ex), scipy.fft.fft2(ey)
    fcol, frow = scipy.fft.fftfreq(2 * cols)[None, :], scipy.fft.fftfreq(2 * rows)[:, None]
    kx, ky = 2j * np.pi * fcol, 2j * np.pi * frow
    k2 = np.abs(kx) ** 2 + np.abs(ky) ** 2
    k2[0, 0] = 1.0
    h = (np.conj(kx) * fx + np.conj(ky) * fy) / k2
    h[0, 0] = 0.0
    mean = (gx.mean(), gy.mean())
    if flat_beyond_px is not None:
        h *= 1.0 - np.exp(-(fcol**2 + frow**2) * float(flat_beyond_px) ** 2)
        mean = (0.0, 0.0)
    hx = np.real(scipy.fft.ifft2(kx * h))[:rows, :cols] + mean[0]
    hy = np.real(scipy.fft.ifft2(ky * h))[:rows, :cols] + mean[1]
    return -hx, hy
