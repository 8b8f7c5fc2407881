r"""Image measures of the input checks: how blurred a photo is, and how much detail it shows.

The blur measure (:func:`blur_px`) estimates the Gaussian blur of the
photo, in pixels at the analysis size, from the image's own gradient
energy after two further blurs. For a natural image, whose power spectrum
falls as :math:`1/k^2`, the gradient energy after a Gaussian blur of
:math:`t` on top of the photo's own blur :math:`b` is
:math:`E(t) \propto 1 / \sqrt{b^2 + t^2}`, so with
:math:`R^2 = E(t_2) / E(t_1)`

.. math::

    b = \sqrt{\frac{R^2 t_2^2 - t_1^2}{1 - R^2}}

(:data:`BLUR_SCALES` = (2, 4) px). Energy below :data:`BLUR_FLOOR`, about
a fifteenth of one 8-bit code step per pixel, counts as no detail, so JPEG
blocking and noise in a strongly blurred photo do not read as sharpness.
The estimate rises with the blur: on the repository's 14 real photos,
blurred by a Gaussian of sigma 0 / 2 / 4 / 8 / 16 px and saved as JPEG, it
is at most 3.4 px sharp and at least 6.5 px at sigma 8 (tests/capture).
Blur effect (Crete-Roffet et al. 2007, [1]_) is not used: on JPEG photos it
falls again above sigma 4 and passes sigma 8 as sharp.

The detail contrast (:func:`texture_contrast`) is the standard deviation of
an image minus its blur by :data:`TEXTURE_SIGMA` of its long side: 0 for a
uniform or smoothly shaded frame, about 0.01 and more for a photo of a
material.

References
----------
.. [1] F. Crete, T. Dolmiere, P. Ladret and M. Nicolas, "The blur effect:
   perception and estimation with a new no-reference perceptual blur
   metric", Proc. SPIE 6492, Human Vision and Electronic Imaging XII, 2007
   (``skimage.measure.blur_effect``).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["BLUR_SCALES", "BLUR_FLOOR", "TEXTURE_SIGMA", "blur_px", "texture_contrast"]

BLUR_SCALES = (2.0, 4.0)
"""Standard deviations (pixels at the analysis size) of the two further blurs of :func:`blur_px`."""

BLUR_FLOOR = 1e-6
"""Gradient energy per pixel (sRGB units squared) added to both energies of :func:`blur_px`: the no-detail floor."""

TEXTURE_SIGMA = 1 / 64
"""Blur removed by :func:`texture_contrast`, a fraction of the image's long side."""


def blur_px(image):
    """Estimated Gaussian blur of an image, in its pixels (the module docstring).

    Parameters
    ----------
    image : (M, N) ndarray
        Grey image, display-encoded (sRGB) values in [0, 1].

    Returns
    -------
    float
        The blur's standard deviation in pixels, 0 for a sharp image; it
        rises with the blur.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> sharp = cv2.GaussianBlur(rng.uniform(0, 1, (256, 256)).astype(np.float32), (0, 0), 1.0)
    >>> blurred = cv2.GaussianBlur(sharp, (0, 0), 6.0)
    >>> blur_px(sharp) < 3 < blur_px(blurred)
    True
    """
    image = np.asarray(image, np.float32)
    t1, t2 = BLUR_SCALES
    energy = lambda t: _gradient_energy(cv2.GaussianBlur(image, (0, 0), t, borderType=cv2.BORDER_REFLECT))
    ratio = min((energy(t2) + BLUR_FLOOR) / (energy(t1) + BLUR_FLOOR), 1.0 - 1e-9)
    return float(np.sqrt(max(ratio * t2**2 - t1**2, 0.0) / (1.0 - ratio)))


def texture_contrast(image):
    """Detail contrast of an image: the standard deviation of what a blur by :data:`TEXTURE_SIGMA` removes.

    Parameters
    ----------
    image : (M, N) ndarray
        Grey image, display-encoded (sRGB) values in [0, 1].

    Returns
    -------
    float
        0 for a uniform or smoothly shaded image (flash fall-off, vignetting);
        about 0.01 and more for a photo of a material (the module docstring).

    Examples
    --------
    >>> texture_contrast(np.full((64, 64), 0.5))
    0.0
    >>> texture_contrast(np.random.default_rng(0).uniform(0, 1, (64, 64))) > 0.1
    True
    """
    image = np.asarray(image, np.float32)
    detail = image - cv2.GaussianBlur(image, (0, 0), max(image.shape) * TEXTURE_SIGMA, borderType=cv2.BORDER_REFLECT)
    return round(float(np.std(detail)), 5)


def _gradient_energy(image):
    rows, cols = np.gradient(image)
    return float(np.mean(rows * rows + cols * cols))
