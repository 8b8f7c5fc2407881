"""Step 5: the screened Poisson solve, the transport-map filter and the reverse transport."""

import numpy as np
import pytest

from conftest import periodic_image
from server.material import SVBRDF
from server.synth import MATERIALS
from server.twoshot.reverse import (channels_to_svbrdf, coherence_filter, colour_consistency, reverse_transport,
                                    screened_poisson, stationarise, tile_channels)
from server.twoshot.tiling import plan_tiles
from server.twoshot.transport import brief_descriptors


def test_poisson_reproduces_consistent_values_and_gradients():
    rng = np.random.default_rng(0)
    u = rng.random((30, 40, 2))
    gr, gc = np.diff(u, axis=0, append=0), np.diff(u, axis=1, append=0)
    assert np.allclose(screened_poisson(u, gr, gc, screen=0.05), u)


def test_poisson_hides_a_seam_the_gradients_do_not_have():
    rows, cols = 40, 60
    ramp = np.tile(np.linspace(0, 1, cols), (rows, 1))[..., None]
    values = ramp.copy()
    values[:, 30:] += 0.5                                  # a copying seam: a jump the texture does not have
    gr, gc = np.zeros_like(ramp), np.diff(ramp, axis=1, append=0)
    fused = screened_poisson(values, gr, gc, screen=0.01)
    jump = fused[:, 30, 0] - fused[:, 29, 0]
    assert np.all(np.abs(jump - gc[:, 29, 0]) < 0.06 * 0.5)   # across the seam: the gradient, not the jump
    assert abs(fused.mean() - values.mean()) < 1e-6        # the values still anchor the level
    with pytest.raises(ValueError, match="screen"):
        screened_poisson(values, gr, gc, screen=0)
    with pytest.raises(ValueError, match="one shape"):
        screened_poisson(values, gr[:-1], gc)


def test_coherence_filter_removes_strays_it_can_afford():
    image = np.roll(periodic_image((64, 64), 16), 3, axis=1)
    d = brief_descriptors(image, patch_size=7)
    window = (16, 16)
    rows, cols = np.mgrid[0:64, 0:64]
    true_r, true_c = rows % 16, (cols - 3) % 16           # matches into the window at (0, 3)
    mr, mc = true_r.copy(), true_c.copy()
    mr[20, 20], mc[20, 20] = 5, 9                          # a stray match
    flat = d.reshape(-1, 4)
    cost = np.bitwise_count(flat[(mr) * 64 + (mc + 3)] ^ d).sum(-1)
    fr, fc, fcost = coherence_filter(mr, mc, cost, d, d, (0, 3), window, slack=300, passes=1)
    assert (fr[20, 20], fc[20, 20]) == (true_r[20, 20], true_c[20, 20])
    # outvoted but right: a true match whose whole neighbourhood went astray keeps its match
    mr, mc = true_r.copy(), true_c.copy()
    block = (slice(39, 42), slice(39, 42))
    mr[block], mc[block] = true_r[block] + 5, true_c[block] + 2
    mr[40, 40], mc[40, 40] = true_r[40, 40], true_c[40, 40]
    cost = np.bitwise_count(flat[mr * 64 + (mc + 3)] ^ d).sum(-1)
    kept_r, kept_c, _ = coherence_filter(mr, mc, cost, d, d, (0, 3), window, slack=0, passes=1)
    assert (kept_r[40, 40], kept_c[40, 40]) == (true_r[40, 40], true_c[40, 40])
    with pytest.raises(ValueError, match="slack"):
        coherence_filter(mr, mc, cost, d, d, (0, 3), window, slack=-1)


