"""The data term: renderings and photo tiles compared up to textural permutation (the thesis, 6.3.2).

Both sides go through the same fixed transform before the descriptor
(Publication III, "Pre-processing"):

1. the camera's saturation, ``min(x, 1)``: a rendering brighter than white
   reads as white, like the photo (so clipped highlights are "at least white");
2. a tone curve for the network, which was trained on display-encoded photos:
   :math:`e(x) = (x + c)^{1/2.2} - c^{1/2.2}` with c = 0.002 (smooth, slope
   about 13 at 0, close to the sRGB curve above 0.01);
3. per tile k, fixed from the photo tile: subtract its per-channel mean
   :math:`\\mu_k`, multiply by the gain :math:`g_k = \\min(0.2 / \\sigma_k, 10)`
   that brings its contrast (standard deviation over pixels and channels) to
   0.2, and add the ImageNet mean, so the network sees about the statistics of
   its training photos: :math:`t = m_{net} + g_k (e(\\min(x, 1)) - \\mu_k)`.

Descriptors, each returning per-tile losses and d loss / d t:

- ``gram`` (default): the Gram matrices of :mod:`server.descriptor` (VGG-16,
  relu1_1 and pool1..pool4, zero padding as for photo crops), through its
  loss-and-gradient graph. The loss is divided by
  :math:`\\sum_k \\sum_l C_l^{-2} \\lVert T^l_k \\rVert_F^2` of the targets, so
  it is a relative Gram error (1 for a black rendering, about 0.1 for a
  rough match).
- ``spectrum`` (ablation, as in Publication III's comparison): amplitude
  spectra of the Hann-windowed, mean-removed tiles per channel,
  :math:`\\sum |\\,|F(w t)| - |F(w y)|\\,|^2 / \\sum |F(w y)|^2`.

The per-tile normalisation hides what a texture descriptor cannot see: a
tile that drops one of a mosaic's materials, or tints it, or puts the
highlight's fall-off in the wrong place, can match every Gram matrix.
:class:`ColourTerm` compares what step 3 removes, on the tone-mapped tiles
:math:`e(\\min(x, 1))` (the tone curve of step 2) *before* it (beyond the paper):

- the colour distribution: for each of :data:`COLOUR_AXES` (R, G, B,
  luminance, two opponent axes), the sorted projections of the rendering's
  pixels against the photo tile's (the 1-D Wasserstein-2 distance of the two
  histograms; its gradient moves each pixel toward the photo value of its
  rank), so each material keeps its share and its colour;
- the low frequencies: per channel, the tile's mean and its first moments
  across the tile, :math:`\\langle e, 1\\rangle`,
  :math:`\\langle e, \\sqrt 3\\, \\hat c\\rangle`,
  :math:`\\langle e, \\sqrt 3\\, \\hat r\\rangle` with the column and
  row coordinates :math:`\\hat c, \\hat r \\in [-1, 1]` (pixel means: the
  mean radiance and its gradient, where the highlight is and how it falls off).

Both are in the units the network sees (times the tile's gain
:math:`g_k^2`, over the target contrast squared), averaged over tiles.
"""

from __future__ import annotations

import numpy as np

TONE_GAMMA = 1.0 / 2.2
TONE_OFFSET = 0.002
TARGET_CONTRAST = 0.2
MAX_GAIN = 10.0
NET_MEAN = np.array([0.485, 0.456, 0.406])
"""The ImageNet mean the descriptor graphs subtract."""

COLOUR_AXES = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0],
                        [1 / np.sqrt(3), 1 / np.sqrt(3), 1 / np.sqrt(3)],
                        [1 / np.sqrt(2), -1 / np.sqrt(2), 0.0],
                        [1 / np.sqrt(6), 1 / np.sqrt(6), -2 / np.sqrt(6)]])
"""Colour axes (rows) along which :class:`ColourTerm` compares the pixel distributions."""

DESCRIPTORS = ("gram", "spectrum")
"""Names accepted by :func:`make_descriptor`."""


def tone(x):
    """The network tone curve :math:`(x + c)^\\gamma - c^\\gamma` of linear values ``x`` >= 0."""
    return (np.maximum(x, 0.0) + TONE_OFFSET) ** TONE_GAMMA - TONE_OFFSET ** TONE_GAMMA


def _tone_slope(x):
    return TONE_GAMMA * (np.maximum(x, 0.0) + TONE_OFFSET) ** (TONE_GAMMA - 1.0)


class TileTransform:
    """The fixed per-tile transform, set from the photo tiles (K, S, S, 3)."""

    def __init__(self, photo_tiles):
        encoded = tone(np.minimum(np.asarray(photo_tiles, np.float64), 1.0))
        self.mean = encoded.mean(axis=(1, 2), keepdims=True)
        spread = encoded.std(axis=(1, 2, 3), keepdims=True)
        self.gain = np.minimum(TARGET_CONTRAST / np.maximum(spread, 1e-9), MAX_GAIN)

    def __call__(self, x):
        """t of linear tiles (K, S, S, 3)."""
        return NET_MEAN + self.gain * (tone(np.minimum(x, 1.0)) - self.mean)

    def backward(self, x, grad_t):
        """d loss / d x from d loss / d t."""
        return grad_t * self.gain * _tone_slope(x) * (x < 1.0)


