import time

import cv2
import numpy as np
import pytest

from server.capture import AlignmentError, Photo, align_pair, load_photo
from server.material import Camera
from server.synth import standard_benchmark_set, synth_capture

SHAPE = (120, 160)
METAL_SHAPE = (192, 256)
METALS = {"metal_aluminium": 0.0, "metal_gold_diagonal": 35.0}
"""The benchmark's brushed metals and their brushing directions (degrees)."""


def max_point_error(h_found, h_true, shape):
    """Largest distance (pixels) between where two homographies send a 6 x 6 grid of no-flash points."""
    cols, rows = np.meshgrid(np.linspace(0, shape[1] - 1, 6), np.linspace(0, shape[0] - 1, 6))
    points = np.stack([cols.ravel(), rows.ravel()], -1).reshape(-1, 1, 2)
    return float(np.linalg.norm(cv2.perspectiveTransform(points, h_found) - cv2.perspectiveTransform(points, h_true),
                                axis=-1).max())


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("options", [{}, {"detector": "orb"}, {"strategy": "blocks"}, {"refine": False}],
                         ids=["sift", "orb", "blocks", "no-ecc"])
def test_recovers_known_homography(synth, seed, options):
    h_true = synth.similarity(SHAPE, shift=(14.0, -9.0), angle_deg=2.0, scale=1.02)
    flash, noflash = synth.flash_pair(SHAPE, h_true, seed=seed)
    alignment = align_pair(flash, noflash, **options)
    assert max_point_error(alignment.homography, h_true, SHAPE) < 0.5
    assert alignment.homography[2, 2] == 1.0
    assert alignment.correlation > 0.8
    assert alignment.residual_px < 1.0 and alignment.n_inliers >= 10
    assert alignment.method.startswith("blocks" if options.get("strategy") == "blocks" else "features")
    assert alignment.refined == (options.get("refine", True) and alignment.method.endswith("+ecc"))
    assert alignment.streak_deg is None


def test_larger_motion(synth):
    shape = (160, 200)
    h_true = synth.similarity(shape, shift=(-20.0, 16.0), angle_deg=-3.0, scale=0.97)
    flash, noflash = synth.flash_pair(shape, h_true, seed=3)
    assert max_point_error(align_pair(flash, noflash).homography, h_true, shape) < 0.5


