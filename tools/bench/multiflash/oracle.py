"""The oracle: the truth itself, reported as a multi-flash method would report it, on a grid of its own.

It checks the scoring rather than any method: an oracle answer goes through
the same mapping (:mod:`tools.bench.multiflash.mapping`) and figures as a
real result, so it must score near zero error, and anything else it scores
is the benchmark's own resampling loss.

Its grid: ``shape`` texels of ``scale`` truth texels each, turned by
``rotation_deg`` (counter-clockwise in world axes) and centred ``shift_m``
from the truth's centre. With ``Q`` its texel (col, row, 1) -> truth texel
map, its maps are the truth read at ``Q v`` (bicubic, the truth repeated
periodically, as the sample is) with normals and anisotropy directions
turned into its frame, and its ``texel_to_photo[i]`` is ``T_i Q`` for the
truth's homographies ``T_i``, so the scoring's mapping back is exactly
``Q^{-1}``.
"""

from __future__ import annotations

import cv2
import numpy as np

from server.material import SVBRDF
from server.material.microfacet import MIN_ROUGHNESS
from server.methods import FitResult

from tools.bench.multiflash.mapping import apply


def oracle_grid(truth_shape, texel_size, shape, *, scale=1.0, rotation_deg=30.0, shift_m=(0.0, 0.0)):
    """Q: oracle texel (col, row, 1) -> truth texel (col, row, 1) (module notes), and the oracle's texel size."""
    def to_world(grid_shape, t):
        return np.array([[t, 0.0, -(grid_shape[1] - 1) / 2.0 * t], [0.0, -t, (grid_shape[0] - 1) / 2.0 * t],
                         [0.0, 0.0, 1.0]])

    rho = np.radians(rotation_deg)
    turn = np.array([[np.cos(rho), -np.sin(rho), shift_m[0]], [np.sin(rho), np.cos(rho), shift_m[1]], [0, 0, 1.0]])
    q = np.linalg.solve(to_world(truth_shape, texel_size), turn @ to_world(shape, texel_size * scale))
    return q / q[2, 2], texel_size * scale


def oracle_result(capture, *, shape=None, scale=0.5, rotation_deg=30.0, shift_m=(0.0, 0.0)):
    """The truth as a multi-flash :class:`~server.methods.FitResult` on another grid (module notes).

    Parameters
    ----------
    capture : HandheldCapture
        The truth and its photos.
    shape : (int, int), optional
        (rows, cols) of the oracle grid; default the size that spans 3/4 of the truth's side.
    scale : float
        Oracle texel size over the truth's; finer than the truth, the two resamplings (onto the oracle grid
        and back) lose little.
    rotation_deg : float
        Turn of the oracle grid relative to the truth (degrees, counter-clockwise in world axes).
    shift_m : (float, float)
        World position (metres) of the oracle grid's centre.

    Returns
    -------
    FitResult
        GGX maps of ``shape``, ``info["registration"]`` as :mod:`server.multiflash` reports it (reference 0,
        ``texel_to_photo``, ``texel_size``, ``units`` "m", per photo ``camera_position``, ``light_position``,
        ``distance_ratio``, ``viewing_angle_deg``), and a ``coverage`` image of ones.
    """
    truth = capture.material
    shape = tuple(round(0.75 * n / scale) for n in truth.shape) if shape is None else tuple(shape)
    q, texel = oracle_grid(truth.shape, capture.texel_size, shape, scale=scale, rotation_deg=rotation_deg,
                           shift_m=shift_m)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    u, v = apply(q, cols, rows)

    def read(a, low=-np.inf, high=np.inf):
        out = cv2.remap(np.asarray(a, np.float32), u.astype(np.float32), v.astype(np.float32), cv2.INTER_CUBIC,
                        borderMode=cv2.BORDER_WRAP)
        return np.clip(out.reshape(shape + np.shape(a)[2:]), low, high)

    rho = np.radians(rotation_deg)
    raw = read(truth.normal).astype(np.float64)
    normal = np.stack([np.cos(rho) * raw[..., 0] + np.sin(rho) * raw[..., 1],
                       -np.sin(rho) * raw[..., 0] + np.cos(rho) * raw[..., 1], raw[..., 2]], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    maps = {"diffuse": read(truth.diffuse, 0.0, 1.0), "specular": read(truth.specular, 0.0, 1.0),
            "roughness": read(truth.roughness, MIN_ROUGHNESS, 1.0), "normal": normal}
    if truth.is_anisotropic:
        phi = truth.anisotropy_rotation
        axis = read(np.stack([np.cos(2 * phi), np.sin(2 * phi)], axis=-1))
        maps["anisotropy"] = read(truth.anisotropy, 0.0, 1.0)
        maps["anisotropy_rotation"] = np.mod(0.5 * np.arctan2(axis[..., 1], axis[..., 0]) - rho, np.pi)
    back = np.array([[np.cos(rho), np.sin(rho)], [-np.sin(rho), np.cos(rho)]])

    def local(point):
        xy = back @ (np.asarray(point[:2], np.float64) - np.asarray(shift_m, np.float64))
        return [float(xy[0]), float(xy[1]), float(point[2])]

    cameras = [local(shot.C) for shot in capture.shots]
    distances = [np.linalg.norm(c) for c in cameras]
    photos = [{"name": shot.file, "camera_position": cameras[i], "light_position": local(shot.light.position),
               "distance_ratio": float(distances[i] / distances[0]),
               "viewing_angle_deg": float(np.degrees(np.arccos(cameras[i][2] / distances[i])))}
              for i, shot in enumerate(capture.shots)]
    registration = {"reference": 0, "texel_size": texel, "units": "m", "photos": photos,
                    "texel_to_photo": [(shot.homography @ q / (shot.homography @ q)[2, 2]).tolist()
                                       for shot in capture.shots]}
    result = SVBRDF(**maps, model="ggx", metadata={"method": "oracle"})
    return FitResult(result, extra_images={"photo_share": np.ones(shape, np.float32)},
                     info={"registration": registration})
