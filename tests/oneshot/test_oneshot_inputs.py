"""Bad input: every kind gets a clear error, or a warning with a delivered result."""

import numpy as np
import pytest

from server.capture import NOT_STATIONARY_AREA, Capture, CaptureError, ImageTooSmall, OverExposed, Photo
from server.material import SVBRDF, Camera, flash_light, render
from server.oneshot import NoHighlight, fit
from server.oneshot._problem import build_problem
from server.oneshot._tiles import place_tiles


def _capture(photo, camera):
    """The Capture a photo method gets: one flash photo (an array or a Photo) and its camera."""
    return Capture(photo if isinstance(photo, Photo) else Photo.from_array(photo), camera=camera)


FAST = {"tile": 32, "n_tiles": 5, "levels": 1, "iterations": 2, "working_side": 96}


def _flash_photo(material, camera, gain=1.0):
    image = render(material, camera.surface_points(), camera.position, flash_light(camera))
    return np.clip(image * gain / image.mean() * 0.2, 0.0, 1.0).astype(np.float32)


def _texture(shape, rng):
    noise = np.random.default_rng(rng).random(shape + (1,)).astype(np.float32)
    return 0.4 * (0.8 + 0.2 * noise) * np.array([1.0, 0.8, 0.6], np.float32)


def test_an_evenly_lit_photo_has_no_highlight(tiny_models):
    camera = Camera.from_fov(96, 96, 50.0)
    photo = _texture((96, 96), 0)
    with pytest.raises(NoHighlight, match="no flash highlight") as error:
        fit(_capture(photo, camera), model_dir=tiny_models, **FAST)
    assert error.value.code == "no_highlight" and isinstance(error.value, CaptureError)


def test_a_clipped_highlight_is_an_error(tiny_models):
    camera = Camera.from_fov(96, 96, 50.0)
    shiny = SVBRDF.constant((96, 96), diffuse=0.3, specular=0.5, roughness=0.25)
    photo = _flash_photo(shiny, camera, gain=6.0)
    assert 0.05 < np.mean(photo.max(axis=2) >= 0.98) < 0.5
    with pytest.raises(OverExposed, match="overexposed"):
        fit(_capture(photo, camera), model_dir=tiny_models, **FAST)


def test_a_slightly_clipped_highlight_warns_and_delivers(tiny_models):
    camera = Camera.from_fov(96, 96, 50.0)
    rng = np.random.default_rng(2)
    material = SVBRDF(diffuse=_texture((96, 96), 2), specular=np.full((96, 96, 3), 0.3, np.float32),
                      roughness=np.full((96, 96), 0.12, np.float32) + 0.02 * rng.random((96, 96), np.float32))
    photo = _flash_photo(material, camera, gain=2.0)
    clipped = np.mean(photo.max(axis=2) >= 0.98)
    assert 0.0 < clipped < 0.1
    result = fit(_capture(photo, camera), model_dir=tiny_models, **FAST)
    assert "clipped_highlight" in [w["code"] for w in result.info["warnings"]]
    assert np.all(np.isfinite(result.svbrdf.diffuse))


@pytest.mark.parametrize("size, tile, match", [(24, 32, "smaller than one 32-pixel tile"),
                                               (40, 32, "Only 1 tiles of 32 pixels fit")])
def test_a_photo_too_small_for_the_tiles(tiny_models, size, tile, match):
    camera = Camera.from_fov(size, size, 50.0)
    photo = _flash_photo(SVBRDF(diffuse=_texture((size, size), 3), specular=np.full((size, size, 3), 0.04),
                                roughness=np.full((size, size), 0.4)), camera)
    with pytest.raises(ImageTooSmall, match=match) as error:
        fit(_capture(photo, camera), model_dir=tiny_models, **dict(FAST, tile=tile))
    assert error.value.code == "too_small"


