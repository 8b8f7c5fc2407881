"""Stage 5 of :func:`server.capture.align_pair`: the motion prior on periodic, polarity-swapping patterns (issue #12)."""

import functools

import cv2
import numpy as np
import pytest

from server.capture import AlignmentError, align_pair
from server.synth import standard_benchmark_set, synth_capture

SIZE = (384, 512)
MOSAICS = ("mosaic_gold_scales", "mosaic_glass_squares")


def mean_corner_error(h_found, h_true, shape):
    """Mean distance (pixels) between where two homographies send the four image corners."""
    rows, cols = shape
    corners = np.float64([[0, 0], [cols - 1, 0], [cols - 1, rows - 1], [0, rows - 1]]).reshape(-1, 1, 2)
    moved = cv2.perspectiveTransform(corners, h_found) - cv2.perspectiveTransform(corners, h_true)
    return float(np.linalg.norm(moved, axis=-1).mean())


@functools.cache
def benchmark_capture(name, seed):
    """The benchmark's ``name`` at 384 x 512, a degraded capture of seed ``seed`` (cached: rendering takes seconds)."""
    case = {c.name: c for c in standard_benchmark_set(SIZE)}[name]
    material = case.material_fn(SIZE, rng=case.seed, **case.params)
    return synth_capture(material, rng=seed, degrade=True)


@pytest.mark.parametrize("name, seed", [(MOSAICS[0], 1), (MOSAICS[0], 2), (MOSAICS[1], 1)])
def test_periodic_mosaic_aligns_near_identity(name, seed):
    # gold foil bright in the guide, dark under the flash; teal the other way round; period 1/4 of the frame
    capture = benchmark_capture(name, seed)
    alignment = align_pair(capture.flash, capture.noflash)
    truth = np.linalg.inv(capture.homography)  # synth_capture's homography maps flash to no-flash pixels
    assert mean_corner_error(alignment.homography, truth, SIZE) < 2.0  # before stage 5: 43 px on the gold scales
    assert alignment.correlation > 0.25 and alignment.overlap > 0.9
    assert alignment.residual_px < 2.0


def test_gold_scales_take_the_near_identity_candidate():
    capture = benchmark_capture("mosaic_gold_scales", 1)
    alignment = align_pair(capture.flash, capture.noflash)
    assert alignment.method == "prior+ecc"
    assert alignment.correlation > 0.5  # the edge structure's; the ordinary structure correlates at -0.13 there
    assert alignment.n_inliers >= 10 and alignment.n_matches >= alignment.n_inliers


def test_single_stage_strategy_skips_the_prior():
    capture = benchmark_capture("mosaic_gold_scales", 1)
    assert align_pair(capture.flash, capture.noflash, strategy="blocks").method.startswith("blocks")


@pytest.mark.parametrize("seed", [0, 3])
def test_large_motion_of_a_non_periodic_texture_is_still_found(synth, seed):
    shape = (192, 256)
    h_true = synth.similarity(shape, shift=(0.1 * shape[1], -0.1 * shape[0]), angle_deg=3.0, scale=0.98)
    flash, noflash = synth.flash_pair(shape, h_true, seed=seed, margin=64)
    alignment = align_pair(flash, noflash)
    assert mean_corner_error(alignment.homography, h_true, shape) < 0.5
    assert alignment.method.startswith("features")


def test_unrelated_photos_still_fail_with_the_prior(synth):
    flash, _ = synth.flash_pair((120, 160), np.eye(3), seed=11)
    other, _ = synth.flash_pair((120, 160), np.eye(3), seed=12)
    with pytest.raises(AlignmentError, match="do not show the same spot"):
        align_pair(flash, other)
