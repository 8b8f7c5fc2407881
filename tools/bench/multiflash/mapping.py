"""A result's maps on the truth's texel grid, and how well the method registered the photos.

Texel coordinates are (col, row) with texel centres at integers; homographies
act on homogeneous (col, row, 1) or (x, y, 1) and are 3 x 3 float64 arrays.

- **The mapping.** A multi-flash result reports ``texel_to_photo[i]`` (its
  texel -> photo i pixel, :mod:`server.multiflash`'s report) and the
  capture's truth has ``homography`` (truth texel -> photo i pixel,
  :mod:`server.synth.handheld`). Through the reference photo r, truth texel
  u lands on result texel :math:`P u` with

  .. math:: P = M_r^{-1}\\, T_r

  (:func:`truth_to_result`). A result on photo 0's own pixel grid (two-shot)
  has :math:`P = T_0`; one already on the truth grid, the identity.
- **Resampling** (:func:`onto_truth`): every map is read at :math:`P u` with
  ``cv2.remap`` (bicubic, which keeps fine normal detail that bilinear
  reads blur; clipped back to each map's range). The map frames differ by the in-plane rotation
  of P: at each truth texel, the rotation angle of the polar decomposition
  of P's Jacobian in world axes (x right, y up),
  :math:`\\theta = \\operatorname{atan2}(\\partial x/\\partial row - \\partial y/\\partial col,\\;
  \\partial x/\\partial col + \\partial y/\\partial row)` (:func:`in_plane_rotation`);
  normals' tangent components are turned by :math:`-\\theta` and
  anisotropy directions (read as doubled-angle vectors, an axis has period
  pi) lose :math:`\\theta`. A truth texel counts (``covered``) where P u lies
  inside the result's grid and, where the result reports a ``coverage``
  image (photos per texel), at least one photo saw it.
- **Registration** (:func:`registration_figures`): per photo, the residual
  misregistration ``|M_i P u - T_i u|`` over the covered texels photo i
  sees, in pixels scaled to a 1024 px long side (zero for the reference by
  construction: P is defined through it); and, after a least-squares
  similarity (rotation, scale, shift) of the result's world frame onto the
  truth's from the same texels, the camera direction error (degrees, seen
  from the plane point at the result's map centre) and the distance-ratio
  error (|recovered / true - 1|, distances to that point over the
  reference's).
"""

from __future__ import annotations

import cv2
import numpy as np

from server.material import SVBRDF
from server.material.microfacet import MIN_ROUGHNESS

REFERENCE_LONG_SIDE = 1024
"""Long side (px) the misregistration is expressed at."""
_REGISTRATION_STRIDE = 4
"""Every this many truth texels (both axes) enter the registration figures."""


def apply(homography, cols, rows):
    """``homography`` applied to texel coordinates: arrays (cols, rows) -> (x, y), any matching shapes."""
    h = np.asarray(homography, np.float64)
    w = h[2, 0] * cols + h[2, 1] * rows + h[2, 2]
    return (h[0, 0] * cols + h[0, 1] * rows + h[0, 2]) / w, (h[1, 0] * cols + h[1, 1] * rows + h[1, 2]) / w


def truth_to_result(texel_to_photo, truth_homography):
    """P = inv(M_r) T_r: truth texel (col, row, 1) -> result texel, through the reference photo (module notes)."""
    p = np.linalg.solve(np.asarray(texel_to_photo, np.float64), np.asarray(truth_homography, np.float64))
    return p / p[2, 2]


