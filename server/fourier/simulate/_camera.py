"""A perspective camera photographing the texel grid off axis.

:func:`off_axis_view` places a pinhole camera at the rig's eye and gives the
homography from texel to photo pixel that a session records;
:func:`photograph` makes the photos that camera takes of texel-grid photos
(``read_session`` rectifies them back).
"""

from __future__ import annotations

import cv2
import numpy as np


def off_axis_view(rig, shape, size_m, *, oversample=3.0, roll_deg=10.0):
    """A camera at the rig's eye photographing the texel grid in perspective: (homography, photo size).

    A pinhole at ``rig.eye`` looking at the origin, rolled by ``roll_deg``,
    with the focal length at which the texel grid's smallest footprint is
    ``oversample`` photo pixels across.

    Returns
    -------
    homography : (3, 3) ndarray
        Texel (col, row) -> photo pixel (x, y), the session's ``homography``.
    size : (int, int)
        Photo (width, height) holding the whole grid with a margin.
    """
    rows, cols = (int(v) for v in shape)
    eye = np.asarray(rig.eye, np.float64)
    zc = -eye / np.linalg.norm(eye)
    xc = np.cross(zc, [0.0, 0.0, 1.0])
    if np.linalg.norm(xc) < 1e-9:
        xc = np.array([1.0, 0.0, 0.0])
    xc /= np.linalg.norm(xc)
    yc = np.cross(zc, xc)
    a = np.radians(roll_deg)
    rot = np.stack([np.cos(a) * xc + np.sin(a) * yc, -np.sin(a) * xc + np.cos(a) * yc, zc])   # world -> camera
    h = size_m / cols
    plane = np.array([[h, 0, -(cols - 1) / 2 * h], [0, -h, (rows - 1) / 2 * h], [0, 0, 0], [0, 0, 1.0]])
    project = np.column_stack([rot, -rot @ eye]) @ plane                          # texel -> camera (unit focal)
    corners = np.array([[c, r, 1.0] for c in (-0.5, cols - 0.5) for r in (-0.5, rows - 0.5)])
    cam = corners @ project.T
    xy = cam[:, :2] / cam[:, 2:]
    # the smallest texel footprint (at the far side) in unit-focal image units, from the Jacobian at the corners
    step = []
    for c, r, _ in corners:
        for d in ((1, 0), (0, 1)):
            q0, q1 = project @ [c, r, 1.0], project @ [c + d[0], r + d[1], 1.0]
            step.append(np.linalg.norm(q1[:2] / q1[2] - q0[:2] / q0[2]))
    focal = oversample / min(step)
    margin = 4.0
    lo = xy.min(0) * focal - margin
    size = tuple(int(np.ceil(v)) for v in (xy.max(0) - xy.min(0)) * focal + 2 * margin)
    k = np.array([[focal, 0, -lo[0]], [0, focal, -lo[1]], [0, 0, 1.0]])
    hom = k @ project
    return hom / hom[2, 2], size


def photograph(photos, homography, size):
    """Texel-grid photos (..., H, W, 3) as the camera of ``homography`` sees them: (..., h, w, 3) float32.

    Each photo pixel shows the texel it sees (nearest texel: a texel's value is
    uniform over its footprint), black outside the grid; ``read_session``
    rectifies them back.
    """
    photos = np.asarray(photos, np.float32)
    lead, (rows, cols) = photos.shape[:-3], photos.shape[-3:-1]
    flat = photos.reshape((-1, rows, cols, 3))
    out = np.stack([cv2.warpPerspective(img, np.asarray(homography, np.float64), tuple(size),
                                        flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT) for img in flat])
    return out.reshape(lead + out.shape[1:])
