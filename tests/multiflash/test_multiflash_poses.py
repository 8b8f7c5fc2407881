"""Plane poses from homographies (server.multiflash._poses) and the texel grid's resampling (_rectify)."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from server.multiflash import _poses, _rectify
from server.material.geometry import texel_points
from server.multiflash._observations import Observations


def _look_at(centre, target=(0.0, 0.0, 0.0), roll=0.0):
    forward = np.asarray(target, float) - centre
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    rotation = np.stack([right, np.cross(forward, right), forward])
    return Rotation.from_rotvec([0.0, 0.0, roll]).as_matrix() @ rotation


def _camera(tilt_deg, azimuth_deg, distance, roll=0.0):
    t, a = np.radians(tilt_deg), np.radians(azimuth_deg)
    centre = distance * np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)])
    return centre, _look_at(centre, roll=roll)


K = _poses.intrinsics(1024, 768, 26.0 / 36.0 * 1024)
CAMERAS = [_camera(10, 30, 0.3, 0.1), _camera(30, 0, 0.25, -0.2), _camera(35, 100, 0.35, 0.3),
           _camera(25, 200, 0.3, 0.0), _camera(32, 280, 0.22, 0.1)]


def _homographies(cameras):
    g = [_poses.plane_homography(rotation, centre, K) for centre, rotation in cameras]
    return g, [g[0] @ np.linalg.inv(gi) for gi in g[1:]]


@pytest.mark.parametrize("count", [2, 3, 5])
def test_plane_tilt_finds_the_plane_seen_from_the_reference(count):
    g, h = _homographies(CAMERAS[:count])
    tilt, cost = _poses.plane_tilt(h, [K] * (count - 1), K)
    normal = _poses.reference_rotation(*tilt) @ [0.0, 0.0, 1.0]
    true_normal = CAMERAS[0][1] @ [0.0, 0.0, 1.0]
    assert np.degrees(np.arccos(np.clip(normal @ true_normal, -1, 1))) < 0.01
    assert cost < 1e-12


def test_poses_from_the_plane_homographies_match_the_cameras():
    g, h = _homographies(CAMERAS)
    tilt, _ = _poses.plane_tilt(h, [K] * 4, K)
    rotation0 = _poses.reference_rotation(*tilt)
    g0 = _poses.plane_homography(rotation0, -rotation0.T @ [0.0, 0.0, 1.0], K)
    d0 = np.linalg.norm(CAMERAS[0][0])
    for hi, (centre, rotation) in zip(h, CAMERAS[1:]):
        r, c = _poses.pose_from_plane_homography(np.linalg.solve(hi, g0), K)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0
        # the recovered frame: up to a rotation about the normal and one scale; heights and distances compare
        assert c[2] == pytest.approx(centre[2] / d0, rel=1e-6)
        assert np.linalg.norm(c) == pytest.approx(np.linalg.norm(centre) / d0, rel=1e-6)


def test_refine_poses_keeps_exact_poses_and_reports_small_rms():
    g, h = _homographies(CAMERAS)
    tilt, _ = _poses.plane_tilt(h, [K] * 4, K)
    rotation0 = _poses.reference_rotation(*tilt)
    g0 = _poses.plane_homography(rotation0, -rotation0.T @ [0.0, 0.0, 1.0], K)
    rng = np.random.default_rng(0)
    starts, matches = [], []
    for hi in h:
        r, c = _poses.pose_from_plane_homography(np.linalg.solve(hi, g0), K)
        starts.append(_poses.Pose(Rotation.from_rotvec(rng.normal(0, 0.01, 3)).as_matrix() @ r, c + 0.01, K))
        photo = rng.uniform([100, 100], [900, 650], (200, 2))
        ref = cv2.perspectiveTransform(photo.reshape(-1, 1, 2), hi).reshape(-1, 2)
        matches.append((photo + rng.normal(0, 0.3, photo.shape), ref))
    refined_tilt, poses, rms = _poses.refine_poses(tilt + 0.01, starts, matches, K)
    assert np.degrees(np.abs(refined_tilt - tilt)).max() < 0.1
    assert all(0.2 < e < 0.6 for e in rms)                  # the 0.3 px noise per axis, about 0.42 px
    for pose, (centre, _) in zip(poses, CAMERAS[1:]):
        assert pose.centre[2] == pytest.approx(centre[2] / np.linalg.norm(CAMERAS[0][0]), rel=0.01)


def test_warp_to_grid_and_seen_weight():
    photo = np.random.default_rng(1).uniform(0, 1, (60, 80, 3)).astype(np.float32)
    identity = np.eye(3)
    assert np.allclose(_rectify.warp_to_grid(photo, identity, (60, 80)), photo, atol=1e-6)
    shifted = np.array([[1.0, 0, 40.0], [0, 1.0, 0.0], [0, 0, 1.0]])  # texel col c sees photo col c + 40
    seen = _rectify.seen_weight(photo.shape, shifted, (60, 80))
    assert seen[:, :30].min() == 1.0 and seen[:, 45:].max() == 0.0
    assert 0.0 < seen[30, 39] < 1.0                            # feathered toward the photo's edge
    half = np.diag([2.0, 2.0, 1.0]) @ np.array([[1.0, 0, 0.25], [0, 1.0, 0.25], [0, 0, 1.0]])
    small = _rectify.warp_to_grid(photo, half, (30, 40))
    assert np.allclose(small, cv2.resize(photo, (40, 30), interpolation=cv2.INTER_AREA), atol=1e-5)


def test_photo_radius_is_zero_at_the_centre_and_one_at_the_corners():
    radius = _rectify.photo_radius((61, 81), np.eye(3), (61, 81))
    assert radius[30, 40] == pytest.approx(0.0, abs=1e-6)
    assert radius[0, 0] == pytest.approx(1.0, abs=1e-6)


def test_observations_resized_keeps_the_square():
    n, rows, cols = 3, 40, 60
    obs = Observations(np.ones((n, rows, cols, 3), np.float32), np.ones((n, rows, cols), np.float32),
                       np.zeros((n, rows, cols), bool), 0.01, np.zeros((n, 3)), np.zeros((n, 3)),
                       np.tile(np.eye(3), (n, 1, 1)))
    small = obs.resized((20, 30))
    assert small.shape == (20, 30) and small.texel_size == pytest.approx(0.02)
    assert np.allclose(small.points()[0, 0], [-0.29, 0.19, 0.0]) and np.allclose(obs.points()[0, 0], [-0.295, 0.195, 0])
    assert np.allclose(texel_points((2, 2), 1.0)[..., :2], [[[-0.5, 0.5], [0.5, 0.5]], [[-0.5, -0.5], [0.5, -0.5]]])
    with pytest.raises(ValueError, match="eyes"):
        Observations(obs.images, obs.seen, obs.clipped, 0.01, np.zeros((2, 3)), np.zeros((n, 3)), obs.rotations)
