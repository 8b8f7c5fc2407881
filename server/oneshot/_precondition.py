"""Preconditioners: the optimiser's variables x and the map channels u = P(x) (the thesis, 6.3.4).

Every preconditioner is a linear map from the variable vector to the channel
stack ``u`` of shape (C, S, S) (log albedos, roughness variable, height and,
for an anisotropic fit, the anisotropy vector; see :mod:`server.oneshot._maps`),
with its adjoint for the gradient and a right inverse for starting points and
the coarse-to-fine hand-over. Channel c belongs to a *group* (diffuse,
specular, roughness, height, anisotropy) with a step scale ``sigma_g``: a
unit change of the variables changes that group by about ``sigma_g`` per
pixel (for the height: its slope).

``fourier`` (default): ``u_c = F^{-1} diag(W_c) F x_c`` with the unitary 2-D
DFT F, i.e. the variables are the DFT coefficients of the maps, weighted per
frequency. For k != 0,

.. math::

    W(k) = \\sigma_g\\, \\frac{(|k| / k_0)^2}{1 + (|k| / k_0)^2}\\, A(k)^\\beta / Z

with |k| in cycles per tile: the lowest frequencies (non-stationary content,
6.3.4) are down-weighted below ``k0`` cycles per tile; ``A`` is the average
local amplitude spectrum of the photo at the tile size (Fig. 6.11: windows of
the tone-mapped luminance, each mean-removed, contrast-normalised and
Hann-windowed), so steps favour the frequencies where the photo varies; Z
makes the RMS over k != 0 equal to ``sigma_g``. W(0) = ``sigma_g``: the mean
of a map is stationary and moves freely. For the height the weight is also
divided by |omega(k)| (radians per texel), so that the slopes, which the
renderer sees, get the weights above. W is symmetric (W(k) = W(-k)), so P is
a real symmetric convolution: its adjoint is itself, and it is invertible
(W > 0).

``none`` (ablation): pixel variables, ``u_c = sigma_g x_c`` (height: scaled so
unit white noise has slopes of RMS ``sigma_g``).

``pyramid`` (ablation, after Barron and Malik): ``u_c = sigma_g sum_l B_l
R_l x_{c,l}`` over levels of size S / 2**l down to 4: R_l repeats each value
over 2**l x 2**l texels, B_l is a periodic Gaussian blur of standard deviation
2**l / 2 texels (none at l = 0).
"""

from __future__ import annotations

import numpy as np

from server.oneshot._data import tone

PRECONDITIONERS = ("fourier", "none", "pyramid")
"""Names accepted by :func:`make_preconditioner`."""


def frequencies(size):
    """(S, S) radial frequency in cycles per tile, and the angular frequencies (rows, cols) in radians per texel."""
    f = np.fft.fftfreq(size)
    omega_r = 2 * np.pi * f[:, None] * np.ones((1, size))
    omega_c = 2 * np.pi * f[None, :] * np.ones((size, 1))
    return np.hypot(omega_r, omega_c) * size / (2 * np.pi), omega_r, omega_c


def _symmetric(weights):
    """Average of W(k) and W(-k) on an (S, S) full spectrum."""
    return 0.5 * (weights + np.roll(weights[::-1, ::-1], 1, axis=(0, 1)))


