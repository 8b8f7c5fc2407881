"""Tests of server.metrics: known cases, invariances and input validation."""

import doctest

import numpy as np
import pytest
from numpy.testing import assert_allclose

import server.metrics
from server.metrics import (compare_statistics, error_image, error_maps, fit_albedo_scale, image_statistics_errors,
                            map_errors, radiance_errors, relighting_errors, scale_statistics, statistics_errors,
                            texture_statistics, tile_to_shape)
from server.metrics import _maps, _relight, _stats
from server.material import SVBRDF, Camera, PointLight, render
from server.synth import heldout_geometry

SHAPE = (24, 32)


@pytest.fixture
def camera():
    return Camera.from_fov(SHAPE[1], SHAPE[0], 60.0)


@pytest.fixture
def truth():
    rng = np.random.default_rng(0)
    normal = rng.normal(0.0, 0.2, SHAPE + (3,))
    normal[..., 2] = 1.0
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return SVBRDF(diffuse=rng.uniform(0.1, 0.8, SHAPE + (3,)), specular=rng.uniform(0.02, 0.2, SHAPE + (3,)),
                  roughness=rng.uniform(0.2, 0.8, SHAPE), normal=normal)


def _tilted_normals(shape, degrees):
    angle = np.radians(degrees)
    normal = np.zeros(shape + (3,), np.float32)
    normal[..., 1] = np.sin(angle)
    normal[..., 2] = np.cos(angle)
    return normal


@pytest.mark.parametrize("module", [server.metrics, _maps, _relight, _stats])
def test_doctests(module):
    failed, attempted = doctest.testmod(module)
    assert attempted > 0 and failed == 0


# --- map_errors -------------------------------------------------------------------------------

def test_identical_maps_have_zero_error(truth, camera):
    errors = map_errors(truth, truth.copy())
    for key in ("diffuse_rmse", "specular_rmse", "roughness_mae", "normal_angle_mean_deg",
                "normal_angle_p95_deg", "diffuse_rmse_scaled", "specular_rmse_scaled"):
        assert errors[key] == pytest.approx(0.0, abs=1e-6), key
    assert errors["albedo_scale"] == pytest.approx(1.0)
    relit = relighting_errors(truth, truth.copy(), camera.surface_points(), heldout_geometry(4))
    assert relit["rmse"] == 0.0 and relit["relative_rmse"] == 0.0 and len(relit["per_light"]) == 4


def test_constant_offsets_give_exact_errors(truth):
    offset = np.array([0.01, 0.02, 0.03], np.float32)
    estimate = truth.replace(diffuse=truth.diffuse + 0.1, specular=truth.specular + offset,
                             roughness=truth.roughness - 0.15)
    errors = map_errors(estimate, truth)
    assert errors["diffuse_rmse"] == pytest.approx(0.1, rel=1e-5)
    assert errors["specular_rmse"] == pytest.approx(np.sqrt(np.mean(offset.astype(float) ** 2)), rel=1e-5)
    assert errors["roughness_mae"] == pytest.approx(0.15, rel=1e-5)
    assert errors["normal_angle_mean_deg"] == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize("degrees", [0.5, 10.0, 45.0, 120.0])
def test_known_normal_tilt_gives_exact_angle(degrees):
    flat = SVBRDF.constant(SHAPE)
    tilted = flat.replace(normal=_tilted_normals(SHAPE, degrees))
    errors = map_errors(tilted, flat)
    assert errors["normal_angle_mean_deg"] == pytest.approx(degrees, rel=1e-5)
    assert errors["normal_angle_p95_deg"] == pytest.approx(degrees, rel=1e-5)
    assert_allclose(error_maps(tilted, flat)["normal_angle_deg"], degrees, rtol=1e-5)


