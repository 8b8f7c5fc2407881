"""tools.bench.baselines on tiny renderings whose answer is known: the baseline's own material."""


import numpy as np
import pytest
from numpy.testing import assert_allclose

from server.capture import Capture, Photo
from server.material import SVBRDF, Camera, flash_light, render

@pytest.fixture(scope="module")
def albedo():
    """A smooth (24, 32, 3) albedo in [0.2, 0.6], so the noise-free flash photo is not clipped."""
    rows, cols = np.mgrid[0:24, 0:32] / np.array([24.0, 32.0])[:, None, None]
    return np.stack([0.2 + 0.4 * rows, 0.2 + 0.4 * cols, np.full_like(rows, 0.4)], axis=-1).astype(np.float32)


def _capture(bench, albedo, noflash=None):
    """A capture whose flash photo is the baseline material (F0 0.04, roughness 0.5, flat) with ``albedo``."""
    camera = Camera.from_fov(albedo.shape[1], albedo.shape[0], 45.0)
    light = flash_light(camera)
    material = SVBRDF.constant(albedo.shape[:2], specular=bench.baselines.BASELINE_SPECULAR,
                               roughness=bench.baselines.BASELINE_ROUGHNESS).replace(diffuse=albedo)
    flash = render(material, camera.surface_points(), camera.position, light)
    assert flash.max() < bench.CLIPPED
    return Capture(Photo.from_array(flash), None if noflash is None else Photo.from_array(noflash), camera=camera)


def _maps_and_info(result):
    return result.svbrdf, result.info


def test_flash_as_albedo_recovers_the_albedo_of_its_own_model(bench, albedo):
    maps, info = _maps_and_info(bench.baselines.flash_as_albedo(_capture(bench, albedo)))
    assert_allclose(maps.diffuse, albedo, atol=1e-4)
    assert_allclose(maps.specular, bench.baselines.BASELINE_SPECULAR)
    assert_allclose(maps.roughness, bench.baselines.BASELINE_ROUGHNESS)
    assert info == {"albedo_normalisation": 1.0, "clipped_fraction": 0.0}


def test_photo_as_albedo_undoes_the_exposure_of_the_noflash_photo(bench, albedo):
    maps, info = _maps_and_info(bench.baselines.photo_as_albedo(_capture(bench, albedo, noflash=0.5 * albedo)))
    assert_allclose(info["guide_scale"], 2.0, rtol=1e-3)
    assert info["albedo_normalisation"] == 1.0 and "alignment" in info
    assert np.median(np.abs(maps.diffuse - albedo)) < 1e-3
    assert maps.metadata["method"] == "photo-as-albedo"


def test_flash_crop_tile_is_the_centred_half_of_the_short_side(bench, albedo):
    tile, _ = _maps_and_info(bench.baselines.flash_crop_tile(_capture(bench, albedo)))
    assert tile.shape == (12, 12)
    assert_allclose(tile.diffuse, albedo[6:18, 10:22], atol=1e-4)


@pytest.mark.parametrize("diffuse, specular, roughness, kind", [
    ((0.30, 0.20, 0.10), 0.04, 0.35, None),                          # a dielectric (grey or RGB F0 fit alike)
    ((0.010, 0.0071, 0.0029), (1.0, 0.71, 0.29), 0.3, "rgb"),        # gold: only an RGB F0 explains it
])
def test_best_homogeneous_recovers_a_constant_material(bench, diffuse, specular, roughness, kind):
    camera = Camera.from_fov(96, 72, 50.0)
    light = flash_light(camera)
    truth = SVBRDF.constant((72, 96), diffuse=diffuse, specular=specular, roughness=roughness)
    flash = render(truth, camera.surface_points(), camera.position, light)
    maps, info = _maps_and_info(bench.baselines.best_homogeneous(
        Capture(Photo.from_array(np.clip(flash, 0.0, 1.0)), camera=camera)))
    assert maps.shape == (72, 96) and maps.metadata["method"] == "best-homogeneous" and not maps.is_anisotropic
    assert_allclose(maps.normal[..., 2], 1.0)
    assert_allclose(maps.diffuse[0, 0], diffuse, rtol=0.03, atol=1e-3)
    assert_allclose(maps.specular[0, 0], np.broadcast_to(specular, 3), rtol=0.03)
    assert maps.roughness[0, 0] == pytest.approx(roughness, rel=0.03)
    assert np.ptp(maps.diffuse, axis=(0, 1)).max() == 0 and np.ptp(maps.roughness) == 0
    assert info["fit_size"] == [48, 64] and info["relative_rms_residual"] < 0.02
    assert info["albedo_normalisation"] == 1.0
    if kind is not None:
        assert info["specular_kind"] == kind and info["cost_rgb"] < 0.01 * info["cost_grey"]
    if np.max(flash) >= bench.CLIPPED:                               # the gold highlight clips
        assert info["fit_pixels"] < 48 * 64


def test_best_homogeneous_is_registered_as_a_pixel_baseline(bench):
    baseline = bench.BASELINES["best-homogeneous"]
    assert baseline.kind == "pixel" and baseline.photos.guide == "unused"
    assert baseline.function is bench.baselines.best_homogeneous