def photo_spectrum(photo, size):
    """Average local amplitude spectrum of the photo at tile size ``size``: (S, S), RMS 1 over k != 0.

    Windows of ``size`` at a stride of ``size // 2`` over the tone-mapped
    luminance; each is mean-removed, divided by its standard deviation and
    multiplied by a periodic Hann window before its DFT magnitude is taken.
    """
    lum = tone(np.asarray(photo, np.float64) @ np.array([0.2126, 0.7152, 0.0722]))
    rows, cols = lum.shape
    stride = max(1, size // 2)
    windows = np.stack([lum[r:r + size, c:c + size] for r in range(0, rows - size + 1, stride)
                        for c in range(0, cols - size + 1, stride)])
    windows = windows - windows.mean(axis=(1, 2), keepdims=True)
    windows /= np.maximum(windows.std(axis=(1, 2), keepdims=True), 1e-6)
    hann = np.sin(np.pi * np.arange(size) / size) ** 2
    amplitude = np.abs(np.fft.fft2(windows * np.outer(hann, hann), norm="ortho")).mean(axis=0)
    amplitude = _symmetric(amplitude)
    amplitude[0, 0] = 0.0
    rms = np.sqrt(np.mean(amplitude[1:] ** 2) if amplitude.size > 1 else 1.0)
    return amplitude / max(rms, 1e-12)


class Fourier:
    """The DFT-coefficient preconditioner (module docstring)."""

    name = "fourier"

    def __init__(self, size, scales, heights, *, spectrum=None, low_cut=2.0, spectrum_power=1.0):
        radius, omega_r, omega_c = frequencies(size)
        ramp = (radius / low_cut) ** 2 / (1 + (radius / low_cut) ** 2) if low_cut > 0 else np.ones_like(radius)
        base = ramp * (spectrum ** spectrum_power if spectrum is not None and spectrum_power else 1.0)
        base = np.maximum(base, 1e-3 * base.max())
        base[0, 0] = 0.0
        base /= np.sqrt(np.sum(base ** 2) / (size * size - 1))
        omega = np.hypot(omega_r, omega_c)
        omega[0, 0] = 1.0
        self.size = size
        self.channels = len(scales)
        weights = []
        for scale, height in zip(scales, heights):
            w = base / omega if height else base.copy()
            w[0, 0] = 1.0
            weights.append(scale * _symmetric(w))
        self.weights = np.stack(weights)[:, :, : size // 2 + 1]
        self.n_vars = self.channels * size * size

    def forward(self, x):
        x = x.reshape(self.channels, self.size, self.size)
        spectrum = np.fft.rfft2(x, norm="ortho") * self.weights
        return np.fft.irfft2(spectrum, s=(self.size, self.size), norm="ortho")

    def adjoint(self, g):
        return self.forward(g).ravel()

    def inverse(self, u):
        spectrum = np.fft.rfft2(u, norm="ortho") / self.weights
        return np.fft.irfft2(spectrum, s=(self.size, self.size), norm="ortho").ravel()


class Identity:
    """Pixel variables (ablation ``none``)."""

    name = "none"

    def __init__(self, size, scales, heights):
        radius, omega_r, omega_c = frequencies(size)
        slope_rms = np.sqrt(np.mean(omega_r ** 2 + omega_c ** 2))
        self.size = size
        self.channels = len(scales)
        self.scale = np.array([s / slope_rms if h else s for s, h in zip(scales, heights)])[:, None, None]
        self.n_vars = self.channels * size * size

    def forward(self, x):
        return x.reshape(self.channels, self.size, self.size) * self.scale

    def adjoint(self, g):
        return (g * self.scale).ravel()

    def inverse(self, u):
        return (u / self.scale).ravel()


def _blur_transfer(size, sigma):
    """rfft2-shaped transfer function of a periodic Gaussian blur of ``sigma`` texels."""
    f = np.fft.fftfreq(size)
    fr = np.fft.rfftfreq(size)
    return np.exp(-2 * (np.pi * sigma) ** 2 * (f[:, None] ** 2 + fr[None, :] ** 2))


class Pyramid:
    """Laplacian-pyramid preconditioner (ablation ``pyramid``)."""

    name = "pyramid"

    def __init__(self, size, scales, heights):
        self.size = size
        self.channels = len(scales)
        self.levels = []
        side = size
        while side >= 4 and size % side == 0:
            self.levels.append(side)
            side //= 2
        self.transfer = [None] + [_blur_transfer(size, (size // s) / 2.0) for s in self.levels[1:]]
        self.scale = Identity(size, scales, heights).scale
        self.n_vars = self.channels * sum(s * s for s in self.levels)

    def _split(self, x):
        parts, start = [], 0
        for side in self.levels:
            n = self.channels * side * side
            parts.append(x[start:start + n].reshape(self.channels, side, side))
            start += n
        return parts

    def _blur(self, u, transfer):
        return u if transfer is None else np.fft.irfft2(np.fft.rfft2(u) * transfer, s=u.shape[-2:])

    def forward(self, x):
        u = np.zeros((self.channels, self.size, self.size))
        for part, transfer in zip(self._split(x), self.transfer):
            factor = self.size // part.shape[-1]
            u += self._blur(np.repeat(np.repeat(part, factor, axis=1), factor, axis=2), transfer)
        return u * self.scale

    def adjoint(self, g):
        g = g * self.scale
        out = []
        for side, transfer in zip(self.levels, self.transfer):
            factor = self.size // side
            blurred = self._blur(g, transfer)
            out.append(blurred.reshape(self.channels, side, factor, side, factor).sum(axis=(2, 4)).ravel())
        return np.concatenate(out)

    def inverse(self, u):
        x = np.zeros(self.n_vars)
        x[: self.channels * self.size * self.size] = (u / self.scale).ravel()
        return x


def make_preconditioner(name, size, scales, heights, *, photo=None, low_cut=2.0, spectrum_power=1.0):
    """A preconditioner by name (:data:`PRECONDITIONERS`).

    Parameters
    ----------
    name : str
    size : int
        Tile side S.
    scales : sequence of float
        Step scale of each channel.
    heights : sequence of bool
        Which channels are heights.
    photo : (H, W, 3) ndarray, optional
        Working photo, for the ``fourier`` spectrum weights (none without it).
    low_cut : float
        ``k0``, cycles per tile (``fourier``).
    spectrum_power : float
        ``beta`` (``fourier``; 0 switches the photo weighting off).
    """
    if name == "fourier":
        spectrum = photo_spectrum(photo, size) if photo is not None and spectrum_power else None
        return Fourier(size, scales, heights, spectrum=spectrum, low_cut=low_cut, spectrum_power=spectrum_power)
    if name == "none":
        return Identity(size, scales, heights)
    if name == "pyramid":
        return Pyramid(size, scales, heights)
    raise ValueError(f"preconditioner must be one of {PRECONDITIONERS} (got {name!r})")
