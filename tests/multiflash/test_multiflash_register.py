"""Registration of hand-held multi-flash photos (server.multiflash._register) on synthetic captures of a swatch on a table."""

import cv2
import numpy as np
import pytest

from server.capture import NoOverlap, Photo, read_capture
from server.synth import MATERIALS, geometry_document, on_table, synth_handheld
from server.material.geometry import texel_to_plane
from server.multiflash._register import observe, place, registration_report

SAMPLE = 96
SCALE = 4


@pytest.fixture(scope="module")
def handheld():
    scene = on_table(MATERIALS["paint"]((SAMPLE, SAMPLE), rng=0, feature_px=8.0), scale=SCALE, rng=0)
    return synth_handheld(scene, n_photos=3, rng=1, sample_size_m=0.6, photo_size=(512, 384), guide=True,
                          n_heldout=0, rectified=True)


def _capture(cap, *, geometry=None, rectified=False, photos=None):
    images = photos if photos is not None else cap.photo_set(rectified).photos
    flash = [Photo.from_array(p, source_name=f"{i:02d}.jpg") for i, p in enumerate(images)]
    return read_capture(flash, geometry=geometry, focal_35mm=cap.focal_35mm)


def _misregistration_px(cap, placement):
    """RMS distance (photo pixels) between each photo's estimated and true pixels of the map's texels."""
    rows, cols = placement.shape
    to_truth = np.linalg.inv(cap.shots[0].homography) @ placement.mappings[0]
    grid = np.stack(np.meshgrid(np.linspace(0, cols - 1, 16), np.linspace(0, rows - 1, 16)), -1).reshape(-1, 1, 2)
    errors = []
    for shot, mapping in zip(cap.shots, placement.mappings):
        estimated = cv2.perspectiveTransform(grid, mapping)
        true = cv2.perspectiveTransform(grid, shot.homography @ to_truth)
        inside = np.all((true > 0) & (true < [511, 383]), axis=-1)
        errors.append(float(np.sqrt(np.mean(np.sum((estimated - true) ** 2, axis=-1)[inside]))))
    return errors, to_truth


def test_hand_held_photos_are_placed_to_a_fraction_of_a_pixel(handheld):
    placement = place(_capture(handheld), size=512, focal_35mm=handheld.focal_35mm)
    errors, to_truth = _misregistration_px(handheld, placement)
    assert errors[0] == pytest.approx(0.0, abs=1e-9) and max(errors) < 0.5
    # the cameras, seen from the map's centre, against the truth (rotation-free figures)
    rows, cols = placement.shape
    centre = texel_to_plane(handheld.material.shape, handheld.texel_size) @ to_truth @ [(cols - 1) / 2, (rows - 1) / 2, 1]
    true = np.array([shot.C for shot in handheld.shots]) - np.r_[centre[:2] / centre[2], 0.0]
    ours = placement.eyes
    angle = lambda v: np.degrees(np.arccos(v[:, 2] / np.linalg.norm(v, axis=1)))
    assert np.abs(angle(ours) - angle(true)).max() < 0.5
    ratio = lambda v: np.linalg.norm(v, axis=1) / np.linalg.norm(v[0])
    assert np.abs(ratio(ours) / ratio(true) - 1).max() < 0.01
    assert placement.units == "reference distance" and np.linalg.norm(ours[0]) == pytest.approx(1.0)


def test_observations_and_report(handheld):
    capture = _capture(handheld)
    placement = place(capture, size=256, focal_35mm=handheld.focal_35mm)
    observations = observe(capture, placement)
    assert observations.count == 3 and observations.shape == placement.shape and max(placement.shape) <= 256
    assert observations.images.dtype == np.float32 and observations.seen.max() == 1.0
    assert observations.radii.shape == observations.seen.shape and not observations.lights_known
    report = registration_report(observations, placement)
    assert [p["name"] for p in report["photos"]] == ["00.jpg", "01.jpg", "02.jpg"]
    assert report["photos"][0]["distance_ratio"] == 1.0 and report["photos"][1]["inliers"] >= 24
    assert len(report["texel_to_photo"]) == 3 and report["warnings"] == []


def test_rectified_geometry_is_taken_as_given(handheld):
    document = geometry_document(handheld, rectified=True)
    capture = _capture(handheld, geometry=document, rectified=True)
    placement = place(capture, size=4096)
    assert placement.rectified and placement.units == "m" and placement.lights_known
    assert placement.shape == handheld.material.shape
    assert placement.texel_size == pytest.approx(handheld.texel_size)
    assert np.allclose(placement.eyes, [shot.C for shot in handheld.shots])
    assert np.allclose(placement.lights, [shot.light.position for shot in handheld.shots])
    for mapping in placement.mappings:                       # still refined, by a small correction at most
        assert np.abs(mapping - np.eye(3)).max() < 0.05


def test_perspective_photos_with_geometry_come_out_in_metres(handheld):
    capture = _capture(handheld, geometry=geometry_document(handheld))
    placement = place(capture, size=256, focal_35mm=handheld.focal_35mm)
    assert placement.units == "m" and placement.lights_known
    true = np.array([shot.C for shot in handheld.shots])
    assert placement.eyes[:, 2] == pytest.approx(true[:, 2], rel=0.01)
    offsets = placement.lights - placement.eyes                # the flash beside the lens: a few mm
    assert np.linalg.norm(offsets, axis=1) == pytest.approx(np.linalg.norm(handheld.flash_offset_m), abs=2e-3)


def test_a_photo_of_something_else_is_refused_by_name(handheld):
    other = np.random.default_rng(3).uniform(0.1, 0.3, (384, 512, 3)).astype(np.float32)
    photos = list(handheld.perspective.photos[:2]) + [cv2.GaussianBlur(other, (0, 0), 2.0)]
    with pytest.raises(NoOverlap, match="[Ff]lash photo 3 of 3"):
        place(_capture(handheld, photos=photos), size=256, focal_35mm=handheld.focal_35mm)


def test_two_photos_from_the_same_place_are_warned_about(handheld):
    photos = [handheld.perspective.photos[0], handheld.perspective.photos[1], handheld.perspective.photos[1]]
    capture = _capture(handheld, photos=photos)
    placement = place(capture, size=256, focal_35mm=handheld.focal_35mm)
    report = registration_report(observe(capture, placement), placement)
    assert [w["code"] for w in report["warnings"]] == ["same_place"] and report["warnings"][0]["photos"] == [1, 2]
    assert "photos 2 and 3" in report["warnings"][0]["message"]
