"""Step 3: histogram matching and seeded Heeger-Bergen synthesis on a steerable pyramid."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from server.twoshot.refine import heeger_bergen, layout_points, match_histogram, refine_stack, refined_stack
from server.twoshot.tiling import plan_tiles


def texture(seed, shape=(64, 64), sigma=1.5):
    """Smooth periodic noise of unit standard deviation."""
    rng = np.random.default_rng(seed)
    noise = gaussian_filter(rng.standard_normal(shape), sigma, mode="wrap")
    return noise / noise.std()


def test_match_histogram_is_a_monotone_permutation():
    rng = np.random.default_rng(0)
    image, reference = rng.random((20, 30)), rng.exponential(size=(20, 30))
    out = match_histogram(image, reference)
    assert np.array_equal(np.sort(out.ravel()), np.sort(reference.ravel()))
    assert np.array_equal(np.argsort(out.ravel()), np.argsort(image.ravel()))
    small = match_histogram(image, reference[:10])
    assert small.shape == image.shape and small.min() == reference[:10].min()


def test_seeded_synthesis_keeps_the_seed_structure_and_takes_the_exemplar_detail():
    structure, elsewhere = texture(1, sigma=3.0), texture(2, sigma=3.0)
    seed = 0.3 * structure                                # a washed-out fit: the structure, no detail
    exemplar = elsewhere + 0.5 * texture(3, sigma=0.7)    # another place of the material: crisp
    out = heeger_bergen(seed, exemplar, iterations=3)
    assert out.shape == seed.shape
    assert np.allclose(np.sort(out.ravel()), np.sort(exemplar.ravel()))     # the exemplar's histogram
    assert np.corrcoef(out.ravel(), structure.ravel())[0, 1] > 0.7           # the seed's structure
    assert abs(np.corrcoef(out.ravel(), elsewhere.ravel())[0, 1]) < 0.2
    high = lambda a: a - gaussian_filter(a, 2.0, mode="wrap")
    assert high(out).std() > 2 * high(seed).std()                             # sharper than the seed


def test_synthesis_from_the_exemplar_itself_is_nearly_the_exemplar():
    exemplar = texture(3)
    out = heeger_bergen(exemplar, exemplar, iterations=2)
    assert np.abs(out - exemplar).max() < 0.1 * exemplar.std()


def test_refine_stack_works_per_tile_in_colour():
    relit = np.stack([np.stack([0.2 + 0.05 * texture(10 + t), 0.3 + 0.05 * texture(20 + t),
                                0.1 + 0.02 * texture(30 + t)], axis=-1) for t in range(2)])
    exemplars = np.stack([np.stack([0.2 + 0.1 * texture(40 + t), 0.3 + 0.1 * texture(50 + t),
                                    0.1 + 0.05 * texture(60 + t)], axis=-1) for t in range(2)])
    out = refine_stack(relit, exemplars, iterations=2)
    assert out.shape == relit.shape and out.dtype == np.float32
    assert np.allclose(out.mean(axis=(1, 2)), exemplars.mean(axis=(1, 2)), atol=0.01)
    assert np.allclose(out.std(axis=(1, 2)), exemplars.std(axis=(1, 2)), rtol=0.2)
    with pytest.raises(ValueError, match="relit and exemplars"):
        refine_stack(relit, exemplars[:1])
    with pytest.raises(ValueError, match="seed and exemplar"):
        heeger_bergen(np.zeros((8, 8)), np.zeros((8, 9)))


def test_refined_stack_sits_at_the_tiles_own_pixels(capture):
    tiling = plan_tiles(capture.flash.shape[:2], tile=64)
    points = capture.camera.surface_points()
    layout = layout_points(points, tiling)
    assert np.array_equal(layout[5], points[tiling.window(5)])
    values = np.full(layout.shape, 0.5, np.float32)
    values[0, 0, 0] = 0.99
    stack = refined_stack(values, layout)
    assert stack.weights[0, 0, 0] == 0 and stack.weights.sum() == stack.weights.size - 1
