"""Synthetic hand-held multi-flash captures: poses, homographies, exposures, the capture.json and the folder."""

import dataclasses
import doctest
import importlib
import json

import cv2
import numpy as np
import pytest

from server.capture import focal_px, load_photo, read_geometry
from server.material import SVBRDF, PointLight, render
from server.synth import (MATERIALS, Degradations, HandheldCapture, geometry_document, handheld_heldout,
                          synth_handheld, write_handheld)
from server.material.geometry import texel_points
from server.synth._perspective import MapPyramid, render_perspective
from server.synth.handheld import (DISTANCE_RANGE_M, OTHER_ANGLE_DEG, REFERENCE_ANGLE_DEG, look_at,
                                   plane_homography)

SIZE = 64
PHOTO = (128, 96)
OFFSET = (0.008, 0.004, 0.0)


@pytest.fixture(scope="module")
def paint():
    return MATERIALS["paint"]((SIZE, SIZE), rng=0)


@pytest.fixture(scope="module")
def capture(paint):
    return synth_handheld(paint, n_photos=5, rng=3, photo_size=PHOTO, n_heldout=2, rectified=True,
                          flash_offset_m=OFFSET)


def _dot_material(col, row, sigma=3.0):
    """Black, matte maps with one bright Gaussian spot of albedo at texel (col, row)."""
    r, c = np.mgrid[0:SIZE, 0:SIZE]
    spot = np.exp(-((c - col) ** 2 + (r - row) ** 2) / (2 * sigma**2))
    diffuse = np.repeat(spot[..., None], 3, axis=-1).astype(np.float32)
    return SVBRDF.constant((SIZE, SIZE), specular=0.0, roughness=0.6).replace(diffuse=diffuse)


def _centroid(image, x, y, half=7):
    """Intensity centroid (x, y) of ``image`` in the window of +-half px around (x, y)."""
    x0, y0 = int(round(x)) - half, int(round(y)) - half
    patch = image[y0:y0 + 2 * half + 1, x0:x0 + 2 * half + 1].mean(axis=-1).astype(np.float64)
    patch = np.maximum(patch - np.percentile(patch, 10), 0.0)
    rows, cols = np.mgrid[0:patch.shape[0], 0:patch.shape[1]]
    return x0 + np.sum(cols * patch) / patch.sum(), y0 + np.sum(rows * patch) / patch.sum()


def test_fields_and_shapes(capture):
    assert isinstance(capture, HandheldCapture) and len(capture.shots) == 5
    files = capture.perspective.files
    assert list(files) == ["00.jpg", "01.jpg", "02.jpg", "03.jpg", "04.jpg", "guide.jpg"]
    for image in capture.perspective.photos + (capture.perspective.guide,):
        assert image.shape == (PHOTO[1], PHOTO[0], 3) and image.dtype == np.float32
        assert 0.0 <= image.min() and image.max() <= 1.0
    for image in capture.rectified.photos + (capture.rectified.guide,):
        assert image.shape == (SIZE, SIZE, 3)
    assert [shot.image.shape for shot in capture.heldout] == [(SIZE, SIZE, 3)] * 2
    assert capture.sample_size_m == pytest.approx(0.15) and capture.texel_size == pytest.approx(0.15 / SIZE)


def test_the_exif_focal_length_is_the_cameras(capture):
    photo = load_photo(capture.perspective.files["01.jpg"])
    assert focal_px(photo).px == pytest.approx(26.0 / 36.0 * PHOTO[0])
    assert capture.shots[1].K[0, 0] == pytest.approx(26.0 / 36.0 * PHOTO[0])


