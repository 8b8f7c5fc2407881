"""The trivial answers a multi-flash method must beat, from perfectly registered photos.

Both answers here start from the truth-rectified photos (:func:`rectify`):
every flash photo warped onto the truth's texel grid with its *true*
homography, so they get perfect registration and the true cameras and
flashes; what they lack is any per-texel fit. (The third trivial answer,
two-shot on photo 0 and the guide, runs through the product's pipeline in
:mod:`tools.bench.multiflash.runner`.) Exposures are unknown to every
answer: each photo's gain relative to photo 0 is estimated. Albedos come out
at a plausible scale (:func:`server.material.plausible_albedo`).

- :func:`mean_photo` -- the photos divided by the flash shading of a white
  diffuse (flat normals), each brought to photo 0's exposure by the median
  ratio over the texels both see, averaged over the photos that see a texel
  unclipped: the diffuse albedo, no specular, flat normals;
- :func:`best_homogeneous` -- the best single homogeneous GGX material for
  all K photos: constant diffuse RGB, F0 (grey, then RGB from the best grey
  answer), roughness and K - 1 log gains, least squares with the
  renderer's exact Jacobian (:func:`server.material.render_jacobian`) on a
  :data:`FIT_SIDE` px copy, from each of
  :data:`tools.bench.baselines.HOMOGENEOUS_STARTS`.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from scipy.optimize import least_squares

from server.material import SVBRDF, PointLight, plausible_albedo, render, render_jacobian
from server.material.microfacet import MIN_ROUGHNESS
from server.synth import texel_points

from tools.bench.baselines import HOMOGENEOUS_STARTS
from tools.bench.inputs import CLIPPED
from tools.bench.multiflash.mapping import apply

FIT_SIDE = 32
"""Side (texels) of the copy of the rectified photos :func:`best_homogeneous` is fitted on."""
_MIN_SHARED = 64
"""Fewest texels two photos must share for a gain from their median ratio (else the ratio of their means)."""


@dataclasses.dataclass(frozen=True)
class Rectified:
    """The flash photos on the truth grid.

    Attributes
    ----------
    images : (K, S, S, 3) float32 ndarray
        Linear photo values at each truth texel (bilinear).
    valid : (K, S, S) bool ndarray
        The photo sees the texel, unclipped (:data:`tools.bench.inputs.CLIPPED`).
    eyes, lights : (K, 3) float64 ndarray
        The true cameras and flashes (metres).
    texel_size : float
    """

    images: np.ndarray
    valid: np.ndarray
    eyes: np.ndarray
    lights: np.ndarray
    texel_size: float


def rectify(capture):
    """The capture's flash photos warped onto the truth grid with the true homographies (:class:`Rectified`)."""
    side = capture.material.shape[0]
    rows, cols = np.mgrid[0:side, 0:side].astype(np.float64)
    images, valid = [], []
    for shot, photo in zip(capture.shots, capture.perspective.photos):
        height, width = photo.shape[:2]
        image = cv2.warpPerspective(photo, shot.homography, (side, side),
                                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        x, y = apply(shot.homography, cols, rows)
        inside = (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)
        images.append(image)
        valid.append(inside & np.all(image < CLIPPED, axis=-1))
    return Rectified(np.stack(images), np.stack(valid), np.array([s.C for s in capture.shots]),
                     np.array([s.light.position for s in capture.shots]), capture.texel_size)


def _white_shading(shape, texel_size, eye, light):
    """Flash render (H, W) of a white, flat, purely diffuse sample."""
    white = SVBRDF.constant(shape, diffuse=1.0, specular=0.0)
    return render(white, texel_points(shape, texel_size), eye, light)[..., 0].astype(np.float64)


def _gain(reference, other, shared):
    """The factor bringing albedo estimate ``other`` to ``reference``: the median ratio of their channel means
    over the ``shared`` texels (the ratio of the sums where they share few)."""
    a, b = reference[shared].mean(axis=-1), other[shared].mean(axis=-1)
    if shared.sum() >= _MIN_SHARED:
        ratio = a / np.maximum(b, 1e-12)
        return float(np.median(ratio[b > 0])) if np.any(b > 0) else 1.0
    return float(a.sum() / max(b.sum(), 1e-12)) if shared.any() else 1.0


def mean_photo(capture, rectified):
    """The mean photo as the albedo (module notes).

    Returns
    -------
    svbrdf : SVBRDF
        The truth's shape; specular 0, roughness 0.5, flat normals.
    info : dict
        ``gains`` (per photo, relative to photo 0) and ``albedo_normalisation``.
    """
    shape = capture.material.shape
    albedos, valid = [], []
    for image, ok, eye, light in zip(rectified.images, rectified.valid, rectified.eyes, rectified.lights):
        shading = _white_shading(shape, rectified.texel_size, eye, PointLight(tuple(light)))
        albedos.append(np.where(shading[..., None] > 0, image / np.maximum(shading, 1e-30)[..., None], 0.0))
        valid.append(ok & (shading > 0))
    gains = [1.0] + [_gain(albedos[0], a, valid[0] & v) for a, v in zip(albedos[1:], valid[1:])]
    weight = np.stack(valid).astype(np.float64)
    total = np.sum([g * a * w[..., None] for g, a, w in zip(gains, albedos, weight)], axis=0)
    count = weight.sum(axis=0)
    albedo = total / np.maximum(count, 1.0)[..., None]
    seen = count > 0
    albedo[~seen] = albedo[seen].mean(axis=0) if seen.any() else 0.5
    albedo, factor = plausible_albedo(albedo)
    maps = SVBRDF.constant(shape, specular=0.0, roughness=0.5).replace(diffuse=albedo.astype(np.float32),
                                                                       metadata={"method": "mean-photo"})
    return maps, {"gains": gains, "albedo_normalisation": factor}


def _small(rectified, side):
    """The rectified photos and their valid texels area-averaged to (side, side); a small texel is valid where
    all the texels it averages are."""
    images = np.stack([cv2.resize(image, (side, side), interpolation=cv2.INTER_AREA) for image in rectified.images])
    valid = np.stack([cv2.resize(v.astype(np.float32), (side, side), interpolation=cv2.INTER_AREA) == 1.0
                      for v in rectified.valid])
    return images.astype(np.float64), valid


def best_homogeneous(capture, rectified):
    """The best single homogeneous GGX material for all the photos (module notes).

    Returns
    -------
    svbrdf : SVBRDF
        Constant maps of the truth's shape, flat normals.
    info : dict
        ``diffuse``, ``specular``, ``roughness``, ``gains``, ``specular_kind``, ``relative_rms_residual``,
        ``albedo_normalisation``.
    """
    side = min(FIT_SIDE, capture.material.shape[0])
    images, valid = _small(rectified, side)
    if not valid.any():
        valid = np.ones(valid.shape, bool)
    texel = rectified.texel_size * capture.material.shape[0] / side
    points = texel_points((side, side), texel)
    lights = [PointLight(tuple(light)) for light in rectified.lights]
    k = len(lights)
    target = np.concatenate([images[i][valid[i]].ravel() for i in range(k)])

    def unpack(x, n_spec):
        return x[:3], x[3:3 + n_spec], x[3 + n_spec], np.r_[0.0, x[4 + n_spec:]]

    def evaluate(x, n_spec):
        diffuse, f0, roughness, log_gain = unpack(x, n_spec)
        material = SVBRDF.constant((side, side), diffuse=diffuse, specular=f0 if n_spec == 3 else f0[0],
                                   roughness=roughness)
        residuals, columns = [], []
        for i in range(k):
            radiance, jac = render_jacobian(material, points, rectified.eyes[i], lights[i], dtype=np.float64)
            g = np.exp(log_gain[i])
            ok = valid[i]
            spec = jac["specular"][ok] if n_spec == 3 else jac["specular"][ok].sum(axis=-1, keepdims=True)
            block = np.concatenate([jac["diffuse"][ok], spec, jac["roughness"][ok]], axis=-1) * g   # (N, 3, P)
            gains = np.zeros(block.shape[:2] + (k - 1,))
            if i > 0:
                gains[..., i - 1] = g * radiance[ok]
            columns.append(np.concatenate([block, gains], axis=-1).reshape(-1, 4 + n_spec + k - 1))
            residuals.append((g * radiance[ok]).ravel())
        return np.concatenate(residuals) - target, np.concatenate(columns)

    def solve(start, n_spec):
        lower = np.r_[np.zeros(3 + n_spec), MIN_ROUGHNESS, np.full(k - 1, -np.inf)]
        upper = np.r_[np.full(3, np.inf), np.ones(n_spec), 1.0, np.full(k - 1, np.inf)]
        last = {}

        def cached(x):                              # residuals and Jacobian come from one render per photo
            if last.get("x") is None or not np.array_equal(last["x"], x):
                last.update(x=np.copy(x), value=evaluate(x, n_spec))
            return last["value"]

        fit = least_squares(lambda x: cached(x)[0], np.clip(start, lower + 1e-9, upper - 1e-9),
                            jac=lambda x: cached(x)[1], bounds=(lower, upper), method="trf")
        return fit.x, 2.0 * fit.cost

    shading = [_white_shading((side, side), texel, rectified.eyes[i], lights[i]) for i in range(k)]
    level = [images[i][valid[i]].mean() / max(shading[i][valid[i]].mean(), 1e-30) if valid[i].any() else 1.0
             for i in range(k)]
    log_gain = np.log(np.maximum(level[1:], 1e-12) / max(level[0], 1e-12))
    grey = None
    for f0, roughness in HOMOGENEOUS_STARTS:
        diffuse = np.full(3, max(level[0], 1e-6))
        x, cost = solve(np.r_[diffuse, f0, roughness, log_gain], 1)
        if grey is None or cost < grey[1]:
            grey = (x, cost)
    g = grey[0]
    rgb_x, rgb_cost = solve(np.r_[g[:3], np.repeat(g[3], 3), g[4:]], 3)
    use_rgb = rgb_cost < grey[1]
    diffuse, f0, roughness, log_gain = unpack(rgb_x, 3) if use_rgb else unpack(grey[0], 1)
    diffuse, specular, factor = plausible_albedo(diffuse, np.broadcast_to(f0, (3,)))
    maps = SVBRDF.constant(capture.material.shape, diffuse=diffuse, specular=specular, roughness=float(roughness))
    level_rms = max(float(np.sqrt(np.mean(target**2))), 1e-12)
    info = {"diffuse": diffuse.tolist(), "specular": specular.tolist(), "roughness": float(roughness),
            "gains": np.exp(log_gain).tolist(), "specular_kind": "rgb" if use_rgb else "grey",
            "relative_rms_residual": float(np.sqrt(min(grey[1], rgb_cost) / target.size)) / level_rms,
            "albedo_normalisation": factor}
    return maps.replace(metadata={"method": "best-homogeneous"}), info
