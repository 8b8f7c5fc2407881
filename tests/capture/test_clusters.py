"""Colour clusters of an albedo image, and the metalness rule the methods share."""

import numpy as np
import pytest

from server.capture import colour_clusters, is_metal


def _mosaic(rng, shares=(0.5, 0.3, 0.2), colours=((0.05, 0.30, 0.28), (0.60, 0.60, 0.58), (0.01, 0.007, 0.003)),
            noise=0.05):
    labels = rng.choice(len(shares), size=(60, 80), p=shares)
    image = np.asarray(colours)[labels] * np.exp(noise * rng.standard_normal((60, 80, 1)))
    return image, labels


def test_three_materials_are_three_clusters_in_their_shares():
    image, labels = _mosaic(np.random.default_rng(0))
    clusters = colour_clusters(image)
    assert len(clusters.shares) == 3
    truth = np.bincount(labels.ravel()) / labels.size
    np.testing.assert_allclose(np.sort(clusters.shares), np.sort(truth), atol=0.01)
    assert np.all(np.bincount(clusters.assign(image).ravel(), minlength=3) > 0)


def test_one_material_with_shading_stays_one_cluster():
    rng = np.random.default_rng(1)
    shading = np.exp(0.25 * rng.standard_normal((60, 80, 1)))           # bumps and fall-off: brightness only
    clusters = colour_clusters(np.array([0.45, 0.045, 0.027]) * shading)
    assert len(clusters.shares) == 1


def test_valid_mask_and_shares_of():
    image, labels = _mosaic(np.random.default_rng(2))
    valid = labels != 2
    clusters = colour_clusters(image, valid)
    assert len(clusters.shares) == 2
    np.testing.assert_allclose(clusters.shares_of(image, valid).sum(), 1.0)
    assert {"rgb", "share"} <= set(clusters.as_dict()[0])


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        colour_clusters(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="valid must have"):
        colour_clusters(np.zeros((8, 8, 3)), np.ones((4, 4), bool))
    with pytest.raises(ValueError, match="at least 16"):
        colour_clusters(np.zeros((8, 8, 3)), np.zeros((8, 8), bool))


def test_is_metal():
    assert is_metal((0.01, 0.007, 0.003), (1.0, 0.71, 0.29))
    assert not is_metal((0.05, 0.30, 0.28), (0.04, 0.04, 0.04))
    assert not is_metal((0.02, 0.02, 0.02), (0.04, 0.04, 0.04))       # black glass: F0 over its albedo, still a dielectric