def _moment_basis(size):
    """(3, S, S): 1, sqrt(3) c and sqrt(3) r, with the column and row coordinates c, r in [-1, 1] at pixel centres."""
    ramp = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    ones = np.ones((size, size))
    return np.stack([ones, np.sqrt(3.0) * ramp[None, :] * ones, np.sqrt(3.0) * ramp[:, None] * ones])


class ColourTerm:
    """Colour distribution and low-frequency shading of the renderings against the photo tiles (module docstring).

    Parameters
    ----------
    photo_tiles : (K, S, S, 3) ndarray
        Linear photo tiles.
    gain : (K, 1, 1, 1) ndarray
        The tiles' contrast gains (:attr:`TileTransform.gain`).
    low_frequency_weight : float
        Weight of the low-frequency part against the distribution part.
    """

    def __init__(self, photo_tiles, gain, *, low_frequency_weight=1.0):
        encoded = tone(np.minimum(np.asarray(photo_tiles, np.float64), 1.0))
        count, size = encoded.shape[:2]
        self.scale = (np.asarray(gain, np.float64).reshape(count) / TARGET_CONTRAST) ** 2 / count
        self.target_sorted = np.sort(encoded.reshape(count, -1, 3) @ COLOUR_AXES.T, axis=1)
        self.basis = _moment_basis(size)
        self.target_moments = self._moments(encoded)
        self.low_frequency_weight = float(low_frequency_weight)

    def _moments(self, encoded):
        """(K, 3 basis, 3 channels) projections of tone-mapped tiles on the moment basis (pixel means)."""
        return np.einsum("kijc,bij->kbc", encoded, self.basis) / self.basis[0].size

    def __call__(self, x):
        """Per-tile losses (K,), d loss / d x (K, S, S, 3), and the two parts' totals."""
        x = np.asarray(x, np.float64)
        encoded = tone(np.minimum(x, 1.0))
        count, size = x.shape[:2]
        pixels = size * size
        values = encoded.reshape(count, pixels, 3) @ COLOUR_AXES.T          # (K, N, A)
        order = np.argsort(values, axis=1)
        matched = np.empty_like(values)
        np.put_along_axis(matched, order, self.target_sorted, axis=1)
        diff = values - matched
        axes = COLOUR_AXES.shape[0]
        distribution = self.scale * np.mean(diff ** 2, axis=(1, 2))
        grad_e = ((2.0 * self.scale[:, None, None] / (pixels * axes)) * diff) @ COLOUR_AXES
        moments = self._moments(encoded) - self.target_moments              # (K, 3, 3)
        w = self.low_frequency_weight
        low = w * self.scale * np.sum(moments ** 2, axis=(1, 2))
        grad_e = grad_e.reshape(count, size, size, 3) + np.einsum(
            "kbc,bij->kijc", (2.0 * w / pixels) * self.scale[:, None, None] * moments, self.basis)
        grad_x = grad_e * _tone_slope(x) * (x < 1.0)
        return distribution + low, grad_x, {"distribution": float(distribution.sum()), "low_frequency": float(low.sum())}


class GramDescriptor:
    """Relative Gram-matrix loss of :mod:`server.descriptor` (module docstring)."""

    name = "gram"

    def __init__(self, targets_t, *, layer_weights=None, model_dir=None, threads=None, provider="auto"):
        from server.descriptor import gram_matrices

        self.options = {"model_dir": model_dir, "threads": threads, "provider": provider}
        self.layer_weights = layer_weights
        self.targets = gram_matrices(targets_t.astype(np.float32), padding="zero", **self.options)
        weights = layer_weights or {}
        self.reference = float(sum(weights.get(name, 1.0) * np.sum(t.astype(np.float64) ** 2) / t.shape[-1] ** 2
                                   for name, t in self.targets.items()))

    def __call__(self, t):
        from server.descriptor import gram_loss_grad

        loss, grad = gram_loss_grad(t.astype(np.float32), self.targets, layer_weights=self.layer_weights,
                                    padding="zero", **self.options)
        return loss.astype(np.float64) / self.reference, grad.astype(np.float64) / self.reference


def _hann(size):
    return np.sin(np.pi * np.arange(size) / size) ** 2


class SpectrumDescriptor:
    """Amplitude-spectrum loss (ablation; module docstring)."""

    name = "spectrum"

    def __init__(self, targets_t):
        size = targets_t.shape[1]
        self.window = np.outer(_hann(size), _hann(size))[None, :, :, None]
        self.target = np.abs(self._transform(targets_t))
        self.reference = float(np.sum(self.target ** 2))

    def _transform(self, t):
        return np.fft.fft2((t - NET_MEAN) * self.window, axes=(1, 2))

    def __call__(self, t):
        z = self._transform(t)
        amplitude = np.abs(z)
        diff = amplitude - self.target
        loss = np.sum(diff ** 2, axis=(1, 2, 3)) / self.reference
        phase = z / np.maximum(amplitude, 1e-12)
        size = t.shape[1] * t.shape[2]
        grad = np.real(np.fft.ifft2(2 * diff * phase, axes=(1, 2))) * size * self.window / self.reference
        return loss, grad


def make_descriptor(name, targets_t, **options):
    """A descriptor by name (:data:`DESCRIPTORS`) for the transformed photo tiles ``targets_t`` (K, S, S, 3)."""
    if name == "gram":
        return GramDescriptor(targets_t, **options)
    if name == "spectrum":
        return SpectrumDescriptor(targets_t)
    raise ValueError(f"descriptor must be one of {DESCRIPTORS} (got {name!r})")
