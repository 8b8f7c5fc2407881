"""Synthetic captures: flash/no-flash geometry, degradations, folder round trip."""

import doctest
import importlib
import io
import json

import cv2
import numpy as np
import pytest
from PIL import ExifTags, Image

from server.capture import focal_px, load_photo, srgb_to_linear
from server.material import Camera, PointLight, render
from server.synth import (MATERIALS, Degradations, DomeLight, SynthCapture, heldout_geometry, read_capture,
                          synth_capture, write_capture)
from server.synth.degradations import develop, random_homography, vignette

ROWS, COLS = 96, 128
CAMERA = Camera.from_focal_35mm(COLS, ROWS, 28.0)
CLEAN = Degradations.none()


@pytest.fixture(scope="module")
def tiles():
    return MATERIALS["ceramic_tiles"]((ROWS, COLS), rng=0, feature_px=24.0)


@pytest.fixture(scope="module")
def capture(tiles):
    return synth_capture(tiles, camera=CAMERA, rng=1, n_heldout=2, dome=DomeLight(n_lights=24))


def _blur(img):
    return cv2.GaussianBlur(img.mean(-1), (0, 0), 3.0)


def test_capture_fields(capture, tiles):
    assert isinstance(capture, SynthCapture)
    for img in (capture.flash, capture.noflash, capture.flash_clean, capture.noflash_clean):
        assert img.shape == (ROWS, COLS, 3) and img.dtype == np.float32 and np.all(np.isfinite(img))
    assert capture.flash.min() >= 0 and capture.flash.max() <= 1
    assert set(capture.files) == {"flash.jpg", "noflash.jpg"}
    assert capture.material is tiles and capture.homography.shape == (3, 3)
    assert len(capture.heldout) == 2


def test_flash_render_is_the_renderer_output(capture, tiles):
    expected = render(tiles, CAMERA.surface_points(), CAMERA.position, PointLight(tuple(CAMERA.position)))
    np.testing.assert_array_equal(capture.flash_clean, expected)


def test_flash_highlight_is_at_the_centre(capture):
    for img in (capture.flash_clean, capture.flash):
        row, col = np.unravel_index(np.argmax(_blur(img)), (ROWS, COLS))
        assert abs(row - (ROWS - 1) / 2) < 8 and abs(col - (COLS - 1) / 2) < 8


def test_noflash_has_no_hot_spot():
    """A glossy plastic shows the flash as a hot spot; the dome-lit guide stays even."""
    glossy = MATERIALS["bumpy_plastic"]((ROWS, COLS), rng=0, color_variation=0.0, roughness=0.15,
                                        roughness_variation=0.0)
    cap = synth_capture(glossy, camera=CAMERA, rng=0, degrade=False, n_heldout=0)
    ratio = lambda img: _blur(img).max() / np.median(_blur(img))
    assert ratio(cap.flash_clean) > 3.0
    assert ratio(cap.noflash_clean) < 1.2


def test_noflash_still_shows_texture_and_normal_shading():
    flat = MATERIALS["bumpy_plastic"]((ROWS, COLS), rng=0, color_variation=0.0, roughness_variation=0.0)
    cap = synth_capture(flat, camera=CAMERA, rng=0, degrade=False, n_heldout=0, dome=DomeLight(n_lights=16))
    lum = cap.noflash_clean.mean(-1)
    assert lum.std() / lum.mean() > 0.01    # constant albedo: all contrast comes from the normals


def test_dome_light_matches_uniform_sky_irradiance():
    dome = DomeLight(n_lights=200, contrast=0.0, radius=50.0)
    white = MATERIALS["bumpy_plastic"]((8, 8), rng=0, bump_height=0.0, color=1.0, color_variation=0.0,
                                       specular=0.0)
    cam = Camera.from_fov(8, 8, 10.0)
    img = dome.render(white, cam.surface_points(), cam.position)
    np.testing.assert_allclose(img, 1.0, rtol=0.02)   # rho/pi * pi * L = 1


def test_dome_widening_is_the_sphere_light_rule():
    dome = DomeLight(n_lights=32)
    m = MATERIALS["ceramic_tiles"]((8, 8), rng=0)
    soft = dome.widened(m)
    np.testing.assert_allclose(soft.roughness**4, m.roughness.astype(np.float64)**4 + dome.patch_radius**2,
                               rtol=1e-5)
    assert len(dome.lights()) == 32 and all(light.position[2] > 0 for light in dome.lights())