def test_normal_angle_mean_and_percentile_of_a_mixture():
    flat = SVBRDF.constant(SHAPE)
    normal = flat.normal.copy()
    normal[:, : SHAPE[1] // 2] = _tilted_normals((SHAPE[0], SHAPE[1] // 2), 20.0)
    errors = map_errors(flat.replace(normal=normal), flat)
    assert errors["normal_angle_mean_deg"] == pytest.approx(10.0, rel=1e-5)
    assert errors["normal_angle_p95_deg"] == pytest.approx(20.0, rel=1e-5)


def test_unnormalised_estimate_normals_are_normalised():
    flat = SVBRDF.constant(SHAPE)
    assert map_errors(flat.replace(normal=3.0 * flat.normal), flat)["normal_angle_mean_deg"] == 0.0


def test_mask_restricts_the_pixels(truth):
    mask = np.zeros(SHAPE, bool)
    mask[:, :10] = True
    diffuse = truth.diffuse.copy()
    diffuse[~mask] += 0.5
    estimate = truth.replace(diffuse=diffuse)
    assert map_errors(estimate, truth, mask=mask)["diffuse_rmse"] == pytest.approx(0.0, abs=1e-7)
    assert map_errors(estimate, truth, mask=~mask)["diffuse_rmse"] == pytest.approx(0.5, rel=1e-5)


def test_scale_fit_recovers_a_known_scale(truth):
    estimate = truth.replace(diffuse=truth.diffuse / 2.5, specular=truth.specular / 2.5)
    errors = map_errors(estimate, truth)
    assert errors["albedo_scale"] == pytest.approx(2.5, rel=1e-5)
    assert fit_albedo_scale(estimate, truth) == pytest.approx(2.5, rel=1e-5)
    assert errors["diffuse_rmse_scaled"] == pytest.approx(0.0, abs=1e-6)
    assert errors["specular_rmse_scaled"] == pytest.approx(0.0, abs=1e-6)
    assert errors["diffuse_rmse"] > 0.1                      # the raw figure is kept beside it


def test_scale_fit_of_a_black_estimate_is_one(truth):
    black = truth.replace(diffuse=np.zeros_like(truth.diffuse), specular=np.zeros_like(truth.specular))
    assert fit_albedo_scale(black, truth) == 1.0


def test_anisotropy_errors():
    iso = SVBRDF.constant(SHAPE)
    truth = SVBRDF.constant(SHAPE, anisotropy=0.8, anisotropy_rotation=0.3)
    # A rotation by pi is the same axis; a rotation by pi / 2 is the worst case.
    same_axis = truth.replace(anisotropy_rotation=truth.anisotropy_rotation + np.pi, anisotropy=truth.anisotropy - 0.2)
    errors = map_errors(same_axis, truth)
    assert errors["anisotropy_mae"] == pytest.approx(0.2, rel=1e-5)
    assert errors["anisotropy_direction_mean_deg"] == pytest.approx(0.0, abs=1e-4)
    crossed = truth.replace(anisotropy_rotation=truth.anisotropy_rotation - np.pi / 2)
    assert map_errors(crossed, truth)["anisotropy_direction_mean_deg"] == pytest.approx(90.0, rel=1e-5)
    # An isotropic estimate counts as strength 0 and has no direction error.
    errors = map_errors(iso, truth)
    assert errors["anisotropy_mae"] == pytest.approx(0.8, rel=1e-6)
    assert "anisotropy_direction_mean_deg" not in errors
    assert "anisotropy_mae" not in map_errors(iso, iso)


# --- relighting ----------------------------------------------------------------------------------

def test_radiance_errors_of_a_constant_offset_and_scale():
    rng = np.random.default_rng(1)
    truth = rng.uniform(0.1, 1.0, (3, 8, 8, 3))
    errors = radiance_errors(truth + 0.05, truth)
    assert errors["rmse"] == pytest.approx(0.05, rel=1e-9)
    assert_allclose([row["relative_rmse"] for row in errors["per_light"]],
                    0.05 / truth.mean(axis=(1, 2, 3)), rtol=1e-9)
    scaled = radiance_errors(truth * 0.4, truth)
    assert scaled["radiance_scale"] == pytest.approx(2.5, rel=1e-9)
    assert scaled["rmse_scaled"] == pytest.approx(0.0, abs=1e-12)
    rms_over_mean = np.sqrt(np.mean(truth ** 2, axis=(1, 2, 3))) / truth.mean(axis=(1, 2, 3))
    assert scaled["relative_rmse"] == pytest.approx(0.6 * rms_over_mean.mean(), rel=1e-9)


def test_relighting_errors_are_radiance_errors_of_the_renderings(truth, camera):
    estimate = truth.replace(diffuse=truth.diffuse / 2.0)
    points, geometries = camera.surface_points(), heldout_geometry(4)
    errors = relighting_errors(estimate, truth, points, geometries)
    expected = radiance_errors(np.stack([render(estimate, points, e, light) for e, light in geometries]),
                               np.stack([render(truth, points, e, light) for e, light in geometries]))
    for key in ("rmse", "relative_rmse", "rmse_scaled", "relative_rmse_scaled", "radiance_scale"):
        assert errors[key] == pytest.approx(expected[key], rel=1e-5), key
    assert 1.0 < errors["radiance_scale"] < 2.0       # between no change and the diffuse-only scale
    assert errors["relative_rmse_scaled"] < errors["relative_rmse"]


def test_relighting_sees_a_normal_error_that_the_flash_hides(camera):
    flat = SVBRDF.constant(SHAPE, diffuse=0.5, roughness=0.4)
    tilted = flat.replace(normal=_tilted_normals(SHAPE, 15.0))
    errors = relighting_errors(tilted, flat, camera.surface_points(), heldout_geometry(4))
    assert all(row["relative_rmse"] > 0.02 for row in errors["per_light"])


def test_error_maps_and_image(truth, camera):
    estimate = truth.replace(roughness=truth.roughness * 0.5)
    maps = error_maps(estimate, truth, points=camera.surface_points(), geometries=heldout_geometry(4))
    assert set(maps) == {"diffuse", "specular", "roughness", "normal_angle_deg", "relighting"}
    assert all(m.shape == SHAPE and m.dtype == np.float32 for m in maps.values())
    assert_allclose(maps["roughness"], truth.roughness * 0.5, rtol=1e-6)
    assert np.all(maps["diffuse"] == 0) and maps["relighting"].max() > 0
    half = truth.replace(diffuse=truth.diffuse / 2, specular=truth.specular / 2)
    rescaled = error_maps(half, truth, albedo_scale=2.0)
    assert_allclose(rescaled["diffuse"], 0, atol=1e-6)
    assert_allclose(rescaled["specular"], 0, atol=1e-6)
    assert_allclose(error_maps(half, truth)["diffuse"], np.sqrt(np.mean((truth.diffuse / 2) ** 2, axis=-1)),
                    rtol=1e-5)
    image = error_image(maps["roughness"], vmax=1.0)
    assert image.shape == SHAPE + (3,) and image.dtype == np.uint8
    assert_allclose(error_image(np.zeros(SHAPE)), 0, atol=5)          # zero error is (near) black


# --- texture statistics ------------------------------------------------------------------------

def _bumpy(shape, roughness, seed=2):
    rng = np.random.default_rng(seed)
    height = np.fft.ifft2(np.fft.fft2(rng.normal(size=shape)) * np.exp(-np.hypot(
        np.fft.fftfreq(shape[0])[:, None], np.fft.fftfreq(shape[1])[None, :]) ** 2 / 0.01)).real
    grad_r, grad_c = np.gradient(height / height.std() * 2.0)
    normal = np.stack([-grad_c, grad_r, np.ones(shape)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return SVBRDF(diffuse=np.full(shape + (3,), 0.3), specular=np.full(shape + (3,), 0.04),
                  roughness=np.full(shape, roughness), normal=normal)


def test_texture_statistics_invariant_to_circular_shift():
    image = np.random.default_rng(3).random((64, 80, 3)).astype(np.float32) ** 2
    stats = texture_statistics(image)
    shifted = texture_statistics(np.roll(image, (13, -29), axis=(0, 1)))
    for key in ("mean", "std", "quantiles", "spectrum"):
        assert_allclose(shifted[key], stats[key], rtol=1e-9, atol=1e-12)
    errors = compare_statistics(shifted, stats, relative=True)
    assert all(value == pytest.approx(0.0, abs=1e-9) for value in errors.values())


def test_texture_statistics_shapes_and_white_noise_density():
    rng = np.random.default_rng(4)
    for size in (64, 160):
        stats = texture_statistics(rng.normal(0.0, 0.5, (size, size)), n_bands=6)
        assert stats["mean"].shape == (1,) and stats["quantiles"].shape == (1, 5)
        assert stats["spectrum"].shape == (1, 6) and stats["frequencies"].shape == (6,)
        # White noise of variance 0.25 has density 0.25 at every frequency, whatever the size.
        assert_allclose(stats["spectrum"][0, 2:], 0.25, rtol=0.25)


def test_texture_statistics_sensitive_to_roughness():
    shape = (64, 64)
    camera = Camera.from_fov(shape[1], shape[0], 50.0)
    points = camera.surface_points()
    eye, light = heldout_geometry(4)[0]
    smooth = texture_statistics(render(_bumpy(shape, 0.2), points, eye, light))
    smooth_again = texture_statistics(render(_bumpy(shape, 0.2), points, eye, light))
    rough = texture_statistics(render(_bumpy(shape, 0.6), points, eye, light))
    assert compare_statistics(smooth_again, smooth, relative=True)["std_error"] == 0.0
    errors = compare_statistics(rough, smooth, relative=True)
    assert errors["std_error"] > 0.1 and errors["quantile_error"] > 0.05 and errors["spectrum_log_rmse"] > 0.1


def test_scale_statistics_matches_scaled_image():
    image = np.random.default_rng(5).random((64, 64, 3))
    expected = texture_statistics(3.0 * image)
    scaled = scale_statistics(texture_statistics(image), 3.0)
    for key in ("mean", "std", "quantiles", "spectrum"):
        assert_allclose(scaled[key], expected[key], rtol=1e-9)


# --- statistics_errors --------------------------------------------------------------------------

def test_statistics_errors_zero_for_the_generating_tile(camera):
    tile = _bumpy((12, 16), 0.3)
    truth = tile_to_shape(tile, (48, 64))
    camera = Camera.from_fov(64, 48, 60.0)
    errors = statistics_errors(tile, truth, camera.surface_points(), heldout_geometry(4), min_period=32)
    for key, value in errors.items():
        if key in ("albedo_scale", "radiance_scale"):
            assert value == pytest.approx(1.0, rel=1e-6)
        elif key != "per_light":
            assert value == pytest.approx(0.0, abs=1e-6), key
    assert len(errors["per_light"]) == 4


def test_statistics_errors_scale_and_roughness():
    shape = (64, 64)
    camera = Camera.from_fov(64, 64, 60.0)
    points, geometries = camera.surface_points(), heldout_geometry(4)
    truth = _bumpy(shape, 0.3)
    dark = truth.replace(diffuse=truth.diffuse / 2.0, specular=truth.specular / 2.0).crop(slice(0, 32), slice(0, 32))
    errors = statistics_errors(dark, truth, points, geometries)
    assert errors["albedo_scale"] == pytest.approx(2.0, rel=1e-5)
    assert errors["diffuse_mean_abs_scaled"] == pytest.approx(0.0, abs=1e-6)
    assert errors["diffuse_mean_abs"] == pytest.approx(0.15, rel=1e-5)
    rough = statistics_errors(truth.replace(roughness=np.full(shape, 0.7)), truth, points, geometries)
    same = statistics_errors(truth, truth, points, geometries)
    assert rough["roughness_mean_abs"] == pytest.approx(0.4, rel=1e-5)
    assert rough["relit_std_rel"] > same["relit_std_rel"] + 0.05


def test_tile_to_shape_repeats_periodically():
    tile = _bumpy((5, 7), 0.3)
    tiled = tile_to_shape(tile, (12, 16))
    assert tiled.shape == (12, 16)
    assert_allclose(tiled.normal[5:10, 7:14], tile.normal)
    assert_allclose(tiled.roughness[10:, 14:], tile.roughness[:2, :2])


# --- validation -----------------------------------------------------------------------------------

def test_mismatched_shapes_raise(truth, camera):
    other = SVBRDF.constant((SHAPE[0], SHAPE[1] + 1))
    points, geometries = camera.surface_points(), heldout_geometry(4)
    with pytest.raises(ValueError, match="equal shapes"):
        map_errors(other, truth)
    with pytest.raises(ValueError, match="equal shapes"):
        error_maps(other, truth)
    with pytest.raises(ValueError, match="equal shapes"):
        relighting_errors(other, truth, points, geometries)
    with pytest.raises(ValueError, match="points"):
        relighting_errors(truth, truth, points[:, :-1], geometries)
    with pytest.raises(ValueError, match="points"):
        statistics_errors(truth, other, points, geometries)
    with pytest.raises(ValueError, match="estimate images"):
        radiance_errors(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))
    with pytest.raises(ValueError, match="images must be"):
        radiance_errors(np.zeros((4, 4)), np.zeros((4, 4)))


@pytest.mark.parametrize("mask, message", [
    (np.ones(SHAPE[::-1], bool), "mask must be"),
    (np.ones(SHAPE), "mask must be"),
    (np.zeros(SHAPE, bool), "no pixel"),
])
def test_bad_masks_raise(truth, mask, message):
    with pytest.raises(ValueError, match=message):
        map_errors(truth, truth, mask=mask)


def test_bad_arguments_raise(truth, camera):
    points = camera.surface_points()
    with pytest.raises(TypeError, match="estimate must be an SVBRDF"):
        map_errors(truth.diffuse, truth)
    with pytest.raises(ValueError, match="model"):
        map_errors(truth.replace(model="blinn_phong"), truth)
    with pytest.raises(ValueError, match="at least one"):
        relighting_errors(truth, truth, points, [])
    with pytest.raises(ValueError, match="PointLight"):
        relighting_errors(truth, truth, points, [(camera.position, camera.position)])
    with pytest.raises(ValueError, match="eye"):
        relighting_errors(truth, truth, points, [((0, 1), PointLight((0, 0, 1)))])
    with pytest.raises(ValueError, match="together"):
        error_maps(truth, truth, points=points)
    with pytest.raises(ValueError, match="min_period"):
        texture_statistics(np.zeros((32, 64)), min_period=64)
    with pytest.raises(ValueError, match="quantiles"):
        texture_statistics(np.zeros((64, 64)), quantiles=(0.5, 1.5))
    with pytest.raises(ValueError, match="empty frequency bands"):
        texture_statistics(np.zeros((64, 64)), n_bands=40)
    with pytest.raises(ValueError, match="frequencies"):
        compare_statistics(texture_statistics(np.zeros((64, 64)), min_period=32),
                           texture_statistics(np.zeros((64, 64))))
    with pytest.raises(ValueError, match="texture_statistics result"):
        compare_statistics({}, texture_statistics(np.zeros((64, 64))))
    with pytest.raises(ValueError, match="albedo_scale"):
        error_maps(truth, truth, albedo_scale=np.ones(3))
    with pytest.raises(ValueError, match="vmax"):
        error_image(np.zeros(SHAPE), vmax=0.0)


def test_image_statistics_errors_scale():
    image = np.random.default_rng(6).random((64, 64, 3))
    errors = image_statistics_errors(0.5 * np.roll(image, 7, axis=1), image)
    assert errors["radiance_scale"] == pytest.approx(2.0, rel=1e-9)
    assert errors["mean_error"] == pytest.approx(0.5, rel=1e-9)
    for key in ("mean_error_scaled", "std_error_scaled", "quantile_error_scaled", "spectrum_log_rmse_scaled"):
        assert errors[key] == pytest.approx(0.0, abs=1e-9), key
