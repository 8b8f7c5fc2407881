"""The one-shot fit end to end on small synthetic photos with a tiny random-weight descriptor."""

import numpy as np
import pytest

from server.capture import Capture, Photo
from server.material import SVBRDF
from server.oneshot import DEFAULTS, PRESETS, fit
from server.oneshot import _fit, method
from server.oneshot._problem import build_problem


def _capture(photo, camera):
    """The Capture a photo method gets: one flash photo (an array or a Photo) and its camera."""
    return Capture(photo if isinstance(photo, Photo) else Photo.from_array(photo), camera=camera)


SMALL = {"tile": 32, "n_tiles": 5, "levels": 1, "iterations": 4, "working_side": 96}


@pytest.fixture
def small(tiny_models):
    """Options of a fast fit on the tiny network."""
    return dict(SMALL, model_dir=tiny_models)


@pytest.mark.parametrize("preconditioner, descriptor", [("fourier", "gram"), ("none", "gram"), ("pyramid", "gram"),
                                                        ("fourier", "spectrum")])
def test_objective_gradient_matches_finite_differences(synthetic_capture, tiny_models, preconditioner, descriptor):
    photo, camera, _ = synthetic_capture
    settings = method._check_options(dict(SMALL, preconditioner=preconditioner, descriptor=descriptor, prior_weight=0.5))
    extra = {"model_dir": tiny_models}
    problem = build_problem(photo, camera, tile=32, n_tiles=4, spacing=0.75, working_side=96, model="ggx",
                            highlight="fit")
    level = _fit._make_level(problem, 1, settings, extra)
    objective = _fit.Objective(level, problem, model="ggx", prior_weight=0.5, colour_weight=0.5)
    x = _fit._start(level, problem, np.random.default_rng(0), 0.5)
    value, grad = objective(x)
    v = np.random.default_rng(1).standard_normal(x.shape)
    eps = 1e-3 / np.linalg.norm(v) * np.sqrt(v.size)
    numeric = (objective(x + eps * v)[0] - objective(x - eps * v)[0]) / (2 * eps)
    assert float(grad @ v) == pytest.approx(numeric, rel=2e-2)
    assert value > 0 and objective.timings["evaluations"] == 3


