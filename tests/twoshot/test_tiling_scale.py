"""Step 1a, scale-aware: the texture's repeat, the tile side it asks for, the master tile by content.

The synthetic guides here are linear RGB in [0, 1], 768 x 1024 pixels
(rows x cols) unless stated; every length is in pixels of that image.
"""

import doctest
import time

import numpy as np
import pytest
from conftest import periodic_image
from scipy.ndimage import gaussian_filter

from server.capture import PATTERN_TOO_LARGE, TextureScale, scale_structure, structure_image, texture_scale
from server.capture import _scale as scale_module
from server.twoshot import _tile_size as tile_size_module
from server.twoshot import tiling as tiling_module
from server.twoshot._master import choose_master, master_distances
from server.twoshot._tile_size import choose_tile, working_side_for
from server.twoshot.tiling import MIN_TILES, plan_tiles

SHAPE = (768, 1024)
COLOURS = np.array([(0.55, 0.30, 0.15), (0.08, 0.15, 0.30), (0.35, 0.55, 0.15)])
"""Three materials of clearly different chromaticity and luminance (linear RGB; luminance 0.34, 0.14, 0.48)."""


def disc_pattern(shape=SHAPE, period=(120, 120), *, noise=0.02, seed=0):
    """A three-colour scale pattern repeating every ``period`` (rows, cols) pixels, plus noise.

    Each period cell holds a disc of colour 0 at its corner and one of
    colour 1 at its centre on a background of colour 2, lightly blurred.

    Parameters
    ----------
    shape : (int, int)
        (rows, cols), pixels.
    period : (float, float)
        Repeat along rows and along cols, pixels.
    noise : float
        Standard deviation of the added Gaussian noise (linear RGB).
    seed : int
        Seed of the noise.

    Returns
    -------
    (rows, cols, 3) ndarray of float32
    """
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    u, v = (rows / period[0]) % 1.0, (cols / period[1]) % 1.0
    corner = np.hypot(np.minimum(u, 1 - u), np.minimum(v, 1 - v)) < 0.3
    centre = np.hypot(u - 0.5, v - 0.5) < 0.2
    label = np.where(corner, 0, np.where(centre, 1, 2))
    image = gaussian_filter(COLOURS[label], (1.0, 1.0, 0))
    return np.clip(image + noise * rng.standard_normal(image.shape), 1e-3, 1).astype(np.float32)


def random_texture(shape=SHAPE, *, sigma=1.5, seed=0):
    """A fine aperiodic grey-brown texture: white noise blurred by ``sigma`` pixels, contrast about 30 %.

    Returns
    -------
    (rows, cols, 3) ndarray of float32
    """
    rng = np.random.default_rng(seed)
    grey = gaussian_filter(rng.standard_normal(shape), sigma)
    grey = 0.3 * grey / grey.std()
    return (np.array([0.35, 0.25, 0.15]) * np.exp(grey)[..., None]).astype(np.float32)


def test_doctests():
    assert doctest.testmod(tiling_module).failed == 0
    assert doctest.testmod(tile_size_module).failed == 0
    assert doctest.testmod(scale_module).failed == 0


@pytest.mark.parametrize("period", [(120, 120), (96, 160), (64, 200)])
def test_texture_scale_finds_the_period_of_a_disc_pattern(period):
    guide = disc_pattern(period=period)
    scale = texture_scale(scale_structure(guide))
    assert scale.period_rows_px == pytest.approx(period[0], rel=0.05)
    assert scale.period_cols_px == pytest.approx(period[1], rel=0.05)
    assert scale.period_px == pytest.approx(max(period), rel=0.05)
    assert scale.strength > 0.5
    assert scale.as_dict()["period_px"] == scale.period_px


def test_tile_holds_two_periods_of_a_periodic_pattern():
    # the requirement: at least two periods on a synthetic periodic pattern
    scale = texture_scale(scale_structure(disc_pattern(period=(120, 120))))
    choice = choose_tile(SHAPE, scale)
    assert choice.tile >= 2 * 120 and choice.tile % 8 == 0 and choice.warning is None
    t = plan_tiles(SHAPE, tile=choice.tile)
    assert t.n_tiles >= MIN_TILES
    assert choice.as_dict()["tile_px"] == choice.tile


@pytest.mark.parametrize("period", [40, 120])
def test_texture_scale_on_the_shared_periodic_grey_image(period):
    structure = periodic_image(SHAPE, period) + 0.02 * np.random.default_rng(3).standard_normal(SHAPE)
    scale = texture_scale(structure)
    assert scale.period_px == pytest.approx(period, rel=0.05)


def test_fine_random_texture_keeps_the_default_tile():
    guide = random_texture()
    scale = texture_scale(scale_structure(guide))
    assert scale.period_px is None and scale.strength == 0.0
    assert scale.correlation_px < 5.0
    choice = choose_tile(SHAPE, scale)
    assert choice.tile == 192 and choice.warning is None


def test_white_noise_has_no_period_and_sub_pixel_correlation():
    structure = np.random.default_rng(2).standard_normal(SHAPE)
    scale = texture_scale(structure)
    assert scale.period_px is None and scale.correlation_px < 1.0


