"""A whole simulated session: :func:`simulate`, the display's error, then :func:`capture`."""

from __future__ import annotations

import numpy as np

from ..data import Measurements
from ..patterns import FREQUENCIES
from ._display import display_error
from ._noise_free import simulate
from ._photos import capture


def simulate_measurements(material, rig, points, *, rng=None, frequencies=FREQUENCIES, read_noise=0.0,
                          shot_noise=0.0, ambient=0.0, white_level=np.inf, n_frames=None, pixel_hold=(0.0, 0.0),
                          **quadrature):
    """:func:`simulate` then :func:`capture`: a ready :class:`~server.fourier.data.Measurements`.

    ``quadrature`` passes ``cell_m``, ``fine_cells``, ``fine_sub`` and ``chunk`` on.
    ``n_frames`` (and ``pixel_hold``) adds the display's error (:func:`display_error`).
    A zero ``read_noise`` and ``shot_noise`` gives sigma = 1e-4 of the DC level
    (the solver needs a positive noise scale).
    """
    z, dc = simulate(material, rig, points, frequencies=frequencies, **quadrature)
    error = None
    if n_frames:
        error = display_error(material, rig, points, n_frames=n_frames, frequencies=frequencies,
                              pixel_hold=pixel_hold)
    noisy, sigma, valid = capture(z, dc, rng=rng, read_noise=read_noise, shot_noise=shot_noise,
                                  ambient=ambient, white_level=white_level, photo_error=error)
    if read_noise == 0 and shot_noise == 0:
        sigma = np.full(sigma.shape, max(1e-4 * float(np.mean(dc)), 1e-12), np.float32)
    return Measurements(noisy, frequencies, points, sigma, valid)