def test_warped_image_and_mask(synth):
    h_true = synth.similarity(SHAPE)
    flash, noflash = synth.flash_pair(SHAPE, h_true, seed=4)
    alignment = align_pair(Photo.from_array(flash), Photo.from_array(noflash))
    expected = cv2.warpPerspective(noflash, h_true, SHAPE[::-1], flags=cv2.INTER_LINEAR)
    assert alignment.warped.shape == flash.shape and alignment.warped.dtype == np.float32
    assert alignment.mask.shape == SHAPE and alignment.mask.dtype == bool
    assert 0.8 < alignment.overlap == alignment.mask.mean() < 1.0
    inside = cv2.erode(alignment.mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert np.abs(alignment.warped - expected)[inside].mean() < 0.003
    ok = np.ones(SHAPE, np.float32)
    assert alignment.mask.sum() <= (cv2.warpPerspective(ok, h_true, SHAPE[::-1]) > 0.5).sum()


def test_pair_of_different_sizes(synth):
    shape = (160, 200)
    h_true = synth.similarity(shape)
    flash, noflash = synth.flash_pair(shape, h_true, seed=5)
    half = cv2.resize(noflash, (100, 80), interpolation=cv2.INTER_AREA)
    to_half = np.array([[0.5, 0, -0.25], [0, 0.5, -0.25], [0, 0, 1.0]])  # pixel centres of a 2x reduction
    alignment = align_pair(flash, half)
    assert max_point_error(alignment.homography, h_true @ np.linalg.inv(to_half), (80, 100)) < 0.5
    assert alignment.warped.shape == flash.shape


@pytest.mark.parametrize("strategy", ["auto", "features", "blocks"])
def test_unrelated_photos_fail(synth, strategy):
    flash, _ = synth.flash_pair(SHAPE, np.eye(3), seed=6)
    other, _ = synth.flash_pair(SHAPE, np.eye(3), seed=7)
    with pytest.raises(AlignmentError, match="do not show the same spot.*Hold the phone still") as info:
        align_pair(flash, other, strategy=strategy)
    assert info.value.code == "not_aligned"


def test_flipped_photo_fails(synth):
    flash, noflash = synth.flash_pair(SHAPE, np.eye(3), seed=8)
    with pytest.raises(AlignmentError):
        align_pair(flash, np.ascontiguousarray(noflash[::-1, ::-1]), strategy="blocks")


def test_featureless_photos_fail():
    flat = np.full((64, 64, 3), 0.3, np.float32)
    with pytest.raises(AlignmentError):
        align_pair(flat, flat)


@pytest.mark.parametrize("options, name", [
    ({"detector": "akaze"}, "detector"), ({"ratio": 1.5}, "ratio"), ({"ransac_px": 0}, "ransac_px"),
    ({"feature_side": 10}, "feature_side"), ({"min_inliers": 2}, "min_inliers"), ({"min_overlap": 2}, "min_overlap"),
    ({"strategy": "magic"}, "strategy"), ({"ecc_iterations": 0}, "ecc_iterations"),
])
def test_arguments_checked(synth, options, name):
    flash, noflash = synth.flash_pair(SHAPE, np.eye(3))
    with pytest.raises(ValueError, match=name):
        align_pair(flash, noflash, **options)


def test_inputs_checked():
    with pytest.raises(ValueError, match="noflash"):
        align_pair(np.zeros((32, 32, 3), np.float32), np.zeros((32, 32), np.float32))
    with pytest.raises(ValueError, match="flash"):
        align_pair(np.zeros((32, 32, 3), np.uint8), np.zeros((32, 32, 3), np.float32))


def metal_capture(name, cols=METAL_SHAPE[1]):
    """The benchmark's brushed metal ``name`` at 192 rows (texture scaled as the benchmark does), ``cols`` wide."""
    case = {c.name: c for c in standard_benchmark_set(METAL_SHAPE)}[name]
    shape = (METAL_SHAPE[0], cols)
    material = case.material_fn(shape, rng=case.seed, **case.params)
    return synth_capture(material, camera=Camera.from_focal_35mm(cols, shape[0]), rng=case.seed, n_heldout=0)


@pytest.fixture(scope="module")
def metals():
    return {name: metal_capture(name) for name in METALS}


@pytest.mark.parametrize("name", METALS)
def test_brushed_metal_aligns_across_streaks(metals, name):
    # streaks under the flash, an even grey guide: the ordinary structure images do not correlate
    capture = metals[name]
    alignment = align_pair(capture.flash, capture.noflash)
    truth = np.linalg.inv(capture.homography)  # synth_capture's homography maps flash to no-flash pixels
    assert max_point_error(alignment.homography, truth, METAL_SHAPE) < 2.0  # the identity: 2.8 and 3.9
    assert alignment.streak_deg is not None and 0 <= alignment.streak_deg < 180
    assert abs((alignment.streak_deg - METALS[name] + 90) % 180 - 90) < 3
    assert alignment.correlation > 0.15 and alignment.overlap > 0.9
    np.testing.assert_allclose(alignment.homography[2], [0, 0, 1])  # a similarity, not a homography


def test_brushed_metal_pairs_that_do_not_match_fail(metals):
    flash = metals["metal_aluminium"].flash
    wide = metal_capture("metal_aluminium", cols=2 * METAL_SHAPE[1])
    cols = METAL_SHAPE[1]
    bad = {
        "another spot": (wide.flash[:, :cols], wide.noflash[:, cols:]),
        "another metal": (flash, metals["metal_gold_diagonal"].noflash),
        "turned guide": (flash, np.ascontiguousarray(metals["metal_aluminium"].noflash[::-1, ::-1])),
        "featureless guide": (flash, np.full_like(flash, 0.2)),
    }
    for case, (a, b) in bad.items():
        with pytest.raises(AlignmentError, match="do not show the same spot") as info:
            align_pair(a, b)
        assert info.value.code == "not_aligned", case
    assert align_pair(wide.flash[:, :cols], wide.noflash[:, :cols]).streak_deg is not None  # same spot: aligns


def test_real_towel_pair_aligns(real_data):
    folder = real_data / "flash_pair_towel"
    flash, noflash = load_photo(folder / "point.jpg"), load_photo(folder / "ambient.jpg")
    start = time.perf_counter()
    alignment = align_pair(flash, noflash)
    seconds = time.perf_counter() - start
    print(f"\ntowel: method={alignment.method} matches={alignment.n_matches} inliers={alignment.n_inliers} "
          f"residual={alignment.residual_px:.2f}px correlation={alignment.correlation:.3f} "
          f"overlap={alignment.overlap:.3f} time={seconds:.2f}s\nH={np.array2string(alignment.homography, precision=4)}")
    assert alignment.correlation > 0.25
    assert alignment.residual_px < 3.0
    assert alignment.overlap > 0.95
    # The two shots were taken from the same position: the mapping is close to identity.
    assert max_point_error(alignment.homography, np.eye(3), flash.linear.shape[:2]) < 20