def test_pattern_a_third_of_the_frame_warns_and_still_gives_a_tile():
    guide = disc_pattern(period=(256, 256))
    scale = texture_scale(scale_structure(guide))
    assert scale.period_px == pytest.approx(256, rel=0.05)
    choice = choose_tile(SHAPE, scale)
    assert choice.warning is not None
    assert choice.warning.code == "pattern_too_large" and choice.warning.severity == "warning"
    assert choice.warning.message == PATTERN_TOO_LARGE
    assert choice.needed >= 512 and choice.tile < choice.needed and choice.tile % 8 == 0
    assert (SHAPE[0] // choice.tile) * (SHAPE[1] // choice.tile) >= MIN_TILES
    assert choice.tile == 384                                # the largest 2 x 2 grid of 768 x 1024
    assert choice.as_dict()["warning"]["code"] == "pattern_too_large"


def test_choose_tile_limits_and_no_scale():
    assert choose_tile(SHAPE, None).tile == 192
    assert choose_tile(SHAPE, None, default_tile=100).tile == 104          # rounded up to a multiple of 8
    small = choose_tile((200, 300), None)                                  # 192 fits once only
    assert small.tile == 96 and small.warning is None                      # 2 x 3 tiles of 96
    wide = choose_tile((256, 2048), TextureScale(150.0, None, 150.0, 20.0, 0.6))
    assert wide.tile == 128 and wide.warning.code == "pattern_too_large"   # max_fraction 0.5 of 256


@pytest.mark.parametrize("kwargs, name", [({"default_tile": 8}, "default_tile"), ({"min_tiles": 0}, "min_tiles"),
                                          ({"periods": 0}, "periods"), ({"correlations": -1}, "correlations"),
                                          ({"max_fraction": 1.5}, "max_fraction")])
def test_choose_tile_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        choose_tile(SHAPE, None, **kwargs)


@pytest.mark.parametrize("kwargs, name", [({"structure": np.zeros((8, 64))}, "structure"),
                                          ({"valid": np.ones((10, 10), bool)}, "valid"),
                                          ({"valid": np.zeros((64, 64), bool)}, "valid")])
def test_texture_scale_bad_arguments(kwargs, name):
    args = {"structure": np.zeros((64, 64)), "valid": None} | kwargs
    with pytest.raises(ValueError, match=name):
        texture_scale(args["structure"], args["valid"])


def test_texture_scale_ignores_invalid_pixels():
    guide = disc_pattern(period=(120, 120))
    structure = scale_structure(guide)
    valid = np.ones(SHAPE, bool)
    valid[:, 700:] = False
    structure[:, 700:] = 50.0                                   # garbage where there is no data
    scale = texture_scale(structure, valid)
    assert scale.period_px == pytest.approx(120, rel=0.05)


def centre_of_one_colour():
    """Three-colour checker of 64 px cells, its central 320 x 320 px painted with colour 0 only.

    Returns
    -------
    guide : (768, 1024, 3) ndarray of float32
    tiling : Tiling
        192 px tiles; the central tile lies inside the painted square.
    """
    rows, cols = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    label = (rows // 64 + cols // 64) % 3
    label[224:544, 352:672] = 0
    rng = np.random.default_rng(4)
    guide = COLOURS[label] * np.exp(0.05 * rng.standard_normal(SHAPE))[..., None]
    return guide.astype(np.float32), plan_tiles(SHAPE, tile=192)


def test_master_covers_every_colour_rather_than_the_centre():
    guide, t = centre_of_one_colour()
    structure = structure_image(guide, flatten_sigma=24.0)
    central = divmod(t.master, t.grid[1])
    row, col = choose_master(guide, structure, t)
    assert (row, col) != central
    window = t.window(row * t.grid[1] + col)
    patch = guide[window].reshape(-1, 3)
    nearest = np.argmin(((patch[:, None, :] - COLOURS[None]) ** 2).sum(axis=-1), axis=1)
    assert np.bincount(nearest, minlength=3).min() >= 0.2 * len(nearest)   # all three colours in it
    distance, _ = master_distances(guide, structure, t)
    assert distance[t.master] > distance[row * t.grid[1] + col] + 0.1


def test_master_is_central_on_a_stationary_texture():
    guide = random_texture()
    t = plan_tiles(SHAPE, tile=192)
    assert choose_master(guide, structure_image(guide), t) == divmod(t.master, t.grid[1])


def test_master_avoids_a_tile_with_an_odd_colour_or_missing_data():
    guide = random_texture()
    t = plan_tiles(SHAPE, tile=192)
    central = divmod(t.master, t.grid[1])
    spotted = guide.copy()
    rows, cols = t.window(t.master)
    spotted[rows.start + 40:rows.start + 120, cols.start + 40:cols.start + 120] = (0.1, 0.4, 0.1)
    assert choose_master(spotted, structure_image(spotted), t) != central
    valid = np.ones(SHAPE, bool)
    valid[rows.start:rows.start + 40, cols] = False                    # 21 % of the central tile
    assert choose_master(guide, structure_image(guide), t, valid) != central


def test_working_side_for():
    fine = TextureScale(2.5, 2.5, 2.0, 1.2, 0.5)
    assert working_side_for((3000, 4000), fine) == 2048                   # 1024 * 4 / 2
    assert working_side_for((1500, 2000), fine) == 2000                   # capped at the photo
    assert working_side_for((768, 1024), fine) == 1024                    # nothing larger to use
    assert working_side_for((3000, 4000), TextureScale(None, None, None, 0.6, 0.0)) == 1024   # noise
    assert working_side_for((3000, 4000), TextureScale(None, None, None, 2.0, 0.0)) == 2048
    assert working_side_for((3000, 4000), TextureScale(120.0, 120.0, 120.0, 30.0, 0.6)) == 1024


def test_texture_scale_run_time_on_a_working_image():
    structure = scale_structure(disc_pattern())
    start = time.perf_counter()
    texture_scale(structure)
    assert time.perf_counter() - start < 3.0                      # ~0.2 s on 2 cores; generous for busy machines
