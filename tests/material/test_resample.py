"""server.material.resample_tile: periodic resampling of a tileable SVBRDF."""

import numpy as np
import pytest

from server.material import SVBRDF, resample_tile
from server.material.microfacet import MIN_ROUGHNESS as R_MIN


def _band_limited_tile(size=16):
    """A smooth periodic tile: a few low harmonics in every map, a height field for the normals."""
    y, x = np.mgrid[0:size, 0:size] * (2 * np.pi / size)
    wave = np.cos(x) + 0.5 * np.sin(2 * y + x)
    # slopes of the height 0.4 sin(x) cos(y)
    slope_x, slope_y = 0.4 * np.cos(x) * np.cos(y), -0.4 * np.sin(x) * np.sin(y)
    normal = np.stack([-slope_x, -slope_y, np.ones_like(x)], -1)
    return SVBRDF(diffuse=np.exp(-1.0 + 0.2 * wave)[..., None] * np.array([1.0, 0.8, 0.6]),
                  specular=np.full((size, size, 3), 0.04) * np.exp(0.1 * wave)[..., None],
                  roughness=0.4 + 0.1 * wave, normal=normal / np.linalg.norm(normal, axis=-1, keepdims=True),
                  metadata={"tileable": True})


def test_upsampling_keeps_every_texel_of_a_band_limited_tile():
    tile = _band_limited_tile()
    up = resample_tile(tile, (64, 64))
    assert up.shape == (64, 64) and up.metadata["tileable"]
    for name in ("diffuse", "specular", "roughness", "normal"):
        np.testing.assert_allclose(getattr(up, name)[::4, ::4], getattr(tile, name), atol=2e-3, err_msg=name)
    np.testing.assert_allclose(np.linalg.norm(up.normal, axis=-1), 1.0, atol=1e-5)


def test_values_stay_in_range_and_same_shape_is_a_copy():
    rng = np.random.default_rng(0)
    tile = SVBRDF(diffuse=rng.uniform(0, 1, (8, 8, 3)), specular=rng.uniform(0, 0.1, (8, 8, 3)),
                  roughness=rng.uniform(R_MIN, 1, (8, 8)))
    up = resample_tile(tile, (24, 16))
    assert up.shape == (24, 16)
    assert np.all(up.diffuse > 0) and np.all(up.specular > 0)
    assert up.roughness.min() >= R_MIN and up.roughness.max() <= 1.0
    same = resample_tile(tile, (8, 8))
    assert same is not tile and np.array_equal(same.diffuse, tile.diffuse)


def test_bad_arguments_are_refused():
    tile = _band_limited_tile(8)
    with pytest.raises(ValueError, match="shape"):
        resample_tile(tile, (0, 8))


def test_anisotropy_resamples_through_its_doubled_angle_vector():
    tile = _band_limited_tile(16)
    y, x = np.mgrid[0:16, 0:16] * (2 * np.pi / 16)
    rotation = np.mod(3.0 + 0.3 * np.cos(x), np.pi)        # wraps through pi: 3.0 +- 0.3 rad
    aniso = tile.replace(anisotropy=0.5 + 0.2 * np.sin(y), anisotropy_rotation=rotation)
    up = resample_tile(aniso, (64, 64))
    assert up.is_anisotropic and np.all((up.anisotropy >= 0) & (up.anisotropy <= 1))
    np.testing.assert_allclose(up.anisotropy[::4, ::4], aniso.anisotropy, atol=0.03)
    difference = np.mod(up.anisotropy_rotation[::4, ::4] - aniso.anisotropy_rotation + np.pi / 2, np.pi) - np.pi / 2
    np.testing.assert_allclose(difference, 0.0, atol=0.03)