def test_exposure_brings_the_flash_photo_to_mid_grey(tiles):
    cap = synth_capture(tiles, camera=CAMERA, rng=0, degrade=False, n_heldout=0, dome=DomeLight(n_lights=8))
    np.testing.assert_allclose(cap.flash_exposure * cap.flash_clean.mean(), 0.18, rtol=1e-5)
    assert abs(cap.flash.mean() - 0.18) < 0.03    # clipped highlight and 16-bit quantisation only
    np.testing.assert_allclose(cap.flash, np.clip(cap.flash_clean * cap.flash_exposure, 0, 1), atol=2e-5)


def test_clipping_caps_at_one():
    img = np.full((8, 8, 3), 3.0, np.float32)
    out = develop(img, Degradations(photons=None, read_noise=0.0, vignetting=0.0), np.random.default_rng(0))
    assert out.max() == 1.0 and out.min() == 1.0


def test_vignetting_darkens_the_corners():
    v = vignette((ROWS, COLS), 0.3)
    assert v.max() <= 1 and v[0, 0] == pytest.approx(0.7) and v[ROWS // 2, COLS // 2] > 0.99


def test_noise_is_poisson_gaussian():
    img = np.full((200, 200, 3), 0.25, np.float32)
    deg = Degradations(photons=1000.0, read_noise=0.01, vignetting=0.0)
    out = develop(img, deg, np.random.default_rng(0))
    np.testing.assert_allclose(out.mean(), 0.25, atol=2e-3)
    np.testing.assert_allclose(out.var(), 0.25 / 1000.0 + 0.01**2, rtol=0.05)


def test_srgb_jpeg_photos_are_decoded_to_linear(capture):
    with Image.open(io.BytesIO(capture.files["flash.jpg"])) as im:
        assert im.format == "JPEG"
        code = np.asarray(im.convert("RGB"))
    np.testing.assert_array_equal(capture.flash, srgb_to_linear(code))


def test_jpeg_carries_the_35mm_focal_length(capture):
    with Image.open(io.BytesIO(capture.files["flash.jpg"])) as im:
        assert im.getexif().get_ifd(ExifTags.IFD.Exif)[ExifTags.Base.FocalLengthIn35mmFilm] == 28


def test_misalignment_is_recorded_and_matches_the_warp(tiles):
    deg = Degradations(vignetting=0.0, photons=None, read_noise=0.0, srgb=False, bits=16, jpeg_quality=None,
                       misalign_px=3.0, misalign_deg=1.0)
    cap = synth_capture(tiles, camera=CAMERA, rng=3, degrade=deg, n_heldout=0, dome=DomeLight(n_lights=8))
    h = cap.homography
    assert not np.allclose(h, np.eye(3))
    centre = np.array([(COLS - 1) / 2, (ROWS - 1) / 2, 1.0])
    moved = h @ centre
    assert np.hypot(*(moved[:2] / moved[2] - centre[:2])) <= 3.0 + 1e-9
    aligned = cv2.warpPerspective(cap.noflash, h, (COLS, ROWS), flags=cv2.WARP_INVERSE_MAP | cv2.INTER_LINEAR)
    ref = np.clip(cap.noflash_clean * cap.noflash_exposure, 0, 1)
    inner = (slice(8, -8), slice(8, -8))
    err_aligned = np.abs(aligned - ref)[inner].mean()
    err_raw = np.abs(cap.noflash - ref)[inner].mean()
    assert err_aligned < 0.25 * err_raw
    assert cap.flash.shape == cap.noflash.shape


def test_random_homography_bounds():
    rng = np.random.default_rng(0)
    for _ in range(20):
        h = random_homography((768, 1024), rng, max_shift_px=2.0, max_rotation_deg=1.5)
        ends = h @ np.array([[511.5, 383.5, 1.0], [512.5, 383.5, 1.0]]).T
        step = ends[:2, 1] / ends[2, 1] - ends[:2, 0] / ends[2, 0]
        assert abs(np.degrees(np.arctan2(step[1], step[0]))) <= 1.5 + 0.05 and h[2, 2] == 1.0
        corners = np.array([[0, 0, 1], [1023, 0, 1], [0, 767, 1], [1023, 767, 1.0]]).T
        moved = h @ corners
        assert np.abs(moved[:2] / moved[2] - corners[:2]).max() < 2.0 + 1.5 * np.pi / 180 * 640 + 1.0 + 0.1
    np.testing.assert_array_equal(random_homography((8, 8), rng, max_shift_px=0, max_rotation_deg=0), np.eye(3))


def test_no_degradation_keeps_the_shots_aligned(tiles):
    cap = synth_capture(tiles, camera=CAMERA, rng=0, degrade=False, n_heldout=0, dome=DomeLight(n_lights=8))
    np.testing.assert_array_equal(cap.homography, np.eye(3))
    assert set(cap.files) == {"flash.png", "noflash.png"}
    np.testing.assert_allclose(cap.noflash, np.clip(cap.noflash_clean * cap.noflash_exposure, 0, 1), atol=2e-5)


def test_seeded_capture_is_deterministic(tiles):
    a = synth_capture(tiles, camera=CAMERA, rng=7, n_heldout=0, dome=DomeLight(n_lights=8))
    b = synth_capture(tiles, camera=CAMERA, rng=7, n_heldout=0, dome=DomeLight(n_lights=8))
    assert a.files == b.files
    np.testing.assert_array_equal(a.homography, b.homography)


def test_heldout_geometry_and_renders(capture, tiles):
    shots = heldout_geometry(4, intensity=2.0)
    assert len(shots) == 4
    for eye, light in shots:
        assert eye[2] > 0 and light.position[2] > 0
        assert light.intensity[0] == pytest.approx(2.0 * np.dot(light.position, light.position))
    for shot, (eye, light) in zip(capture.heldout, heldout_geometry(2)):
        assert shot.eye == eye and shot.light == light
        np.testing.assert_array_equal(shot.image, render(tiles, CAMERA.surface_points(), np.asarray(eye, np.float32),
                                                         light))


def test_write_read_round_trip(capture, tmp_path):
    folder = write_capture(capture, tmp_path / "cap")
    names = {p.name for p in (tmp_path / "cap").iterdir()}
    assert {"flash.jpg", "noflash.jpg", "flash_clean.png", "noflash_clean.png", "heldout_00.png",
            "heldout_01.png", "capture.json", "gt"} <= names
    back = read_capture(folder)
    for key, arr in capture.material.maps().items():
        assert back.material.maps()[key].dtype == np.float32
        np.testing.assert_array_equal(back.material.maps()[key], arr)
    assert back.material.metadata["family"] == "ceramic_tiles" and back.material.metadata["seed"] == 0
    assert back.camera == capture.camera and back.flash_light == capture.flash_light
    assert back.dome == capture.dome and back.degradations == capture.degradations
    np.testing.assert_array_equal(back.homography, capture.homography)
    assert back.files == capture.files
    np.testing.assert_array_equal(back.flash, capture.flash)
    np.testing.assert_array_equal(back.noflash, capture.noflash)
    assert back.flash_exposure == capture.flash_exposure and back.noflash_exposure == capture.noflash_exposure
    for a, b in zip(back.heldout, capture.heldout):
        assert a.eye == b.eye and a.light == b.light
        np.testing.assert_allclose(a.image, b.image, atol=b.image.max() / 65535)
    np.testing.assert_allclose(back.flash_clean, capture.flash_clean, atol=capture.flash_clean.max() / 65535)
    manifest = json.loads((tmp_path / "cap" / "capture.json").read_text())
    assert manifest["camera"]["focal_35mm"] == pytest.approx(28.0)
    assert manifest["camera"]["distance"] == 1.0
    assert manifest["material"]["params"]["feature_px"] == 24.0
    assert len(manifest["noflash"]["dome_lights"]) == 24


def test_capture_loader_reads_the_written_photos(capture, tmp_path):
    """server.capture decodes the files to the same linear photo and finds the focal length in EXIF."""
    folder = write_capture(capture, tmp_path / "cap")
    photo = load_photo(f"{folder}/flash.jpg")
    np.testing.assert_array_equal(photo.linear, capture.flash)
    focal = focal_px(photo)
    assert focal.from_exif and focal.px == pytest.approx(CAMERA.focal_px)


def test_read_capture_rejects_a_folder_without_manifest(tmp_path):
    with pytest.raises(ValueError, match="capture.json"):
        read_capture(tmp_path)


@pytest.mark.parametrize("kwargs, match", [
    ({"bits": 12}, "bits"),
    ({"bits": 16}, "jpeg_quality"),
    ({"vignetting": 1.0}, "vignetting"),
    ({"exposure_mean": 0.0}, "exposure_mean"),
    ({"photons": -1.0}, "photons"),
    ({"misalign_px": -1.0}, "misalign"),
])
def test_bad_degradations_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Degradations(**kwargs)


def test_bad_synth_capture_arguments_raise(tiles):
    with pytest.raises(ValueError, match="camera"):
        synth_capture(tiles, camera=Camera.from_focal_35mm(10, 10))
    with pytest.raises(ValueError, match="material"):
        synth_capture(np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match="degrade"):
        synth_capture(tiles, camera=CAMERA, degrade="yes")
    with pytest.raises(ValueError, match="n_heldout"):
        synth_capture(tiles, camera=CAMERA, n_heldout=-1)
    with pytest.raises(ValueError, match="contrast"):
        DomeLight(contrast=1.0)


@pytest.mark.parametrize("name", ["server.synth.capture", "server.synth.capture_folder", "server.synth.degradations"])
def test_module_examples_hold(name):
    assert doctest.testmod(importlib.import_module(name)).failed == 0
