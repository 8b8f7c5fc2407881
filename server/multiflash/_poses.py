"""Camera poses over one plane from the homographies between photos of it.

Every photo i sees the sample plane through a homography ``G_i`` from plane
coordinates ``(X, Y, 1)`` to its pixels,

.. math:: G_i \\sim K_i \\,[\\, r_1 \\;\\; r_2 \\;\\; t \\,], \\qquad t = -R_i C_i,

with ``r_1, r_2`` the first two columns of the world-to-camera rotation
``R_i`` (OpenCV axes, :mod:`server.multiflash._observations`) and ``C_i``
the camera centre. Feature matching gives ``H_i`` (photo i to the reference
photo 0), so ``G_i = H_i^{-1} G_0``.

**The plane's tilt** seen from the reference is the unknown that ties them
(Zhang's calibration from planar homographies, run the other way: the
focal lengths are known, the plane is not). The world frame puts the
reference camera at distance 1 from the origin, on its optical axis, with
``R_0 = R_x(a) R_y(b) diag(1, -1, -1)``, so ``G_0 = K_0 [R_0 e_1, R_0 e_2, e_3]``.
For the right tilt (a, b), ``M_i = K_i^{-1} G_i`` has two first columns that
are orthogonal and of equal length for every photo; :func:`plane_tilt` finds
the tilt that makes them so over all photos, by a grid search and a least-
squares polish (:func:`_orthogonality`). One homography decomposes two ways
(the two-fold ambiguity of a plane pose); several photos agree on one of
them. With two photos both fit; the one with the reference nearer head-on is
kept (the reference is the shot from above the sample).

**Jointly refined** (:func:`refine_poses`): the tilt and every other
camera's pose (rotation vector and centre, 6 numbers) minimise the
reprojection error of the matched points over the one shared plane
(``scipy.optimize.least_squares``, soft-L1 loss of 1.5 px): a homography
has 8 degrees of freedom, a pose over a shared plane 6, so the fit also
pulls each homography onto a physical camera.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.optimize
from scipy.spatial.transform import Rotation

__all__ = ["Pose", "intrinsics", "plane_tilt", "reference_rotation", "pose_from_plane_homography",
           "plane_homography", "refine_poses"]

_FLIP = np.diag([1.0, -1.0, -1.0])
"""World-to-camera rotation of a camera looking straight down with the image x along world x."""
TILT_RANGE_DEG = 60.0
"""Largest tilt of the plane from the reference camera searched."""
_GRID_STEP_DEG = 5.0


@dataclasses.dataclass(frozen=True)
class Pose:
    """One camera over the plane z = 0.

    Attributes
    ----------
    rotation : (3, 3) ndarray
        World-to-camera rotation R (OpenCV axes).
    centre : (3,) ndarray
        Camera centre C in world units.
    intrinsics : (3, 3) ndarray
        K: focal length in pixels and the principal point at the image centre.
    """

    rotation: np.ndarray
    centre: np.ndarray
    intrinsics: np.ndarray

    def plane_homography(self):
        """G (3, 3): plane coordinates (X, Y, 1) to pixels, ``K [r1 r2 -R C]``."""
        return plane_homography(self.rotation, self.centre, self.intrinsics)

    def project(self, points):
        """Pixels (M, 2) of plane points (M, 2)."""
        uvw = np.column_stack([points, np.ones(len(points))]) @ self.plane_homography().T
        return uvw[:, :2] / uvw[:, 2:]


def intrinsics(width, height, focal_px):
    """K of a pinhole camera of ``width`` x ``height`` pixels, principal point at the centre."""
    return np.array([[focal_px, 0.0, (width - 1) / 2.0], [0.0, focal_px, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def plane_homography(rotation, centre, intrinsics_matrix):
    """G (3, 3) = ``K [r1 r2 t]`` with ``t = -R C``: plane coordinates (X, Y, 1) to pixels."""
    rotation = np.asarray(rotation, np.float64)
    t = -rotation @ np.asarray(centre, np.float64)
    return np.asarray(intrinsics_matrix, np.float64) @ np.column_stack([rotation[:, 0], rotation[:, 1], t])


def reference_rotation(a, b):
    """R_0 = R_x(a) R_y(b) diag(1, -1, -1), angles in radians."""
    return Rotation.from_euler("xy", [a, b]).as_matrix() @ _FLIP


def _reference_plane(tilt, k0):
    a, b = tilt
    rotation = reference_rotation(a, b)
    return rotation, k0 @ np.column_stack([rotation[:, 0], rotation[:, 1], [0.0, 0.0, 1.0]])


def _orthogonality(tilt, homographies, ks, k0):
    """Residuals (2 per photo): cosine between, and relative length difference of, the columns of ``M_i``."""
    _, g0 = _reference_plane(tilt, k0)
    out = []
    for h, k in zip(homographies, ks):
        m = np.linalg.solve(k, np.linalg.solve(h, g0))
        c1, c2 = m[:, 0], m[:, 1]
        n1, n2 = np.linalg.norm(c1), np.linalg.norm(c2)
        out += [c1 @ c2 / (n1 * n2), (n1 - n2) / (n1 + n2)]
    return np.asarray(out)


def plane_tilt(homographies, ks, k0):
    """The plane's tilt (a, b) (radians) from the reference camera (module docstring).

    Parameters
    ----------
    homographies : sequence of (3, 3) array_like
        H_i, photo i pixels to reference pixels, for the photos other than the reference.
    ks : sequence of (3, 3) array_like
        Their intrinsics K_i.
    k0 : (3, 3) array_like
        The reference's.

    Returns
    -------
    tilt : (2,) ndarray
    cost : float
        Sum of squared residuals of :func:`_orthogonality` at the tilt.
    """
    homographies = [np.asarray(h, np.float64) for h in homographies]
    ks, k0 = [np.asarray(k, np.float64) for k in ks], np.asarray(k0, np.float64)
    steps = np.radians(np.arange(-TILT_RANGE_DEG, TILT_RANGE_DEG + 1e-9, _GRID_STEP_DEG))
    grid = np.array([(a, b) for a in steps for b in steps])
    costs = np.array([np.sum(_orthogonality(t, homographies, ks, k0) ** 2) for t in grid])
    candidates = []
    for start in grid[np.argsort(costs)[:6]]:
        fit = scipy.optimize.least_squares(_orthogonality, start, args=(homographies, ks, k0), method="lm")
        candidates.append((2.0 * fit.cost, float(np.hypot(*fit.x)), fit.x))
    best = min(c[0] for c in candidates)
    # candidates as good as the best (two photos fit both decompositions): the reference nearest head-on
    tied = [c for c in candidates if c[0] <= best + 1e-6 + 0.5 * best]
    cost, _, tilt = min(tied, key=lambda c: c[1])
    return np.asarray(tilt), float(cost)


def pose_from_plane_homography(g, k):
    """The pose (R, C) whose plane homography is ``g`` (up to scale) for intrinsics ``k``.

    ``K^{-1} G = lambda [r1 r2 t]``: lambda from the columns' mean length, its
    sign putting the plane in front of the camera, ``r3 = r1 x r2``, the
    nearest rotation by SVD.
    """
    m = np.linalg.solve(np.asarray(k, np.float64), np.asarray(g, np.float64))
    scale = 2.0 / (np.linalg.norm(m[:, 0]) + np.linalg.norm(m[:, 1]))
    if m[2, 2] * scale < 0:
        scale = -scale
    r1, r2, t = m[:, 0] * scale, m[:, 1] * scale, m[:, 2] * scale
    u, _, vt = np.linalg.svd(np.column_stack([r1, r2, np.cross(r1, r2)]))
    rotation = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return rotation, -rotation.T @ t


def refine_poses(tilt, poses, matches, k0):
    """Joint least-squares refinement of the tilt and the other cameras' poses (module docstring).

    Parameters
    ----------
    tilt : (2,) array_like
        Start of the reference's tilt (radians).
    poses : sequence of Pose
        Start of the other cameras' poses.
    matches : sequence of (photo_points, reference_points)
        Each (M_i, 2) full-resolution pixels, one pair per pose.
    k0 : (3, 3) array_like
        The reference's intrinsics.

    Returns
    -------
    tilt : (2,) ndarray
    poses : list of Pose
    rms_px : list of float
        Root-mean-square reprojection error of each photo's points.
    """
    k0 = np.asarray(k0, np.float64)
    plane_points = []

    def unpack(x):
        return x[:2], [(Rotation.from_rotvec(x[2 + 6 * i:5 + 6 * i]).as_matrix(), x[5 + 6 * i:8 + 6 * i])
                       for i in range(len(poses))]

    def residuals(x):
        tilt_, cams = unpack(x)
        _, g0 = _reference_plane(tilt_, k0)
        inverse = np.linalg.inv(g0)
        out = []
        for (photo_pts, ref_pts), (rotation, centre), pose in zip(matches, cams, poses):
            xyw = np.column_stack([ref_pts, np.ones(len(ref_pts))]) @ inverse.T
            plane = xyw[:, :2] / xyw[:, 2:]
            uvw = np.column_stack([plane, np.ones(len(plane))]) @ plane_homography(rotation, centre,
                                                                                   pose.intrinsics).T
            out.append((uvw[:, :2] / uvw[:, 2:] - photo_pts).ravel())
        return np.concatenate(out)

    x0 = np.concatenate([np.asarray(tilt, np.float64)] +
                        [np.concatenate([Rotation.from_matrix(p.rotation).as_rotvec(), p.centre]) for p in poses])
    fit = scipy.optimize.least_squares(residuals, x0, loss="soft_l1", f_scale=1.5, x_scale="jac", max_nfev=200)
    tilt_, cams = unpack(fit.x)
    refined = [Pose(rotation, np.asarray(centre), pose.intrinsics) for (rotation, centre), pose in zip(cams, poses)]
    errors = residuals(fit.x)
    rms, start = [], 0
    for photo_pts, _ in matches:
        n = 2 * len(photo_pts)
        rms.append(float(np.sqrt(np.mean(errors[start:start + n] ** 2) * 2.0)))
        start += n
    return np.asarray(tilt_), refined, rms