def test_poses_are_within_the_ranges(capture):
    shots = capture.shots
    assert REFERENCE_ANGLE_DEG[0] <= shots[0].viewing_angle_deg <= REFERENCE_ANGLE_DEG[1]
    assert all(OTHER_ANGLE_DEG[0] <= s.viewing_angle_deg <= OTHER_ANGLE_DEG[1] for s in shots[1:])
    assert all(DISTANCE_RANGE_M[0] <= s.distance_m <= DISTANCE_RANGE_M[1] for s in shots)
    assert np.linalg.norm(shots[0].aim) <= 0.02 * capture.sample_size_m + 1e-12
    assert all(np.linalg.norm(s.aim) <= 0.1 * capture.sample_size_m + 1e-12 and s.aim[2] == 0 for s in shots)
    for s in shots:
        np.testing.assert_allclose(s.R @ s.R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(s.R) == pytest.approx(1.0)
        axis = (s.aim - s.C) / np.linalg.norm(s.aim - s.C)
        np.testing.assert_allclose(s.R[2], axis, atol=1e-12)       # looks at its aim point
    azimuths = np.sort([np.degrees(np.arctan2(s.C[1] - s.aim[1], s.C[0] - s.aim[0])) % 360 for s in shots[1:]])
    gaps = np.diff(np.r_[azimuths, azimuths[0] + 360])
    assert gaps.min() > 40                                            # spread: 90 deg apart, jittered


def test_straight_down_camera_has_the_documented_rotation():
    np.testing.assert_allclose(look_at(np.array([0.0, 0.0, 0.3]), np.zeros(3), 0.0), np.diag([1.0, -1.0, -1.0]),
                               atol=1e-12)


def test_flash_sits_at_the_offset_in_camera_axes(capture):
    for shot in capture.shots:
        np.testing.assert_allclose(shot.light.position, shot.C + shot.R.T @ np.array(OFFSET), atol=1e-12)
        assert np.linalg.norm(np.subtract(shot.light.position, shot.C)) == pytest.approx(np.hypot(0.008, 0.004))


def test_homography_is_the_cameras_projection_of_the_texel(capture):
    points = texel_points((SIZE, SIZE), capture.texel_size).astype(np.float64)
    for shot in capture.shots:
        for row, col in ((0, 0), (10, 50), (63, 7)):
            cam = shot.R @ (points[row, col] - shot.C)
            expected = (shot.K @ cam)[:2] / cam[2]
            mapped = shot.homography @ np.array([col, row, 1.0])
            np.testing.assert_allclose(mapped[:2] / mapped[2], expected, atol=1e-6)


def test_a_textured_point_appears_where_the_homography_maps_it():
    col, row = 33.0, 29.0
    clean = Degradations.none(exposure_mean=2e-4)
    cap = synth_handheld(_dot_material(col, row), n_photos=3, rng=5, photo_size=PHOTO, degrade=clean,
                         guide=False, blurred=False, n_heldout=0, rectified=True)
    for shot, photo, rect in zip(cap.shots, cap.perspective.photos, cap.rectified.photos):
        assert photo.max() < 0.99 and rect.max() < 0.99
        mapped = shot.homography @ np.array([col, row, 1.0])
        found = _centroid(photo, *(mapped[:2] / mapped[2]))
        np.testing.assert_allclose(found, mapped[:2] / mapped[2], atol=0.25)
        np.testing.assert_allclose(_centroid(rect, col, row), (col, row), atol=0.15)   # rectified: texel = pixel


def test_where_the_photo_magnifies_it_is_the_texture_space_render_warped(paint):
    """Level 0 of the pyramid: the photo is exactly the truth's texture-space render, warped by the homography."""
    texel = 0.15 / SIZE
    centre, aim = np.array([0.01, -0.02, 0.3]), np.array([0.004, 0.0, 0.0])
    rotation = look_at(centre, aim, 0.4)
    width, height = 64, 48
    f = 200.0 / 36.0 * width                                     # a long lens: pixels half a texel
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    homography = plane_homography(K, rotation, centre, (SIZE, SIZE), texel)
    light = PointLight(tuple(centre + [0.01, 0, 0]))
    photo = render_perspective(MapPyramid(paint, texel), homography, (width, height),
                               lambda m, p: render(m, p, centre, light))
    texture = render(paint, texel_points((SIZE, SIZE), texel), centre, light)
    expected = cv2.warpPerspective(texture, homography, (width, height), flags=cv2.INTER_LINEAR)
    np.testing.assert_allclose(photo, expected, rtol=1e-4, atol=1e-6 * expected.max())


def test_exposures_differ_and_one_later_shot_is_blurred(capture):
    exposures = [shot.exposure for shot in capture.shots]
    assert len(set(exposures)) == 5
    assert capture.blurred in range(1, 5)
    sigmas = [shot.blur_sigma_px for shot in capture.shots]
    assert sigmas[capture.blurred] == pytest.approx(PHOTO[0] / 1024) and sigmas.count(0.0) == 4


def test_guide_is_taken_from_the_first_camera(capture):
    guide = capture.guide
    np.testing.assert_array_equal(guide.eye, capture.shots[0].C)
    shift = guide.homography @ np.array([32.0, 32.0, 1.0]) - capture.shots[0].homography @ np.array([32, 32, 1.0])
    assert np.hypot(*shift[:2]) < 5.0                                  # a hand-held no-flash shot: a few px off


def test_heldout_lights_are_none_of_the_flashes(capture):
    flashes = np.array([shot.light.position for shot in capture.shots])
    for eye, light in handheld_heldout(4):
        assert np.min(np.linalg.norm(flashes - np.asarray(light.position), axis=1)) > 0.05
        assert 0.2 < np.linalg.norm(eye) < 0.45
    first = capture.heldout[0]
    np.testing.assert_array_equal(first.image, render(capture.material, texel_points((SIZE, SIZE),
                                                                                       capture.texel_size),
                                                      np.asarray(first.eye, np.float32), first.light))


@pytest.mark.parametrize("rectified", [False, True])
def test_capture_json_round_trips_through_read_geometry(capture, rectified):
    document = geometry_document(capture, rectified)
    geometry = read_geometry(json.dumps(document))
    assert geometry.rectified is rectified and geometry.sample_size_m == pytest.approx(0.15)
    assert [p.file for p in geometry.photos] == [s.file for s in capture.shots]
    for entry, shot in zip(geometry.photos, capture.shots):
        np.testing.assert_allclose(entry.camera_m, shot.C)
        np.testing.assert_allclose(entry.light_m, shot.light.position)
    assert geometry.for_photos(list(capture.photo_set(rectified).files)[:5]) == geometry


def test_the_rectified_variant_must_have_been_made(paint):
    cap = synth_handheld(paint, n_photos=1, rng=0, photo_size=PHOTO, guide=False, n_heldout=0)
    with pytest.raises(ValueError, match="no rectified variant"):
        geometry_document(cap, rectified=True)


def test_the_same_seed_gives_the_same_capture(paint):
    make = lambda seed: synth_handheld(paint, n_photos=2, rng=seed, photo_size=PHOTO, n_heldout=0, guide=False)
    first, again, other = make(7), make(7), make(8)
    assert first.perspective.files == again.perspective.files
    np.testing.assert_array_equal(first.shots[1].homography, again.shots[1].homography)
    assert first.perspective.files["00.jpg"] != other.perspective.files["00.jpg"]


@pytest.mark.parametrize("rectified", [False, True])
def test_write_handheld_writes_photos_geometry_and_truth(capture, tmp_path, rectified):
    folder = write_handheld(capture, tmp_path / "cap", rectified=rectified)
    files = capture.photo_set(rectified).files
    for name, data in files.items():
        assert (tmp_path / "cap" / name).read_bytes() == data
    geometry = read_geometry((tmp_path / "cap" / "capture.json").read_text())
    assert geometry.rectified is rectified
    truth = json.loads((tmp_path / "cap" / "truth.json").read_text())
    assert truth["rectified"] is rectified and truth["blurred"] == capture.blurred
    homography = np.eye(3) if rectified else capture.shots[2].homography
    np.testing.assert_allclose(truth["photos"][2]["homography"], homography)
    np.testing.assert_allclose(truth["photos"][2]["R"], capture.shots[2].R)
    assert truth["photos"][0]["size"] == ([SIZE, SIZE] if rectified else list(PHOTO))
    np.testing.assert_array_equal(np.load(tmp_path / "cap" / "gt" / "normal.npy"), capture.material.normal)
    assert folder == str(tmp_path / "cap")


def test_write_handheld_without_geometry(capture, tmp_path):
    write_handheld(capture, tmp_path, geometry=False)
    assert not (tmp_path / "capture.json").exists() and (tmp_path / "truth.json").exists()


@pytest.mark.parametrize("kwargs, match", [
    ({"material": "paint"}, "material must be an SVBRDF"),
    ({"shape": (32, 48)}, "must be square"),
    ({"n_photos": 0}, "n_photos"),
    ({"photo_size": (8, 8)}, "photo_size"),
    ({"focal_35mm": 8.0}, "horizon"),
    ({"flash_offset_m": (0.0, 0.0)}, "flash_offset_m"),
    ({"degrade": "yes"}, "degrade"),
])
def test_bad_arguments_are_refused(kwargs, match):
    kwargs = dict(kwargs)
    material = kwargs.pop("material", None) or MATERIALS["paint"](kwargs.pop("shape", (16, 16)), rng=0)
    with pytest.raises(ValueError, match=match):
        synth_handheld(material, rng=0, photo_size=kwargs.pop("photo_size", (32, 24)), guide=False, n_heldout=0,
                       **kwargs)


def test_a_photo_set_is_frozen(capture):
    with pytest.raises(dataclasses.FrozenInstanceError):
        capture.perspective.rectified = True


@pytest.mark.parametrize("name", ["server.synth.handheld", "server.synth.handheld_folder"])
def test_doctests(name):
    assert doctest.testmod(importlib.import_module(name)).failed == 0
