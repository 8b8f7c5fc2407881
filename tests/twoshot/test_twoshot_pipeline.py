"""The whole method on small synthetic captures: result, report, and the bad inputs of the issue."""

import json

import numpy as np
import pytest

from conftest import FAST, SHAPE, TILE, make_capture
from server import metrics
from server.capture import AlignmentError, Capture, CaptureError, Photo
from server.material import SVBRDF, Camera
from server.synth import MATERIALS, standard_benchmark_set, synth_capture
from server.twoshot import DEFAULTS, NoHighlight, TooFewTiles, fit


def test_result_is_full_size_aligned_and_plausible(capture, run):
    result, _ = run
    maps = result.svbrdf
    assert maps.shape == SHAPE and maps.is_anisotropic and maps.model == "ggx"
    assert maps.metadata["albedo_scale"]["calibrated"] is False
    errors = metrics.map_errors(maps, capture.material)
    assert errors["normal_angle_mean_deg"] < 15
    assert errors["diffuse_rmse_scaled"] < 0.08
    assert errors["roughness_mae"] < 0.2
    # better than the no-flash photo taken for the albedo: the maps line up with the texture
    guide_corr = np.corrcoef(maps.diffuse[..., 1].ravel(), capture.material.diffuse[..., 1].ravel())[0, 1]
    assert guide_corr > 0.5


def test_extras_and_report(run):
    result, stages = run
    confidence = result.extra_images["confidence"]
    assert confidence.shape == SHAPE and 0 <= confidence.min() and confidence.max() <= 1
    tile = result.extra_results["master_tile"]
    assert isinstance(tile, SVBRDF) and tile.shape == (TILE, TILE)
    info = result.info
    json.dumps(info)                                        # goes into the manifest as is
    assert set(info["timings"]) == {f"{s}_s" for s in ("align", "transport", "initial_fit", "refine",
                                                       "final_fit", "reverse", "photometric", "output")}
    assert info["alignment"]["residual_px"] < 2 and info["tiling"]["n_tiles"] == 12
    assert info["alignment"]["streak_deg"] is None
    assert info["initial_fit"]["iterations"] >= 1 and info["final_fit"]["cost_end"] > 0
    assert 0 < info["transport"]["match_quality_vs_brute_force"]["exact_fraction"] <= 1
    assert info["settings"]["tile_px"] == TILE and info["warnings"] == []
    assert info["tile_choice"]["tile_px"] == TILE and info["photometric"]["resolution"] == list(SHAPE)
    assert set(info["flash"]) >= {"light_position", "offset"}
    fractions = [f for _, f in stages]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert [s for s, _ in stages][0] == "align"


def test_pair_of_different_scenes_is_refused(capture):
    other = make_capture("ceramic_tiles", seed=2)
    with pytest.raises(AlignmentError, match="do not show the same spot"):
        fit(Capture(Photo.from_array(capture.flash), Photo.from_array(other.noflash), camera=capture.camera), **FAST)


def test_pair_that_cannot_be_aligned_is_refused():
    # the same material, but the no-flash photo shows another spot of it
    wide = MATERIALS["leather"]((SHAPE[0], 2 * SHAPE[1]), rng=1, feature_px=12.0)
    shot = synth_capture(wide, camera=Camera.from_focal_35mm(2 * SHAPE[1], SHAPE[0]), rng=1, n_heldout=0)
    camera = Camera.from_focal_35mm(SHAPE[1], SHAPE[0])
    with pytest.raises(AlignmentError) as info:
        fit(Capture(Photo.from_array(shot.flash[:, :SHAPE[1]]), Photo.from_array(shot.noflash[:, SHAPE[1]:]),
            camera=camera), **FAST)
    assert info.value.code == "not_aligned"