def in_plane_rotation(homography, shape):
    """Per-texel in-plane rotation angle (radians, counter-clockwise in world axes) of ``homography``.

    Parameters
    ----------
    homography : (3, 3) ndarray
        Truth texel -> result texel.
    shape : (int, int)
        (rows, cols) of the truth grid.

    Returns
    -------
    (rows, cols) float64 ndarray
    """
    h = np.asarray(homography, np.float64)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    x, y = apply(h, cols, rows)
    w = h[2, 0] * cols + h[2, 1] * rows + h[2, 2]
    dx_dcol, dx_drow = (h[0, 0] - x * h[2, 0]) / w, (h[0, 1] - x * h[2, 1]) / w
    dy_dcol, dy_drow = (h[1, 0] - y * h[2, 0]) / w, (h[1, 1] - y * h[2, 1]) / w
    return np.arctan2(dx_drow - dy_dcol, dx_dcol + dy_drow)


def onto_truth(svbrdf, homography, shape, coverage=None):
    """A result's maps resampled onto the truth grid (module notes).

    Parameters
    ----------
    svbrdf : SVBRDF
        The result, on its own (h, w) grid.
    homography : (3, 3) ndarray
        P, truth texel -> result texel.
    shape : (int, int)
        (rows, cols) of the truth grid.
    coverage : (h, w) ndarray, optional
        Share of the photos that saw each result texel (the method's
        ``photo_share``); texels no photo saw do not count.

    Returns
    -------
    maps : SVBRDF
        Of ``shape``; texels outside the result repeat its border.
    covered : (rows, cols) bool ndarray
        The truth texels the result covers.
    """
    h, w = svbrdf.shape
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    x, y = apply(homography, cols, rows)
    covered = (x >= -0.5) & (x <= w - 0.5) & (y >= -0.5) & (y <= h - 0.5)
    mx, my = x.astype(np.float32), y.astype(np.float32)

    def remap(a, interpolation=cv2.INTER_CUBIC):
        out = cv2.remap(np.asarray(a, np.float32), mx, my, interpolation, borderMode=cv2.BORDER_REPLICATE)
        return out.reshape(shape + np.shape(a)[2:])

    if coverage is not None:
        covered &= remap(coverage, cv2.INTER_NEAREST) > 0
    theta = in_plane_rotation(homography, shape)
    cos, sin = np.cos(theta), np.sin(theta)
    raw = remap(svbrdf.normal).astype(np.float64)
    normal = np.stack([cos * raw[..., 0] + sin * raw[..., 1], -sin * raw[..., 0] + cos * raw[..., 1], raw[..., 2]],
                      axis=-1)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    maps = {"diffuse": np.clip(remap(svbrdf.diffuse), 0.0, 1.0),
            "specular": np.clip(remap(svbrdf.specular), 0.0, 1.0),
            "roughness": np.clip(remap(svbrdf.roughness), MIN_ROUGHNESS, 1.0), "normal": normal.astype(np.float32)}
    if svbrdf.is_anisotropic:
        phi = svbrdf.anisotropy_rotation
        axis = remap(np.stack([np.cos(2 * phi), np.sin(2 * phi)], axis=-1))
        maps["anisotropy"] = np.clip(remap(svbrdf.anisotropy), 0.0, 1.0)
        maps["anisotropy_rotation"] = np.mod(0.5 * np.arctan2(axis[..., 1], axis[..., 0]) - theta, np.pi)
    return SVBRDF(**maps, model=svbrdf.model, metadata=dict(svbrdf.metadata)), covered


def _world(cols, rows, shape, texel_size):
    """World (x, y) of texel coordinates of a grid of ``shape`` centred on its origin."""
    return (cols - (shape[1] - 1) / 2.0) * texel_size, ((shape[0] - 1) / 2.0 - rows) * texel_size


def similarity(source, target):
    """Least-squares 2-D similarity ``target ~ s R(theta) source + b`` (Umeyama 1991).

    Parameters
    ----------
    source, target : (N, 2) ndarray

    Returns
    -------
    scale : float
    theta : float
        Radians, counter-clockwise.
    shift : (2,) ndarray
    """
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    a, b = source - mu_s, target - mu_t
    dot = np.sum(a * b)
    cross = np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    theta = np.arctan2(cross, dot)
    scale = np.hypot(dot, cross) / max(np.sum(a * a), 1e-300)
    rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    return float(scale), float(theta), mu_t - scale * rot @ mu_s


