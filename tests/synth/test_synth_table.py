"""A sample lying on a table (server.synth.table)."""

import numpy as np
import pytest

from server.synth import MATERIALS, on_table, sample_window


def test_the_sample_sits_in_the_middle_of_a_matte_table():
    sample = MATERIALS["brushed_metal"]((64, 64), rng=1, feature_px=12.0)
    scene = on_table(sample, scale=3, rng=2)
    window = sample_window(scene.shape, 64)
    assert scene.shape == (192, 192) and scene.is_anisotropic
    assert np.array_equal(scene.diffuse[window], sample.diffuse)
    assert np.array_equal(scene.anisotropy[window], sample.anisotropy)
    table = np.ones(scene.shape, bool)
    table[window] = False
    assert np.allclose(scene.specular[table], 0.04) and np.allclose(scene.roughness[table], 0.7)
    assert np.allclose(scene.normal[table], [0, 0, 1]) and np.all(scene.anisotropy[table] == 0)
    assert scene.diffuse[table].std() > 0.02                  # textured: something to register on
    assert scene.metadata["table_scale"] == 3 and scene.metadata["family"] == "brushed_metal"


def test_on_table_is_seeded_and_checks_its_input():
    sample = MATERIALS["paint"]((16, 16), rng=0)
    assert np.array_equal(on_table(sample, rng=5).diffuse, on_table(sample, rng=5).diffuse)
    with pytest.raises(ValueError, match="square"):
        on_table(MATERIALS["paint"]((16, 24), rng=0))
    with pytest.raises(ValueError, match="scale"):
        on_table(sample, scale=0)