def test_fit_returns_a_tileable_tile_with_expanded_maps_and_a_report(synthetic_capture, small):
    photo, camera, _ = synthetic_capture
    stages = []
    result = fit(_capture(photo, camera), progress=lambda stage, fraction, **d: stages.append((stage, fraction)),
                 expand=(40, 70), **small)
    tile = result.svbrdf
    assert tile.shape == (32, 32) and tile.model == "ggx" and tile.metadata["tileable"] is True
    for name, value in tile.maps().items():
        assert np.all(np.isfinite(value)), name
    assert np.all((tile.diffuse >= 0) & (tile.diffuse <= 1)) and np.all(tile.specular <= 1)
    np.testing.assert_allclose(np.linalg.norm(tile.normal, axis=-1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(tile.specular[..., 0], tile.specular[..., 2])      # grey by default
    expanded = result.extra_results["expanded"]
    assert expanded.shape == (40, 70) and not expanded.metadata["tileable"]
    np.testing.assert_array_equal(expanded.diffuse[32:40, :32], tile.diffuse[:8])
    overlay = result.extra_images["overlay"]
    assert overlay.shape == (96, 2 * 96 + 4, 3) and 0 <= overlay.min() and overlay.max() <= 1
    info = result.info
    assert len(info["tiles"]) == 5 and info["iterations"] <= 4
    assert len(info["loss_curve"]) == info["iterations"] + 1
    assert info["loss_curve"][-1] < info["loss_curve"][0]
    assert {"seconds_per_iteration", "descriptor_seconds_per_call", "ratio"} <= set(info["speed"])
    assert info["settings"]["preconditioner"] == "fourier" and info["warnings"] == []
    assert stages[0] == ("setup", 0.0) and stages[-1] == ("result", 1.0)
    assert all(b >= a for (_, a), (_, b) in zip(stages, stages[1:])), stages


def test_coarse_to_fine_and_blinn_phong(synthetic_capture, small):
    photo, camera, _ = synthetic_capture
    result = fit(_capture(photo, camera), **dict(small, levels=2, iterations=(3, 2), model="blinn_phong",
                                              specular="rgb", highlight="centre"))
    assert result.svbrdf.model == "blinn_phong" and result.svbrdf.shape == (32, 32)
    assert [level["tile"] for level in result.info["levels"]] == [16, 32]
    assert not np.array_equal(result.svbrdf.specular[..., 0], result.svbrdf.specular[..., 2])


@pytest.mark.parametrize("options", [{"prior_weight": 0.0}, {"preconditioner": "none"},
                                     {"preconditioner": "pyramid"}, {"descriptor": "spectrum"}])
def test_ablations_run(synthetic_capture, small, options):
    photo, camera, _ = synthetic_capture
    result = fit(_capture(photo, camera), **dict(small, iterations=2, **options))
    assert result.info["loss_curve"][-1] <= result.info["loss_curve"][0]


def test_early_stop_and_time_limit(synthetic_capture, small):
    photo, camera, _ = synthetic_capture
    stopped = fit(_capture(photo, camera), **dict(small, iterations=50, patience=1, rel_tol=10.0))
    assert stopped.info["levels"][0]["stopped"] == "converged" and stopped.info["iterations"] == 1
    limited = fit(_capture(photo, camera), **dict(small, iterations=50, max_seconds=1e-6))
    assert limited.info["levels"][0]["stopped"] == "time limit"


def test_tile_shifts_spread_the_seams_and_fold_is_the_adjoint_of_stack():
    shifts = _fit.tile_shifts(15, 64)
    assert shifts.shape == (15, 2) and np.all((shifts >= 0) & (shifts < 64))
    assert len({tuple(s) for s in shifts}) == 15 and tuple(shifts[0]) == (0, 0)
    rng = np.random.default_rng(0)
    tile = SVBRDF(diffuse=rng.random((8, 8, 3)), specular=rng.random((8, 8, 3)), roughness=rng.random((8, 8)))
    stacked = _fit._stack(tile, shifts[:3] % 8)
    g = rng.standard_normal((24, 8, 3))
    assert np.sum(stacked.diffuse * g) == pytest.approx(np.sum(tile.diffuse * _fit._fold(g, shifts[:3] % 8)))


def test_the_same_seed_gives_the_same_tile(synthetic_capture, small):
    photo, camera, _ = synthetic_capture
    a = fit(_capture(photo, camera), rng=5, **dict(small, iterations=1)).svbrdf
    b = fit(_capture(photo, camera), rng=5, **dict(small, iterations=1)).svbrdf
    np.testing.assert_array_equal(a.diffuse, b.diffuse)


@pytest.mark.parametrize("options, match", [
    ({"n_tiles": 0}, "n_tiles"), ({"tile": 40, "levels": 1}, "multiple of 16"),
    ({"tile": 48, "levels": 2}, "multiple of 32"), ({"iterations": (3,), "levels": 2}, "iterations"),
    ({"model": "phong"}, "model"), ({"model": "model_a"}, "one of .ggx., .blinn_phong."),
    ({"preconditioner": "wavelet"}, "preconditioner"), ({"descriptor": "lpips"}, "descriptor"),
    ({"prior_weight": -1}, "prior_weight"), ({"highlight": "left"}, "highlight"), ({"expand": (0, 4)}, "expand"),
    ({"preset": "slow"}, "preset"), ({"colour": 1}, "unknown"), ({"step_scales": {"diffuse": -1}}, "step_scales"),
    ({"prior_terms": {"median": 1}}, "prior_terms"), ({"max_seconds": 0}, "max_seconds"),
])
def test_bad_options_are_rejected(synthetic_capture, options, match):
    photo, camera, _ = synthetic_capture
    with pytest.raises(ValueError, match=match):
        fit(_capture(photo, camera), **options)


def test_bad_photo_and_camera_are_rejected(synthetic_capture):
    photo, camera, _ = synthetic_capture
    with pytest.raises(ValueError, match="camera must be a server.material.Camera"):
        fit(_capture(photo, None))
    with pytest.raises(ValueError, match="camera is"):
        fit(_capture(photo[:50], camera))
    with pytest.raises(ValueError, match="flash photos, each a server.capture.Photo"):
        fit(Capture(photo, camera=camera))


def test_presets_are_consistent():
    assert set(PRESETS["quick"]) <= set(DEFAULTS)
    quick = dict(DEFAULTS, **PRESETS["quick"])
    assert quick["max_seconds"] < DEFAULTS["max_seconds"] and quick["n_tiles"] < DEFAULTS["n_tiles"]
    given = method._check_options({"preset": "quick", "n_tiles": 5, "max_seconds": 10})     # explicit options win
    assert (given["n_tiles"], given["max_seconds"]) == (5, 10)


def test_fit_progress_follows_the_optimisation_to_its_plateau(synthetic_capture, small):
    """The fit's fraction rises with its iterations and nears its end when the loss flattens, not at the cap."""
    photo, camera, _ = synthetic_capture
    reports = []
    result = fit(_capture(photo, camera), progress=lambda stage, fraction, **d: reports.append((stage, fraction)),
                 **dict(small, iterations=300, patience=5, rel_tol=1e-2))
    level = result.info["levels"][0]
    assert level["stopped"] == "converged" and level["iterations"] < 150   # far from the 300 cap
    fractions = [f for stage, f in reports if stage == "fit"]
    assert all(b >= a for a, b in zip(fractions, fractions[1:])), fractions
    assert len(set(fractions)) >= 20, fractions
    assert fractions[-1] >= 0.9 and fractions[len(fractions) // 2] < 0.8, fractions