def test_brushed_metal_is_aligned_across_its_streaks_and_fitted():
    # the guide is an even grey, the flash photo streaks along the brushing: server.capture aligns the pair
    # on the scratches both show (the benchmark's gold, brushed at 35 degrees, texture scaled to 192 rows)
    case = {c.name: c for c in standard_benchmark_set(SHAPE)}["metal_gold_diagonal"]
    capture = make_capture("brushed_metal", seed=case.seed, **case.params)
    result = fit(Capture(Photo.from_array(capture.flash), Photo.from_array(capture.noflash), camera=capture.camera), **FAST)
    alignment = result.info["alignment"]
    assert abs(alignment["streak_deg"] - 35.0) < 3 and alignment["residual_px"] < 1
    maps = result.svbrdf
    assert maps.specular.mean() > 10 * maps.diffuse.mean()                     # a metal
    errors = metrics.map_errors(maps, capture.material)
    assert errors["anisotropy_direction_mean_deg"] < 10 and errors["normal_angle_mean_deg"] < 8
    assert errors["roughness_mae"] < 0.1
    # its residual diffuse is left free by the photos, but that does not make the whole result a guess
    assert np.median(result.extra_images["confidence"]) > 0.5


def test_photo_without_flash_light_is_refused(capture):
    fake = Photo.from_array(np.clip(capture.noflash * 1.7, 0, 1))
    with pytest.raises(NoHighlight, match="no light from the flash"):
        fit(Capture(fake, Photo.from_array(capture.noflash), camera=capture.camera), **FAST)


def test_non_stationary_photo_warns_and_still_delivers():
    left = MATERIALS["leather"](SHAPE, rng=1, feature_px=12.0)
    right = MATERIALS["leather"](SHAPE, rng=2, feature_px=12.0, color=(0.05, 0.2, 0.3))
    half = SHAPE[1] // 2
    mixed = SVBRDF(**{k: np.concatenate([getattr(left, k)[:, :half], getattr(right, k)[:, half:]], axis=1)
                      for k in ("diffuse", "specular", "roughness", "normal")})
    shot = synth_capture(mixed, camera=Camera.from_focal_35mm(SHAPE[1], SHAPE[0]), rng=3, n_heldout=0)
    result = fit(Capture(Photo.from_array(shot.flash), Photo.from_array(shot.noflash), camera=shot.camera),
                 **dict(FAST, initial_iterations=2, final_iterations=1, refine=False))
    assert result.svbrdf.shape == SHAPE
    (warning,) = result.info["warnings"]
    assert warning["code"] == "not_stationary" and warning["severity"] == "warning"
    assert 0.2 < warning["value"] < 0.8
    assert result.info["tiling"]["master_origin"][1] + TILE <= half        # the master is in the left half
    confidence = result.extra_images["confidence"]
    assert confidence[:, half + 8:].mean() < 0.25 * confidence[:, :half - 8].mean()   # the guess is marked
    # the warning and the viewer's tint agree: the unlike half is below the guess level, and the
    # warning gives the share the tint covers (the same measure and level as info["confidence"])
    info = result.info["confidence"]
    assert np.all(confidence[:, half + 16:] < info["guess_level"])
    assert info["guess_fraction"] >= warning["value"] - 0.05
    assert f"a guess over {info['guess_fraction']:.0%} of it" in warning["message"]


def test_too_small_for_the_tiles(photos, capture):
    with pytest.raises(TooFewTiles, match="Only 2 tiles"):
        fit(Capture(*photos, camera=capture.camera), tile_px=64, working_side=128)


@pytest.mark.parametrize("options, word", [({"tile": 64}, "unknown option .tile."), ({"tile_px": 8}, "tile_px"),
                                           ({"tile_px": 0}, "tile_px"), ({"priors": -1.0}, "priors"), ({"model": "phong"}, "model"),
                                           ({"screen": 0.0}, "screen")])
def test_bad_options(photos, capture, options, word):
    with pytest.raises(ValueError, match=word) as info:
        fit(Capture(*photos, camera=capture.camera), **options)
    assert not isinstance(info.value, CaptureError)


def test_bad_arguments(photos, capture):
    with pytest.raises(ValueError, match="Photo"):
        fit(Capture(capture.flash, photos[1], camera=capture.camera))
    with pytest.raises(ValueError, match="camera"):
        fit(Capture(*photos, camera=Camera.from_focal_35mm(100, 100)))
    assert DEFAULTS["tile_px"] is None and DEFAULTS["model"] == "ggx" and DEFAULTS["anisotropic"]


def test_model_a_is_selectable(photos, capture):
    result = fit(Capture(*photos, camera=capture.camera), model="model_a", model_a_exponent=1.5,
                 **dict(FAST, initial_iterations=2, final_iterations=1, refine=False))
    assert result.svbrdf.model == "model_a" and result.svbrdf.metadata["model_a_exponent"] == 1.5