def _angle_deg(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b))))


def registration_figures(registration, capture, homography, covered, result_shape):
    """Per-photo registration errors of a method's report against the truth (module notes).

    Parameters
    ----------
    registration : dict
        The method's ``info["registration"]``: ``reference``, ``texel_to_photo``, ``texel_size`` and per photo
        ``camera_position`` and ``distance_ratio`` (any of the last two may be missing).
    capture : HandheldCapture
        The truth.
    homography : (3, 3) ndarray
        P, truth texel -> result texel (:func:`truth_to_result`).
    covered : (rows, cols) bool ndarray
        The truth texels the result covers.
    result_shape : (int, int)
        (h, w) of the result grid.

    Returns
    -------
    dict
        ``frame``: the similarity of the result's world frame onto the truth's (``scale``: result units per
        metre, ``rotation_deg``); ``photos``: per photo ``misregistration_rms_px``, ``misregistration_p95_px``
        (at a 1024 px long side), ``camera_direction_error_deg``, ``distance_ratio_error`` (None where the
        report or the covered texels do not allow it).
    """
    shape = capture.material.shape
    rows, cols = np.nonzero(covered[::_REGISTRATION_STRIDE, ::_REGISTRATION_STRIDE])
    rows, cols = rows * float(_REGISTRATION_STRIDE), cols * float(_REGISTRATION_STRIDE)
    x, y = apply(homography, cols, rows)
    photos_report = list(registration.get("photos") or [])
    ref = int(registration.get("reference", 0))
    frame, origin = None, None
    texel = registration.get("texel_size")
    if rows.size >= 3 and texel:
        truth_xy = np.column_stack(_world(cols, rows, shape, capture.texel_size))
        result_xy = np.column_stack(_world(x, y, result_shape, float(texel)))
        scale, theta, shift = similarity(truth_xy, result_xy)
        rot = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        origin = np.r_[rot.T @ (-shift) / scale, 0.0]           # the result's map centre in the truth frame
        frame = {"scale": scale, "rotation_deg": float(np.degrees(theta)), "theta": theta}
    true_distance = [np.linalg.norm(s.C - origin) if origin is not None else None for s in capture.shots]
    photos = []
    for i, shot in enumerate(capture.shots):
        figures = {"misregistration_rms_px": None, "misregistration_p95_px": None,
                   "camera_direction_error_deg": None, "distance_ratio_error": None}
        matrices = registration.get("texel_to_photo") or []
        if i < len(matrices) and rows.size:
            width, height = capture.perspective.photos[i].shape[1::-1]
            ex, ey = apply(matrices[i], x, y)
            tx, ty = apply(shot.homography, cols, rows)
            seen = (tx >= 0) & (tx <= width - 1) & (ty >= 0) & (ty <= height - 1)
            if seen.any():
                error = np.hypot(ex - tx, ey - ty)[seen] * REFERENCE_LONG_SIDE / max(width, height)
                figures["misregistration_rms_px"] = float(np.sqrt(np.mean(error**2)))
                figures["misregistration_p95_px"] = float(np.percentile(error, 95))
        entry = photos_report[i] if i < len(photos_report) else {}
        camera = entry.get("camera_position")
        if frame is not None and camera is not None:
            c, s = np.cos(-frame["theta"]), np.sin(-frame["theta"])
            direction = np.array([c * camera[0] - s * camera[1], s * camera[0] + c * camera[1], camera[2]])
            figures["camera_direction_error_deg"] = _angle_deg(direction, shot.C - origin)
        ratio = entry.get("distance_ratio")
        if frame is not None and ratio is not None and ref < len(true_distance):
            figures["distance_ratio_error"] = abs(float(ratio) / float(true_distance[i] / true_distance[ref]) - 1.0)
        photos.append(figures)
    if frame is not None:
        del frame["theta"]
    return {"frame": frame, "photos": photos}
