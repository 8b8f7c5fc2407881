"""match_plane and plane_overlap: one photo of a flat sample placed on another taken from elsewhere."""

import cv2
import numpy as np
import pytest

from server.capture import NoOverlap, Photo, feature_mask, match_plane, plane_overlap

from conftest import texture


def _oblique(shape):
    """A homography like a view about 25 degrees off the first: shear, scale and perspective."""
    return np.array([[0.92, 0.12, 24.0], [-0.08, 0.9, 18.0], [2.5e-4, 1.2e-4, 1.0]])


def _max_error(h_estimated, h_true, shape):
    rows, cols = shape
    points = np.float64([[c, r] for r in np.linspace(rows * 0.2, rows * 0.8, 5)
                         for c in np.linspace(cols * 0.2, cols * 0.8, 5)]).reshape(-1, 1, 2)
    return float(np.abs(cv2.perspectiveTransform(points, h_estimated)
                        - cv2.perspectiveTransform(points, h_true)).max())


def test_match_plane_recovers_an_oblique_view():
    rng = np.random.default_rng(3)
    reference = texture((300, 400), rng)
    to_photo = _oblique(reference.shape[:2])
    photo = cv2.warpPerspective(reference, to_photo, (400, 300), flags=cv2.INTER_LINEAR)
    found = match_plane(reference, photo)
    assert found.inliers >= 100
    assert found.rms_px < 0.5
    assert 0.5 < found.overlap <= 1.0
    assert _max_error(found.homography, np.linalg.inv(to_photo), (300, 400)) < 0.5
    assert found.photo_points.shape == found.reference_points.shape == (found.inliers, 2)


def test_match_plane_ignores_a_moving_highlight():
    rng = np.random.default_rng(4)
    reference = texture((300, 400), rng)
    to_photo = _oblique(reference.shape[:2])
    photo = cv2.warpPerspective(reference, to_photo, (400, 300))
    rows, cols = np.mgrid[0:300, 0:400]
    for image, (r0, c0) in ((reference, (120, 150)), (photo, (170, 260))):
        image += 3.0 * np.exp(-((rows - r0) ** 2 + (cols - c0) ** 2) / 400.0)[..., None]
        np.clip(image, 0, 1, out=image)
    assert not feature_mask(photo)[170, 260] and feature_mask(photo)[20, 20]
    found = match_plane(reference, photo)
    assert _max_error(found.homography, np.linalg.inv(to_photo), (300, 400)) < 1.0


def test_match_plane_refuses_unrelated_photos_by_name():
    rng = np.random.default_rng(5)
    with pytest.raises(NoOverlap, match="Flash photo 3 of 4 could not be placed"):
        match_plane(texture((200, 260), rng), texture((200, 260), rng), name="flash photo 3 of 4")


def test_plane_overlap_reports_share_and_failure():
    rng = np.random.default_rng(6)
    reference = texture((300, 400), rng)
    photo = cv2.warpPerspective(reference, _oblique(reference.shape[:2]), (400, 300))
    good = plane_overlap(Photo.from_array(reference), Photo.from_array(photo))
    assert good["ok"] and good["inliers"] > 0 and 0.3 <= good["overlap"] <= 1.0
    bad = plane_overlap(Photo.from_array(reference), Photo.from_array(texture((300, 400), rng)))
    assert bad == {"overlap": 0.0, "inliers": 0, "ok": False, "message": bad["message"]}
    assert "could not be placed" in bad["message"]
