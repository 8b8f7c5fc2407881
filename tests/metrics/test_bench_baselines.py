"""tools.bench.baselines on tiny renderings whose answer is known: the baseline's own material."""


import numpy as np
import pytest
from numpy.testing import assert_allclose

from server.capture import Photo
from server.material import SVBRDF, Camera, flash_light, render

@pytest.fixture(scope="module")
def albedo():
    """A smooth (24, 32, 3) albedo in [0.2, 0.6], so the noise-free flash photo is not clipped."""
    rows, cols = np.mgrid[0:24, 0:32] / np.array([24.0, 32.0])[:, None, None]
    return np.stack([0.2 + 0.4 * rows, 0.2 + 0.4 * cols, np.full_like(rows, 0.4)], axis=-1).astype(np.float32)


def _inputs(bench, albedo, noflash=None):
    """Inputs whose flash photo is the baseline material (F0 0.04, roughness 0.5, flat) with ``albedo``."""
    camera = Camera.from_fov(albedo.shape[1], albedo.shape[0], 45.0)
    light = flash_light(camera)
    material = SVBRDF.constant(albedo.shape[:2], specular=bench.baselines.BASELINE_SPECULAR,
                               roughness=bench.baselines.BASELINE_ROUGHNESS).replace(diffuse=albedo)
    flash = render(material, camera.surface_points(), camera.position, light)
    assert flash.max() < bench.CLIPPED
    return bench.Inputs("known", camera, light, Photo.from_array(flash),
                        None if noflash is None else Photo.from_array(noflash))


def test_flash_as_albedo_recovers_the_albedo_of_its_own_model(bench, albedo):
    maps, info = bench.baselines.flash_as_albedo(_inputs(bench, albedo))
    assert_allclose(maps.diffuse, albedo, atol=1e-4)
    assert_allclose(maps.specular, bench.baselines.BASELINE_SPECULAR)
    assert_allclose(maps.roughness, bench.baselines.BASELINE_ROUGHNESS)
    assert info == {"albedo_normalisation": 1.0, "clipped_fraction": 0.0}


def test_photo_as_albedo_undoes_the_exposure_of_the_noflash_photo(bench, albedo):
    maps, info = bench.baselines.photo_as_albedo(_inputs(bench, albedo, noflash=0.5 * albedo))
    assert_allclose(info["guide_scale"], 2.0, rtol=1e-3)
    assert info["albedo_normalisation"] == 1.0 and "alignment" in info
    assert np.median(np.abs(maps.diffuse - albedo)) < 1e-3
    assert maps.metadata["method"] == "photo-as-albedo"


def test_flash_crop_tile_is_the_centred_half_of_the_short_side(bench, albedo):
    tile, _ = bench.baselines.flash_crop_tile(_inputs(bench, albedo))
    assert tile.shape == (12, 12)
    assert_allclose(tile.diffuse, albedo[6:18, 10:22], atol=1e-4)
