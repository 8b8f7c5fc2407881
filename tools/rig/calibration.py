"""Rig calibration with OpenCV: camera intrinsics, sample plane, monitor pose, emission falloff.

Frames (see :mod:`server.fourier.rig`): world z = 0 is the sample plane, the
printed ChArUco board lies on it centred on the origin with its image's top
toward world +y. OpenCV board coordinates (x right, y down the board image, z
into the board) map to world as ``(x - Bw/2, Bh/2 - y, -z)``. The camera is
not moved between the calibration photos and the capture, so the two board
poses (sample plane and monitor) chain into one world frame.

Every step raises :class:`CalibrationError` (a :class:`~server.fourier.RigDataError`,
code ``calibration``) with what to fix when it does not converge.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from server.fourier import Emission, Rig, RigDataError

ARUCO_DICT = cv2.aruco.DICT_5X5_100


class CalibrationError(RigDataError):
    def __init__(self, message):
        super().__init__("calibration", message)


@dataclasses.dataclass(frozen=True)
class Board:
    """A ChArUco board: ``squares`` (cols, rows), ``square_m`` side, markers ``marker_ratio`` of a square."""

    squares: tuple = (8, 6)
    square_m: float = 0.03
    marker_ratio: float = 0.7

    def opencv(self):
        dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICT)
        return cv2.aruco.CharucoBoard(tuple(self.squares), self.square_m, self.square_m * self.marker_ratio,
                                      dictionary)

    @property
    def size_m(self):
        return self.squares[0] * self.square_m, self.squares[1] * self.square_m

    def image(self, px_per_square):
        """The board as an 8-bit image (no margin): pixel (x, y) is board point (x, y) * square_m / px_per_square."""
        cols, rows = self.squares
        return self.opencv().generateImage((cols * px_per_square, rows * px_per_square), marginSize=0)


def detect_board(image, board):
    """ChArUco corners of ``board`` in an image: (object points (N, 3) board metres, image points (N, 2))."""
    gray = _gray8(image)
    detector = cv2.aruco.CharucoDetector(board.opencv())
    corners, ids, _, _ = detector.detectBoard(gray)
    if corners is None or ids is None or len(ids) < 6:
        found = 0 if ids is None else len(ids)
        raise CalibrationError(f"the ChArUco board was not found ({found} corners, at least 6 needed): make sure "
                               "it is fully in view, in focus and evenly lit")
    obj, img = board.opencv().matchImagePoints(corners, ids)
    return obj.reshape(-1, 3).astype(np.float64), img.reshape(-1, 2).astype(np.float64)


def calibrate_intrinsics(images, board, *, max_rms_px=1.0):
    """Camera matrix K (3, 3), distortion coefficients and RMS reprojection error from several board views."""
    if len(images) < 3:
        raise CalibrationError(f"intrinsics need at least 3 views of the board, got {len(images)}")
    objs, imgs = [], []
    for image in images:
        try:
            obj, img = detect_board(image, board)
        except CalibrationError:
            continue
        objs.append(obj.astype(np.float32))
        imgs.append(img.astype(np.float32))
    if len(objs) < 3:
        raise CalibrationError(f"the board was found in only {len(objs)} of {len(images)} views; at least 3 are needed")
    h, w = images[0].shape[:2]
    rms, k, dist, _, _ = cv2.calibrateCamera(objs, imgs, (w, h), None, None)
    if not np.isfinite(rms) or rms > max_rms_px:
        raise CalibrationError(f"camera calibration did not converge (RMS {rms:.2f} px > {max_rms_px} px): "
                               "take more views at varied angles, covering the whole frame")
    return k, dist.reshape(-1), float(rms)


def board_pose(image, board, k, dist, *, max_rms_px=2.0):
    """Pose (R (3, 3), t (3,)) of the board in the camera frame, and the RMS reprojection error."""
    obj, img = detect_board(image, board)
    ok, rvec, tvec = cv2.solvePnP(obj, img, k, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError("the board pose could not be solved: retake the photo")
    proj, _ = cv2.projectPoints(obj, rvec, tvec, k, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    if rms > max_rms_px:
        raise CalibrationError(f"the board pose does not fit (RMS {rms:.2f} px): is the board flat?")
    return cv2.Rodrigues(rvec)[0], tvec.reshape(3), rms


def board_to_world(board):
    """(4, 4) transform from sample-board coordinates to world (the board centred on the origin)."""
    bw, bh = board.size_m
    m = np.diag([1.0, -1.0, -1.0, 1.0])
    m[:3, 3] = [-bw / 2, bh / 2, 0.0]
    return m


def _pose_matrix(r, t):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, t
    return m


def rig_geometry(sample_pose, monitor_pose, board, monitor_board_px, monitor_px, pixel_pitch_m):
    """Camera position and monitor rectangle in world coordinates from the two board poses.

    Parameters
    ----------
    sample_pose, monitor_pose : (R, t)
        Board poses in the camera frame (:func:`board_pose`): the printed board on the
        sample plane, and the board displayed on the monitor (detected with its
        displayed size, ``square_m`` = pixels per square x pixel pitch).
    board : Board
        The printed board (it defines the world frame).
    monitor_board_px : (int, int)
        (left, top) monitor pixel of the displayed board's corner.
    monitor_px : (int, int)
        Monitor resolution (cols, rows).
    pixel_pitch_m : float
        Monitor pixel size (metres).

    Returns
    -------
    dict
        ``eye``, ``monitor_centre``, ``monitor_u``, ``monitor_v``, ``monitor_size_m`` for :class:`Rig`.
    """
    cam_from_sample = _pose_matrix(*sample_pose)
    world_from_cam = board_to_world(board) @ np.linalg.inv(cam_from_sample)
    cam_from_monitor_board = _pose_matrix(*monitor_pose)
    world_from_mboard = world_from_cam @ cam_from_monitor_board
    left, top = monitor_board_px
    cols, rows = monitor_px

    def world(c, r):
        """Monitor pixel centre (c, r) -> displayed-board metres -> world."""
        b = np.array([(c + 0.5 - left) * pixel_pitch_m, (r + 0.5 - top) * pixel_pitch_m, 0.0, 1.0])
        return (world_from_mboard @ b)[:3]

    centre = world((cols - 1) / 2, (rows - 1) / 2)
    u = world(cols - 1, (rows - 1) / 2) - world(0, (rows - 1) / 2)
    v = world((cols - 1) / 2, 0) - world((cols - 1) / 2, rows - 1)
    u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
    v = v - (v @ u) * u
    v /= np.linalg.norm(v)
    eye = world_from_cam[:3, 3]
    return {"eye": tuple(eye), "monitor_centre": tuple(centre), "monitor_u": tuple(u), "monitor_v": tuple(v),
            "monitor_size_m": (cols * pixel_pitch_m, rows * pixel_pitch_m)}


def fit_emission(cos_theta, values, *, reference_albedo=0.8, max_residual=0.1):
    """Emission exponent k and white radiance from white-reference readings under monitor spots.

    Parameters
    ----------
    cos_theta : (N,) array_like
        Cosines of the spots' emission angles toward the reference.
    values : (N,) array_like
        Readings divided by the spots' known geometric factor
        ``area * cos_m * cos_i / (pi r^2)`` (so they equal ``R rho E(theta)``).
    reference_albedo : float
        Diffuse albedo of the white reference.

    Returns
    -------
    (Emission, float)
        ``cos^k`` falloff and the white radiance R.
    """
    c = np.asarray(cos_theta, np.float64)
    v = np.asarray(values, np.float64)
    if c.size < 3 or np.any(v <= 0) or np.ptp(c) < 0.02:
        raise CalibrationError("the emission falloff needs at least 3 bright spot readings at different angles")
    a = np.column_stack([np.ones_like(c), np.log(c)])
    coef, *_ = np.linalg.lstsq(a, np.log(v), rcond=None)
    resid = np.log(v) - a @ coef
    if np.sqrt(np.mean(resid ** 2)) > max_residual or not 0 <= coef[1] < 20:
        raise CalibrationError("the emission readings do not follow a smooth falloff: check that nothing moved "
                               "and that no other light changed during the calibration")
    return Emission.cosine_power(float(coef[1])), float(np.exp(coef[0]) / reference_albedo)


def texel_homography(k, sample_pose, board, shape, size_m):
    """Homography texel (col, row) -> photo pixel (x, y) of the sample's texel grid (undistorted photos)."""
    rows, cols = shape
    h = size_m / cols
    cam_from_world = _pose_matrix(*sample_pose) @ np.linalg.inv(board_to_world(board))
    a = np.array([[h, 0, -(cols - 1) / 2 * h], [0, -h, (rows - 1) / 2 * h], [0, 0, 0], [0, 0, 1]])
    hom = k @ cam_from_world[:3] @ a
    return hom / hom[2, 2]


def make_rig(geometry, monitor_px, emission, radiance):
    """The calibrated :class:`Rig` (its white radiance measured: the solved albedos are absolute)."""
    return Rig(monitor_px=tuple(monitor_px), emission=emission, radiance=radiance, radiance_calibrated=True,
               **geometry)


def _gray8(image):
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(np.round(np.asarray(img, np.float64) * 255), 0, 255).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
