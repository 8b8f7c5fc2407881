"""The benchmarks' perceptual figure: LPIPS of renders under the held-out lights.

Both benchmarks (the single-photo one, :mod:`tools.bench.evaluate`, and the
multi-flash one, :mod:`tools.bench.multiflash.scoring`) score a result by
:func:`server.descriptor.lpips_distance` (LPIPS-VGG) between its renders and
the truth's under held-out (eye, light) shots, none of which any photo had.
Albedos are relative (exposures and flash power are unknown), so the
result's renders come scaled by a least-squares radiance scale s. Each pair
of renders is exposed so that the truth's mean linear value over the
compared texels is :data:`EXPOSURE_MEAN`, clipped to [0, 1], sRGB-encoded
(:func:`server.capture.linear_to_srgb`, what LPIPS was trained on) and
area-averaged to :data:`LPIPS_SIDE` px on the long side (sides rounded to
multiples of 16); the figure is the mean over the shots (0 for identical
renders, about 0.1-0.7 for visibly different ones).
"""

from __future__ import annotations

import cv2
import numpy as np

from server import metrics
from server.capture import linear_to_srgb
from server.material import render

EXPOSURE_MEAN = 0.18
"""Mean linear value of the truth's render once exposed for LPIPS (photographic mid-grey)."""
LPIPS_SIDE = 256
"""Long side (px) the renders are area-averaged to for LPIPS."""


def lpips_renders(estimate, truth, covered):
    """Mean LPIPS over the shots of exposure-matched, sRGB-encoded renders (module notes).

    Parameters
    ----------
    estimate, truth : (L, H, W, 3) ndarray
        Linear renders; the estimate already scaled by s and equal to the truth outside ``covered``.
    covered : (H, W) bool ndarray
        The texels compared; the exposure of each shot is set from the truth's mean over them.

    Returns
    -------
    float

    Raises
    ------
    FileNotFoundError
        When the LPIPS graph has not been exported (:mod:`server.descriptor`).
    """
    from server.descriptor import lpips_distance

    rows, cols = covered.shape
    factor = LPIPS_SIDE / max(rows, cols)
    size = (max(16, round(cols * factor / 16) * 16), max(16, round(rows * factor / 16) * 16))
    pairs = []
    for e, t in zip(estimate, truth):
        exposure = EXPOSURE_MEAN / max(float(np.mean(t[covered])), 1e-12)
        encode = lambda image: cv2.resize(np.asarray(linear_to_srgb(np.clip(image * exposure, 0.0, 1.0)),
                                                     np.float32), size, interpolation=cv2.INTER_AREA)
        pairs.append((encode(e), encode(t)))
    first, second = (np.stack(side) for side in zip(*pairs))
    return float(np.mean(lpips_distance(first, second)))


def relit_lpips(estimate, truth, points, geometries, scale):
    """LPIPS of a result's renders against the truth's under held-out shots, over the whole truth.

    Parameters
    ----------
    estimate : SVBRDF
        Maps of the truth's shape, or a tileable tile at the truth's texel
        size, shifted to its best phase and repeated over the truth's extent
        (:func:`server.metrics.tile_over`), as the low-pass relighting figure
        places it (:func:`server.metrics.lowpass_relighting_errors`).
    truth : SVBRDF
        Ground-truth maps (H, W).
    points : (H, W, 3) ndarray
        World positions of the truth's texels (camera heights), ``camera.surface_points()``.
    geometries : sequence of (eye, PointLight)
        The held-out shots: eye positions (3,) and lights.
    scale : float
        The radiance scale s of the estimate's renders (dimensionless; the
        low-pass figure's least-squares ``radiance_scale``).

    Returns
    -------
    dict
        ``lpips`` (dimensionless, :func:`lpips_renders`), ``radiance_scale``
        (``scale``), ``tiled`` (whether ``estimate`` was repeated) and
        ``tile_shift`` (the circular shift applied to it, rows and cols).

    Raises
    ------
    FileNotFoundError
        When the LPIPS graph has not been exported.
    """
    tiled = estimate.shape != truth.shape
    shift = (0, 0)
    if tiled:
        estimate, shift = metrics.tile_over(estimate, truth)
    rendered = np.stack([render(estimate, points, eye, light) for eye, light in geometries]).astype(np.float64)
    true = np.stack([render(truth, points, eye, light) for eye, light in geometries]).astype(np.float64)
    value = lpips_renders(scale * rendered, true, np.ones(truth.shape, bool))
    return {"lpips": value, "radiance_scale": float(scale), "tiled": tiled, "tile_shift": list(shift)}
