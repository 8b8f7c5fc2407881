"""Preview images: relighting geometry, tone mapping and the assembled strips."""

import numpy as np
import pytest

from server.export import png, previews
from server.material import SVBRDF, Camera

from .conftest import SHAPE


def test_preview_lights_deliver_the_flash_irradiance(camera):
    lights = previews.preview_lights(camera)
    assert list(lights) == ["input", "left", "top_right", "grazing"]
    assert lights["input"].position == tuple(float(v) for v in camera.position)
    for light in lights.values():
        r2 = float(np.sum(np.square(light.position)))
        assert light.intensity[0] / r2 == pytest.approx(1.0 / camera.distance**2)
    elevation = np.degrees(np.arctan2(lights["grazing"].position[2], np.hypot(*lights["grazing"].position[:2])))
    assert 5 < elevation < 15


def test_relight_shapes_and_lighting(camera):
    m = SVBRDF.constant(SHAPE, diffuse=0.5, specular=0.0, roughness=0.5)
    images = previews.relight(m, camera)
    assert list(images) == list(previews.PREVIEW_LIGHTS)
    assert all(img.shape == SHAPE + (3,) and img.dtype == np.float32 for img in images.values())
    # a Lambertian sample: same I / r^2 at the centre, so brightness there follows cos(theta_i)
    centre = lambda img: img[SHAPE[0] // 2 - 1: SHAPE[0] // 2 + 1, SHAPE[1] // 2 - 1: SHAPE[1] // 2 + 1, 0].mean()
    assert centre(images["input"]) > centre(images["left"]) > centre(images["grazing"]) > 0
    assert centre(images["left"]) / centre(images["input"]) == pytest.approx(np.cos(np.pi / 4), rel=0.05)
    # the light moved left brightens the left edge over the right edge
    assert images["left"][:, 0].mean() > images["left"][:, -1].mean()


def test_preview_camera():
    cam = Camera.from_focal_35mm(64, 48)
    same_aspect = previews.preview_camera((24, 32), cam)
    assert (same_aspect.width, same_aspect.height) == (32, 24)
    assert same_aspect.focal_px == pytest.approx(cam.focal_px / 2)
    tile = previews.preview_camera((16, 16), cam)
    assert tile == Camera.from_focal_35mm(16, 16)
    assert previews.preview_camera((16, 16)) == tile


def test_tone_map_and_exposure():
    img = np.zeros((10, 10, 3), np.float32)
    img[...] = 0.2
    assert previews.display_exposure(img) == pytest.approx(5.0)
    assert previews.display_exposure(np.zeros((2, 2, 3), np.float32)) == 1.0
    np.testing.assert_allclose(previews.tone_map(img, 10.0), 1.0, rtol=1e-6)
    np.testing.assert_allclose(previews.tone_map(img, 0.0), 0.0)


def test_write_previews(aniso, camera, tmp_path):
    photo = (np.random.default_rng(0).uniform(0, 1, (48, 64, 3)) * 255).astype(np.uint8)
    paths = previews.write_previews(aniso, tmp_path, photo=photo, camera=camera)
    strip = png.read_png(paths["preview_relight"])
    sheet = png.read_png(paths["preview_maps"])
    assert strip.dtype == np.uint8 and strip.shape[0] == SHAPE[0]
    gap = 4
    assert strip.shape[1] == 5 * SHAPE[1] + 4 * gap                    # photo (resized) + 4 lights
    assert sheet.shape == (SHAPE[0], 5 * SHAPE[1] + 4 * gap, 3)         # 5 maps when anisotropic


def test_large_maps_are_downscaled(rng):
    m = SVBRDF.constant((60, 90), diffuse=0.5, specular=0.04, roughness=0.4, anisotropy=0.5,
                        anisotropy_rotation=1.0)
    strip = previews.relight_strip(m, max_side=30)
    assert strip.shape == (20, 4 * 30 + 3 * 4, 3) and strip.dtype == np.uint8


def test_bad_photo_and_size(aniso):
    with pytest.raises(ValueError, match="photo must be float"):
        previews.relight_strip(aniso, photo=np.zeros((4, 4, 3), np.int32))
    with pytest.raises(ValueError, match="max_side"):
        previews.relight(aniso, max_side=0)
