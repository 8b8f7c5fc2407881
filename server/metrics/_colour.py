"""Colour differences as a viewer sees them."""

from __future__ import annotations

import numpy as np


def delta_e2000(linear_a, linear_b) -> float:
    """CIE Delta E 2000 between two linear RGB colours.

    Each colour is clipped to [0, 1], sRGB-encoded
    (:func:`server.capture.linear_to_srgb`) and converted to CIELAB (D65) by
    :func:`skimage.color.rgb2lab`. Below 1 the difference is invisible; 2-3 is
    seen side by side.

    Parameters
    ----------
    linear_a, linear_b : (3,) array_like
        Linear RGB, display-referred (1 = white).

    Returns
    -------
    float

    Examples
    --------
    >>> round(delta_e2000([0.2, 0.2, 0.2], [0.2, 0.2, 0.2]), 6)
    0.0
    """
    from skimage.color import deltaE_ciede2000, rgb2lab

    from server.capture import linear_to_srgb

    def lab(colour):
        encoded = linear_to_srgb(np.clip(np.asarray(colour, np.float64).reshape(3), 0.0, 1.0))
        return rgb2lab(np.asarray(encoded, np.float64).reshape(1, 1, 3))

    return float(deltaE_ciede2000(lab(linear_a), lab(linear_b))[0, 0])
