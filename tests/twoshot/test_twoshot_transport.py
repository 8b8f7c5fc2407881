"""Step 1b: BRIEF descriptors, PatchMatch against brute force, and the forward transport."""

import numpy as np
import pytest

from conftest import TILE, periodic_image
from server.capture import Photo, align_pair, structure_image
from server.twoshot.tiling import plan_tiles
from server.twoshot.transport import (Stack, brief_descriptors, brute_force_match, default_patch_size,
                                      forward_transport, match_quality, match_windows)


@pytest.fixture(scope="module")
def guide_descriptors(capture):
    alignment = align_pair(Photo.from_array(capture.flash), Photo.from_array(capture.noflash))
    structure = structure_image(alignment.warped, flatten_sigma=TILE / 8)
    return brief_descriptors(structure, patch_size=default_patch_size(TILE)), alignment


def test_descriptors_are_dense_packed_and_deterministic():
    image = periodic_image((60, 70), 20)
    d = brief_descriptors(image, patch_size=9)
    assert d.shape == (60, 70, 4) and d.dtype == np.uint64
    assert np.array_equal(d, brief_descriptors(image, patch_size=9))
    assert not np.array_equal(d, brief_descriptors(image, patch_size=9, rng=1))
    # the same neighbourhood, one period away (and away from the borders), gives the same bits
    assert np.array_equal(d[10:20, 10:20], d[30:40, 30:40])


@pytest.mark.parametrize("kwargs, word", [({"patch_size": 3}, "patch_size"), ({"rng": None}, "rng")])
def test_descriptor_arguments(kwargs, word):
    with pytest.raises(ValueError, match=word):
        brief_descriptors(np.zeros((20, 20)), **kwargs)
    with pytest.raises(ValueError, match="2-D"):
        brief_descriptors(np.zeros((20, 20, 3)))


def test_patchmatch_finds_exact_copies():
    image = np.roll(periodic_image((128, 160), 32), (5, 11), axis=(0, 1))
    d = brief_descriptors(image, patch_size=9)
    tiling = plan_tiles(image.shape, tile=32)
    mr, mc = tiling.window(tiling.master)
    m = match_windows(d[mr, mc], d, tiling.origins, (32, 32), iterations=4, rng=0)
    rows, cols = np.mgrid[0:32, 0:32]
    exact = (m.rows == rows) & (m.cols == cols)
    assert m.rows.shape == (tiling.n_tiles, 32, 32) and exact.mean() > 0.95


def test_brute_force_is_exact_and_patchmatch_is_close(capture, guide_descriptors):
    d, _ = guide_descriptors
    tiling = plan_tiles(capture.flash.shape[:2], tile=TILE)
    mr, mc = tiling.window(tiling.master)
    query, window = d[mr, mc], (TILE, TILE)
    approx = match_windows(query, d, tiling.origins, window, iterations=4, rng=0)
    rng = np.random.default_rng(0)
    sample = np.stack([rng.integers(0, tiling.n_tiles, 300), rng.integers(0, TILE, 300),
                       rng.integers(0, TILE, 300)], axis=1)
    sample[:50, 0] = tiling.master
    exact = brute_force_match(query, d, tiling.origins, window, sample=sample)
    assert np.all(exact.cost <= approx.cost[tuple(sample.T)])
    assert np.all(exact.cost[:50] == 0)                           # the master matches itself
    assert np.array_equal(exact.rows[:50], sample[:50, 1]) and np.array_equal(exact.cols[:50], sample[:50, 2])
    quality = match_quality(approx, query, d, tiling.origins, window, n_sample=600, rng=0)
    assert quality["exact_fraction"] > 0.3
    assert quality["mean_excess_bits"] < 0.15 * quality["mean_cost_exact"]
    # far better than chance (random descriptors differ in 128 of 256 bits)
    assert quality["mean_cost_approx"] < 80


def test_window_arguments(capture, guide_descriptors):
    d, _ = guide_descriptors
    with pytest.raises(ValueError, match="inside"):
        match_windows(d[:8, :8], d, [(0, 250)], (8, 8))
    with pytest.raises(ValueError, match="uint64"):
        match_windows(d[:8, :8].astype(np.int64), d, [(0, 0)], (8, 8))
    with pytest.raises(ValueError, match="iterations"):
        match_windows(d[:8, :8], d, [(0, 0)], (8, 8), iterations=-1)


def test_forward_transport_permutes_flash_tiles(capture, guide_descriptors):
    d, alignment = guide_descriptors
    tiling = plan_tiles(capture.flash.shape[:2], tile=TILE)
    points = capture.camera.surface_points()
    stack, matches = forward_transport(capture.flash, d, tiling, points, valid=alignment.mask, rng=0)
    assert stack.values.shape == (tiling.n_tiles, TILE, TILE, 3) and stack.points.shape == stack.values.shape
    rows, cols = tiling.window(tiling.master)
    # the master tile's own observations are the photo itself, seen from its own pixels
    assert np.array_equal(stack.values[tiling.master], capture.flash[rows, cols])
    assert np.array_equal(stack.points[tiling.master], points[rows, cols])
    # every observation comes from its tile
    src_r = tiling.origins[:, 0, None, None] + matches.rows
    assert np.all((src_r >= tiling.origins[:, 0, None, None]) & (src_r < tiling.origins[:, 0, None, None] + TILE))
    assert 0.5 < stack.weights.mean() <= 1.0


def test_clipped_observations_are_unusable(capture, guide_descriptors):
    d, _ = guide_descriptors
    tiling = plan_tiles(capture.flash.shape[:2], tile=TILE)
    flash = capture.flash.copy()
    flash[90:100, 120:130] = 1.0
    stack, _ = forward_transport(flash, d, tiling, capture.camera.surface_points(), rng=0)
    assert np.all(stack.weights[np.any(stack.values >= 0.98, axis=-1)] == 0)


def test_binned_stack():
    values = np.arange(2 * 4 * 4 * 3, dtype=np.float32).reshape(2, 4, 4, 3)
    weights = np.ones((2, 4, 4), np.float32)
    weights[0, 0, 1] = 0
    stack = Stack(values, values.copy(), weights)
    small = stack.binned(2)
    assert small.values.shape == (2, 2, 2, 3)
    assert np.allclose(small.values[0, 0, 0], values[0, :2, :2].mean(axis=(0, 1)))
    assert small.weights[0, 0, 0] == 0 and small.weights[0, 1, 1] == 1
    assert stack.binned(1) is stack
