"""Stationarity priors (the thesis, 6.3.3, and the errata's variance branch), computed with FFTs.

A stationary map has the same local statistics everywhere, so any local
average of a pointwise statistic of it is constant: non-stationarity shows as
low-frequency content of the statistic's image. For each prior channel m
(C, S, S) -- the log albedos, the roughness variable, the two height slopes
and, for an anisotropic fit, the two components of the anisotropy vector --
let :math:`z = (m - \\bar m) / s`, :math:`s = \\sqrt{\\sigma^2 + \\epsilon^2}`
(whitened; the floor keeps a nearly constant channel from amplifying its
noise). The penalised statistics are

=============  =========================================  ===========
term           image g                                    non-stationarity of
=============  =========================================  ===========
``mean``       z                                          local mean
``variance``   z**2 (centred, squared: the errata's       local variance
               "subtract mean -> pow 2" branch)
``skewness``   z**3                                       skewness
``kurtosis``   z**4                                       kurtosis
``correlation``  z_c z_d, c < d                           correlations
=============  =========================================  ===========

and each contributes ("FFT -> magnitude -> weight -> norm")

.. math::

    E(g) = \\frac{1}{N^2} \\sum_{k \\ne 0} w(k) \\lvert \\hat g(k) \\rvert^2,
    \\qquad w(k) = \\exp(-(|k| / k_c)^2)

with N = S**2 pixels, |k| in cycles per tile and ``k_c`` the cut-off: the
variance of g blurred at the characteristic scale, less its mean. E lies in
[0, var(g)]: about :math:`\\pi k_c^2 / N` var(g) for white noise, most of
var(g) for a map of two halves. Each power's term is divided by var(z**p) of
a standard normal z (1, 2, 15, 96), so white noise costs about the same in
every term, and the correlation terms are weighted by 1 / (C - 1) so that
they add up to about one term per channel. The gradient is exact: with
:math:`r = \\partial E / \\partial g = 2\\, \\mathrm{IDFT}(w \\hat g) / N`
and :math:`a = r\\, \\partial g / \\partial z`, the whitening's adjoint is
:math:`\\partial E / \\partial m = (a - \\bar a - z\\, \\overline{a z}) / s`.
"""

from __future__ import annotations

import numpy as np

PRIOR_TERMS = ("mean", "variance", "skewness", "kurtosis", "correlation")
DEFAULT_TERM_WEIGHTS = {"mean": 1.0, "variance": 1.0, "skewness": 0.5, "kurtosis": 0.25, "correlation": 0.5}
GAUSSIAN_VARIANCE = {1: 1.0, 2: 2.0, 3: 15.0, 4: 96.0}
"""Variance of z**p for a standard normal z: each power's term is divided by it, so that white noise
costs about the same in every term."""
WHITEN_FLOOR = 0.02
"""epsilon of the whitening, in channel units (log albedo, roughness variable, slope)."""


def _weights(size, cutoff):
    f = np.fft.fftfreq(size) * size
    radius2 = f[:, None] ** 2 + f[None, :] ** 2
    w = np.exp(-radius2 / cutoff ** 2)
    w[0, 0] = 0.0
    return w


class StationarityPrior:
    """Q(m) and its gradient for channel stacks (C, S, S); ``term_weights`` from :data:`PRIOR_TERMS`."""

    def __init__(self, size, *, cutoff=2.0, term_weights=None):
        weights = dict(DEFAULT_TERM_WEIGHTS if term_weights is None else term_weights)
        unknown = set(weights) - set(PRIOR_TERMS)
        if unknown:
            raise ValueError(f"prior terms must be from {PRIOR_TERMS} (got {sorted(unknown)})")
        self.term_weights = weights
        self.w = _weights(size, cutoff)
        self.n = size * size

    def _energy(self, g):
        """E of images g (..., S, S) and dE/dg."""
        spectrum = np.fft.fft2(g)
        energy = np.sum(self.w * np.abs(spectrum) ** 2, axis=(-2, -1)) / self.n ** 2
        grad = 2.0 * np.real(np.fft.ifft2(self.w * spectrum)) / self.n
        return energy, grad

    def __call__(self, m):
        """Value (float) and gradient (C, S, S) of the weighted prior terms; also the per-term values."""
        m = np.asarray(m, np.float64)
        channels = m.shape[0]
        centred = m - m.mean(axis=(1, 2), keepdims=True)
        s = np.sqrt(np.mean(centred ** 2, axis=(1, 2), keepdims=True) + WHITEN_FLOOR ** 2)
        z = centred / s
        a = np.zeros_like(m)
        terms = {}
        for term, power in (("mean", 1), ("variance", 2), ("skewness", 3), ("kurtosis", 4)):
            weight = self.term_weights.get(term, 0.0) / GAUSSIAN_VARIANCE[power]
            if not weight:
                continue
            energy, grad = self._energy(z ** power)
            terms[term] = float(weight * energy.sum())
            a += weight * grad * power * z ** (power - 1)
        weight = self.term_weights.get("correlation", 0.0)
        if weight and channels > 1:
            first, second = np.triu_indices(channels, 1)
            energy, grad = self._energy(z[first] * z[second])
            pair_weight = weight / (channels - 1)
            terms["correlation"] = float(pair_weight * energy.sum())
            np.add.at(a, first, pair_weight * grad * z[second])
            np.add.at(a, second, pair_weight * grad * z[first])
        gradient = (a - a.mean(axis=(1, 2), keepdims=True)
                    - z * np.mean(a * z, axis=(1, 2), keepdims=True)) / s
        return float(sum(terms.values())), gradient, terms