def test_stationarise_removes_the_tile_scale_only():
    rows, cols = np.mgrid[0:64, 0:64]
    fine = 0.1 * np.sin(rows * 2.0) * np.cos(cols * 2.0)
    channels = np.zeros((64, 64, 9))
    channels[..., 0:6] = 0.3 * (1 + 0.5 * cols / 63)[..., None] * (1 + fine)[..., None]   # albedo with a ramp
    channels[..., 7] = 0.2 + 0.003 * rows + fine                                         # a tilt plus detail
    out = stationarise(channels, 12.0)
    inner = (slice(16, 48), slice(16, 48))
    assert np.abs(np.polyfit(np.arange(32), out[inner][16, :, 0], 1)[0]) < 0.2 * 0.15 / 63 * 32
    assert np.corrcoef(out[inner][..., 7].ravel(), fine[inner].ravel())[0, 1] > 0.9
    assert out[..., 0].mean() == pytest.approx(channels[..., 0].mean(), rel=0.02)


def test_channels_round_trip():
    rng = np.random.default_rng(0)
    normal = rng.normal([0, 0, 1], 0.2, (16, 16, 3))
    maps = SVBRDF(rng.random((16, 16, 3)), rng.random((16, 16, 3)), rng.random((16, 16)),
                  normal / np.linalg.norm(normal, axis=-1, keepdims=True), rng.random((16, 16)),
                  rng.uniform(-1.5, 1.5, (16, 16)))
    back = channels_to_svbrdf(tile_channels(maps))
    assert back.is_anisotropic
    assert np.allclose(back.normal, maps.normal, atol=1e-5) and np.allclose(back.diffuse, maps.diffuse)
    assert np.allclose(back.anisotropy, maps.anisotropy, atol=1e-5)
    assert np.allclose(back.anisotropy_rotation, maps.anisotropy_rotation, atol=1e-5)
    assert not channels_to_svbrdf(tile_channels(SVBRDF.constant((4, 4)))).is_anisotropic


def test_reverse_transport_copies_a_periodic_tile_everywhere():
    period = 32
    image = periodic_image((96, 128), period, seed=4)
    d = brief_descriptors(image, patch_size=9)
    tiling = plan_tiles(image.shape, tile=period)
    tile = MATERIALS["bumpy_plastic"]((period, period), rng=2, feature_px=5.0)
    back = reverse_transport(tile, d, tiling, iterations=4, rng=0, screen=0.05, margin=0)
    assert back.svbrdf.shape == image.shape
    r0, c0 = tiling.master_origin
    rows, cols = np.mgrid[0:96, 0:128]
    expected = tile.diffuse[(rows - r0) % period, (cols - c0) % period]
    inner = (slice(8, -8), slice(8, -8))
    assert np.abs(back.svbrdf.diffuse - expected)[inner].mean() < 0.1 * expected.mean()
    assert np.mean((back.rows == (rows - r0) % period) & (back.cols == (cols - c0) % period)) > 0.9
    assert back.match_confidence.min() >= 0 and np.median(back.match_confidence) == 1
    inner = reverse_transport(tile, d, tiling, iterations=4, rng=0, margin=3)
    assert inner.rows.min() >= 3 and inner.cols.max() <= period - 4      # the tile's border is never copied
    with pytest.raises(ValueError, match="tile maps"):
        reverse_transport(tile.crop(slice(0, 8), slice(0, 8)), d, tiling)
    with pytest.raises(ValueError, match="margin"):
        reverse_transport(tile, d, tiling, margin=8)


def test_colour_consistency_marks_colours_the_master_lacks():
    tiling = plan_tiles((64, 128), tile=32)
    guide = np.full((64, 128, 3), (0.3, 0.2, 0.1), np.float32)
    guide *= np.linspace(0.6, 1.0, 128)[None, :, None]       # brightness fall-off does not matter
    guide[:, 100:] = (0.1, 0.2, 0.3)                           # another colour at the right
    rows, cols = np.zeros((64, 128), int), np.zeros((64, 128), int)
    c = colour_consistency(guide, rows, cols, tiling, sigma=2.0)
    assert c.shape == (64, 128) and c.dtype == np.float32
    assert c[:, :90].min() > 0.99 and c[:, 106:].max() < 0.01

