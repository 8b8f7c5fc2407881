"""server.metrics.lowpass_relighting_errors: tiles and aligned maps compared through low-passed renderings."""

import math

import cv2
import numpy as np
import pytest

from server.material import SVBRDF, Camera, PointLight, render
from server.metrics import LOWPASS_FRACTION, lowpass_relighting_errors, relighting_errors, tile_phase, tile_to_shape
from server.synth import heldout_geometry

SHAPE = (48, 64)


@pytest.fixture
def camera():
    return Camera.from_fov(SHAPE[1], SHAPE[0], 60.0)


@pytest.fixture
def tile():
    """A 16 x 16 tileable tile holding two periods of a pattern: diffuse and roughness waves, bumpy normals."""
    rows, cols = np.mgrid[0:16, 0:16]
    wave = 0.5 + 0.5 * np.sin(2 * np.pi * cols / 8) * np.cos(2 * np.pi * rows / 8)
    diffuse = np.stack([0.2 + 0.6 * wave, 0.3 + 0.2 * wave, 0.5 - 0.3 * wave], axis=-1)
    normal = np.stack([0.3 * np.cos(2 * np.pi * cols / 8), 0.3 * np.sin(2 * np.pi * rows / 8),
                       np.ones((16, 16))], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return SVBRDF(diffuse=diffuse, specular=np.full((16, 16, 3), 0.05), roughness=0.3 + 0.3 * wave, normal=normal)


def test_the_generating_tile_has_zero_error(tile, camera):
    truth = tile_to_shape(tile, SHAPE)
    errors = lowpass_relighting_errors(tile, truth, camera.surface_points(), heldout_geometry(4))
    assert errors["lowpass_rel_rmse"] == 0.0 and errors["lowpass_rel_rmse_scaled"] == 0.0
    assert errors["radiance_scale"] == pytest.approx(1.0) and errors["tiled"] is True
    assert errors["sigma_px"] == max(SHAPE) / LOWPASS_FRACTION == 4.0
    assert len(errors["per_light"]) == 4 and all(row["mean_radiance"] > 0 for row in errors["per_light"])


def test_a_tile_out_of_phase_is_close_after_the_low_pass_but_not_pixel_wise(tile, camera):
    shifted = tile.replace(**{name: np.roll(value, (5, 9), axis=(0, 1)) for name, value in tile.maps().items()})
    truth = tile_to_shape(shifted, SHAPE)
    points, geometries = camera.surface_points(), heldout_geometry(4)
    lowpass = lowpass_relighting_errors(tile, truth, points, geometries)
    pixelwise = relighting_errors(tile_to_shape(tile, SHAPE), truth, points, geometries)
    assert lowpass["lowpass_rel_rmse_scaled"] < 1e-6 < 0.4 < pixelwise["relative_rmse_scaled"]   # aligned; 0.67
    assert lowpass["tile_shift"][0] == 5 and lowpass["tile_shift"][1] % 8 == 1      # the maps repeat every 8 columns


def test_tile_phase_finds_the_shift_of_a_crop_of_a_periodic_truth(tile):
    truth = tile_to_shape(tile, SHAPE)
    crop = truth.crop(slice(7, 7 + 16), slice(3, 3 + 16))
    shift = tile_phase(crop, truth)
    realigned = crop.replace(**{k: np.roll(v, shift, axis=(0, 1)) for k, v in crop.maps().items()})
    np.testing.assert_allclose(realigned.diffuse, tile.diffuse, atol=1e-6)
    with pytest.raises(ValueError, match="must fit"):
        tile_phase(truth, crop)


def test_a_wrong_roughness_changes_the_highlight_and_shows(tile, camera):
    truth = tile_to_shape(tile, SHAPE)
    points, geometries = camera.surface_points(), heldout_geometry(4)
    glossy = lowpass_relighting_errors(tile.replace(roughness=np.full((16, 16), 0.1)), truth, points, geometries)
    assert glossy["lowpass_rel_rmse_scaled"] > 0.1


def test_definition_and_least_squares_scale(tile, camera):
    truth = tile_to_shape(tile, SHAPE)
    points, geometries = camera.surface_points(), heldout_geometry(3)
    estimate = truth.replace(diffuse=0.5 * truth.diffuse, roughness=np.clip(truth.roughness + 0.1, 0, 1))
    errors = lowpass_relighting_errors(estimate, truth, points, geometries, sigma_px=3.0)
    assert errors["tiled"] is False and errors["sigma_px"] == 3.0

    def lowpass(material, eye, light):
        image = render(material, points, eye, light).astype(np.float32)
        return cv2.GaussianBlur(image, (0, 0), 3.0, borderType=cv2.BORDER_REFLECT).astype(np.float64)

    e = np.stack([lowpass(estimate, eye, light) for eye, light in geometries])
    t = np.stack([lowpass(truth, eye, light) for eye, light in geometries])
    s = np.sum(e * t) / np.sum(e * e)
    assert errors["radiance_scale"] == pytest.approx(s, rel=1e-6)
    assert errors["lowpass_rel_rmse"] == pytest.approx(math.sqrt(np.sum((e - t) ** 2) / np.sum(t * t)), rel=1e-6)
    assert errors["lowpass_rel_rmse_scaled"] == pytest.approx(math.sqrt(np.sum((s * e - t) ** 2) / np.sum(t * t)),
                                                              rel=1e-6)
    assert errors["lowpass_rel_rmse_scaled"] < errors["lowpass_rel_rmse"]
    first = errors["per_light"][0]
    assert first["lowpass_rel_rmse"] == pytest.approx(math.sqrt(np.sum((e[0] - t[0]) ** 2) / np.sum(t[0] ** 2)),
                                                      rel=1e-6)
    assert first["mean_radiance"] == pytest.approx(float(np.mean(t[0])), rel=1e-6)


def test_a_diffuse_albedo_scale_is_removed_by_the_radiance_scale(camera):
    # F0 = 0 leaves only Schlick's grazing term (1 - cos)^5, a fraction of a percent of the radiance here
    truth = SVBRDF.constant(SHAPE, diffuse=(0.6, 0.4, 0.2), specular=0.0)
    tile = SVBRDF.constant((8, 8), diffuse=(0.3, 0.2, 0.1), specular=0.0)
    errors = lowpass_relighting_errors(tile, truth, camera.surface_points(), heldout_geometry(2))
    assert errors["lowpass_rel_rmse"] == pytest.approx(0.5, abs=0.005)
    assert errors["radiance_scale"] == pytest.approx(2.0, rel=0.01)
    assert errors["lowpass_rel_rmse_scaled"] < 0.005


def test_mask_selects_the_pixels_after_the_low_pass(camera):
    truth = SVBRDF.constant(SHAPE, diffuse=0.5, specular=0.0)
    diffuse = truth.diffuse.copy()
    diffuse[:, 40:] = 0.1                                       # wrong on the right
    estimate = truth.replace(diffuse=diffuse)
    mask = np.zeros(SHAPE, bool)
    mask[:, :24] = True                                         # 16 px (> 4 sigma) from the wrong part
    points, geometries = camera.surface_points(), heldout_geometry(2)
    left = lowpass_relighting_errors(estimate, truth, points, geometries, sigma_px=2.0, mask=mask)
    whole = lowpass_relighting_errors(estimate, truth, points, geometries, sigma_px=2.0)
    assert left["lowpass_rel_rmse"] < 1e-6 < 0.1 < whole["lowpass_rel_rmse"]


def test_a_black_truth_gives_nan(camera):
    below = [(camera.position, PointLight((0.0, 0.0, -1.0)))]        # lights the back of the sample only
    errors = lowpass_relighting_errors(SVBRDF.constant((8, 8)), SVBRDF.constant(SHAPE), camera.surface_points(), below)
    assert math.isnan(errors["lowpass_rel_rmse"]) and math.isnan(errors["per_light"][0]["lowpass_rel_rmse"])


@pytest.mark.parametrize("sigma", [0.0, -1.0, float("nan"), float("inf"), "wide", [2.0]])
def test_bad_sigma_raises(tile, camera, sigma):
    truth = tile_to_shape(tile, SHAPE)
    with pytest.raises(ValueError, match="sigma_px"):
        lowpass_relighting_errors(tile, truth, camera.surface_points(), heldout_geometry(1), sigma_px=sigma)


def test_bad_arguments_raise(tile, camera):
    truth = tile_to_shape(tile, SHAPE)
    points, geometries = camera.surface_points(), heldout_geometry(1)
    with pytest.raises(TypeError, match="estimate must be an SVBRDF"):
        lowpass_relighting_errors(tile.diffuse, truth, points, geometries)
    with pytest.raises(TypeError, match="truth must be an SVBRDF"):
        lowpass_relighting_errors(tile, truth.diffuse, points, geometries)
    with pytest.raises(ValueError, match="points must have shape"):
        lowpass_relighting_errors(tile, truth, points[:, :-1], geometries)
    with pytest.raises(ValueError, match="at least one"):
        lowpass_relighting_errors(tile, truth, points, [])
    with pytest.raises(ValueError, match="light must be a PointLight"):
        lowpass_relighting_errors(tile, truth, points, [(camera.position, camera.position)])
    with pytest.raises(ValueError, match="mask must be a boolean array"):
        lowpass_relighting_errors(tile, truth, points, geometries, mask=np.ones(SHAPE, np.uint8))
    with pytest.raises(ValueError, match="mask selects no pixel"):
        lowpass_relighting_errors(tile, truth, points, geometries, mask=np.zeros(SHAPE, bool))