def _benchmark_flash(*names, size=256):
    """A clean synthetic flash photo (45 degree FOV) of benchmark materials side by side, left to right."""
    from server.synth import standard_benchmark_set, synth_capture

    cases = {case.name: case for case in standard_benchmark_set((size, size))}
    parts = [cases[name].material_fn((size, size), rng=cases[name].seed, **cases[name].params) for name in names]
    bounds = np.linspace(0, size, len(parts) + 1).astype(int)
    material = parts[0].replace(**{key: np.concatenate([getattr(part, key)[:, a:b] for part, a, b
                                                        in zip(parts, bounds[:-1], bounds[1:])], axis=1)
                                   for key in ("diffuse", "specular", "roughness", "normal")})
    camera = Camera.from_fov(size, size, 45.0)
    capture = synth_capture(material, camera=camera, rng=1, degrade=False, n_heldout=0)
    return np.asarray(capture.flash, np.float32), camera


DEFAULT_SETUP = {"tile": 64, "n_tiles": 15, "spacing": 0.75, "working_side": 256, "model": "ggx", "highlight": "fit"}


def test_a_stationary_synthetic_photo_does_not_warn():
    photo, camera = _benchmark_flash("leather_brown")
    problem = build_problem(photo, camera, **DEFAULT_SETUP)
    assert problem.stationarity <= NOT_STATIONARY_AREA / 2
    assert "not_stationary" not in [w["code"] for w in problem.warnings]


def test_two_materials_side_by_side_warn_and_the_result_is_delivered(tiny_models):
    photo, camera = _benchmark_flash("paint_blue", "plastic_red")
    result = fit(_capture(photo, camera), model_dir=tiny_models, descriptor="spectrum", levels=1, iterations=1,
                 **{k: DEFAULT_SETUP[k] for k in ("tile", "n_tiles", "working_side")})
    warning = [w for w in result.info["warnings"] if w["code"] == "not_stationary"]
    assert warning and "does not look like the rest" in warning[0]["message"]
    assert warning[0]["severity"] == "warning" and warning[0]["threshold"] == pytest.approx(NOT_STATIONARY_AREA)
    assert warning[0]["value"] > NOT_STATIONARY_AREA
    assert result.info["stationarity"] == pytest.approx(warning[0]["value"])
    assert result.svbrdf.shape == (64, 64) and np.all(np.isfinite(result.svbrdf.diffuse))


@pytest.mark.parametrize("name, stationary", [("IMG_20180104_230238.png", False), ("IMG_20180105_091814.png", False),
                                              ("IMG_20180104_210434.png", True), ("IMG_20180115_135633.png", True)])
def test_the_carved_wood_warns_and_plain_surfaces_do_not(real_data, name, stationary):
    """The data notes call the carved wood non-stationary: the warning every method gives (server.capture)."""
    from server.capture import load_photo

    photo = load_photo(real_data / "flash_single" / name, colorspace="linear")
    problem = build_problem(photo.linear, Camera.from_fov(photo.width, photo.height, 45.0), **DEFAULT_SETUP)
    assert ("not_stationary" in [w["code"] for w in problem.warnings]) is not stationary, problem.stationarity

def test_tiles_are_placed_around_the_highlight_and_spaced():
    origins = place_tiles((96, 128), 32, (40.0, 70.0), 9, 0.75)
    assert len(origins) == 9
    centres = origins + 15.5
    first = centres[0]
    assert np.hypot(first[0] - 40, first[1] - 70) < 4
    distances = np.hypot(*(centres[:, None] - centres[None]).transpose(2, 0, 1))
    assert distances[np.triu_indices(9, 1)].min() >= 24 - 1e-9
    assert np.all(origins >= 0) and np.all(origins[:, 0] <= 64) and np.all(origins[:, 1] <= 96)


def test_a_highlight_far_from_the_centre_warns(tiny_models):
    camera = Camera.from_fov(96, 96, 50.0)
    material = SVBRDF(diffuse=_texture((96, 96), 6), specular=np.full((96, 96, 3), 0.04),
                      roughness=np.full((96, 96), 0.4))
    result = fit(_capture(_flash_photo(material, camera), camera), model_dir=tiny_models,
                 **dict(FAST, highlight=(10.0, 85.0)))
    assert "highlight_off_centre" in [w["code"] for w in result.info["warnings"]]
    highlight = result.info["highlight"]
    assert highlight["row"] == pytest.approx(10.0) and highlight["col"] == pytest.approx(85.0)
