"""The tile's scale from the photo, the metal decision, and the colour term's gradient."""

import numpy as np
import pytest

from server.capture import TextureScale
from server.material import Camera
from server.oneshot._data import ColourTerm, TileTransform
from server.oneshot._homogeneous import homogeneous_fit
from server.oneshot._problem import build_problem
from server.oneshot._texture_scale import measure_texture_scale
from server.oneshot._tiles import MAX_TILE, MIN_TILE, REPEATS, choose_scale

SETUP = {"n_tiles": 9, "spacing": 0.75, "model": "ggx", "highlight": "fit"}


def _flash_photo(material, fov=45.0, flash_offset=(0.0, 0.0, 0.0)):
    from server.synth import synth_capture

    rows, cols = material.shape
    camera = Camera.from_fov(cols, rows, fov)
    capture = synth_capture(material, camera=camera, rng=1, degrade=False, n_heldout=0, flash_offset=flash_offset)
    return np.asarray(capture.flash, np.float32), camera


def _mosaic(period, shape=(384, 512), **params):
    from server.synth import MATERIALS

    return MATERIALS["periodic_mosaic"](shape, rng=4, period_px=period, **params)


def _measure(photo, camera, *, lattice=False):
    material, offset, _ = homogeneous_fit(photo, camera, model="ggx")
    scale, found = measure_texture_scale(photo, camera, material, offset)
    return (scale, found) if lattice else scale


@pytest.mark.parametrize("period", [64.0, 128.0])
def test_the_period_of_a_periodic_mosaic_is_measured_from_its_flash_photo(period):
    # (at 96 px this mosaic's bevels, lit differently at every place, keep its autocorrelation peak at 0.3,
    # under PERIOD_STRENGTH: it counts as aperiodic; the benchmark's mosaics peak at 0.98-1.0)
    photo, camera = _flash_photo(_mosaic(period, pattern="squares", relief=0.5))
    scale, lattice = _measure(photo, camera, lattice=True)
    assert scale.period_px == pytest.approx(period, rel=0.05)
    assert lattice is not None or period > 0.3 * min(photo.shape[:2])      # a cell of a third of the frame: 3 repeats
    if lattice is not None:
        np.testing.assert_allclose(sorted(np.hypot(*np.asarray(lattice.basis_px).T)), [period, period], rtol=0.05)


def test_the_period_is_in_the_photo_pixels_whatever_the_measuring_copy():
    photo, camera = _flash_photo(_mosaic(128.0, shape=(768, 1024), pattern="squares", relief=0.5))
    assert _measure(photo, camera).period_px == pytest.approx(128.0, rel=0.05)


def test_a_noise_texture_with_a_sharp_highlight_has_no_period_and_a_short_correlation():
    from server.synth import MATERIALS

    photo, camera = _flash_photo(MATERIALS["bumpy_plastic"]((384, 512), rng=5, feature_px=4.0, roughness=0.08))
    scale, lattice = _measure(photo, camera, lattice=True)
    assert scale.period_px is None and scale.correlation_px < 8.0 and lattice is None


def test_the_tile_holds_two_repeats_and_the_working_image_shrinks_for_large_patterns():
    shape = (768, 1024)
    fine = choose_scale(shape, TextureScale(None, None, None, 3.0, 0.0))
    assert (fine.tile, fine.working_side, fine.warning) == (MIN_TILE, 256, None)
    medium = choose_scale(shape, TextureScale(160.0, 160.0, 160.0, 20.0, 0.6))
    assert medium.tile >= REPEATS * 160.0 * 256 / 1024 and medium.tile % 32 == 0
    assert medium.repeats == pytest.approx(2.0, abs=0.01) and medium.warning is None and "holds" in medium.reason
    assert medium.working_side == round(medium.tile * 1024 / (2 * 160.0))    # whole repeats: 307 px
    large = choose_scale(shape, TextureScale(270.0, 270.0, 270.0, 40.0, 0.6))      # two repeats: 0.53 of the frame
    assert large.tile == MAX_TILE and large.working_side < 256
    assert large.repeats >= 0.95 * REPEATS and large.warning is None
    huge = choose_scale(shape, TextureScale(700.0, 700.0, 700.0, 80.0, 0.6))
    assert huge.warning["code"] == "pattern_too_large" and huge.repeats < REPEATS
    assert "step back or crop less" in huge.warning["message"]
    assert huge.warning["threshold"] == huge.tile and huge.warning["value"] > huge.tile      # needed px > used px


def test_given_sizes_are_kept():
    choice = choose_scale((768, 1024), TextureScale(300.0, 300.0, 300.0, 40.0, 0.6), tile=64, working_side=512)
    assert (choice.tile, choice.working_side) == (64, 512)
    assert choice.warning["code"] == "pattern_too_large"          # 64 px at 512 holds one repeat of 150 px
    assert "not measured" in choose_scale((768, 1024), None, tile=64, working_side=256).reason


def test_the_fit_uses_the_scale_it_measured(tiny_models):
    photo, camera = _flash_photo(_mosaic(128.0, pattern="squares", relief=0.5))
    problem = build_problem(photo, camera, **SETUP)
    assert problem.choices["scale"]["period_px"] == pytest.approx(128.0, rel=0.05)
    assert problem.choices["texture_scale"]["period_px"] == pytest.approx(128.0, rel=0.05)
    # two repeats want half the 256 x 192 frame: where 4 such tiles do not fit, a smaller tile and the warning
    assert problem.tile > 64 and len(problem.origins) >= 4
    warned = "pattern_too_large" in [w["code"] for w in problem.warnings]
    if problem.tile >= 0.95 * 2 * 128.0 * problem.scale:
        assert not warned
    else:
        assert warned and "so that 4 tiles fit" in problem.choices["scale"]["reason"]
    assert "few_tiles" not in [w["code"] for w in problem.warnings]


def _homogeneous(diffuse, specular, roughness, shape=(128, 160)):
    from server.synth import MATERIALS

    material = MATERIALS["bumpy_plastic"](shape, rng=2, color=diffuse, roughness=roughness)
    return material.replace(specular=np.broadcast_to(np.asarray(specular, np.float32), shape + (3,)).copy())


@pytest.mark.parametrize("name, diffuse, specular, roughness, mode", [
    ("gold", (0.01, 0.007, 0.003), (1.0, 0.71, 0.29), 0.3, "rgb"),
    ("copper", (0.01, 0.005, 0.004), (0.95, 0.64, 0.54), 0.35, "rgb"),
    ("red plastic", (0.5, 0.05, 0.05), (0.04, 0.04, 0.04), 0.3, "grey"),
    ("blue plastic", (0.05, 0.1, 0.4), (0.04, 0.04, 0.04), 0.5, "grey"),
])
def test_the_specular_colour_is_decided_from_the_highlight(tiny_models, name, diffuse, specular, roughness, mode):
    photo, camera = _flash_photo(_homogeneous(diffuse, specular, roughness), fov=50.0)
    photo = photo * (0.8 / max(float(np.quantile(photo, 0.995)), 1e-6))       # exposed like a phone photo
    problem = build_problem(np.minimum(photo, 1.0), camera, tile=32, working_side=160, **SETUP)
    choice = problem.choices["specular"]
    assert (problem.specular, choice["mode"]) == (mode, mode), choice["reason"]
    assert choice["reason"].startswith("the highlight is coloured" if mode == "rgb" else "the highlight has the light")
    if mode == "rgb":
        assert problem.homogeneous.specular[0, 0, 0] > problem.homogeneous.specular[0, 0, 2]


def test_a_gold_foil_in_a_mosaic_of_cards_makes_the_specular_coloured(tiny_models):
    photo, camera = _flash_photo(_mosaic(96.0, pattern="scales", relief=1.0))
    problem = build_problem(photo, camera, **SETUP)
    assert problem.specular == "rgb", problem.choices["specular"]["reason"]


def test_given_specular_colours_are_kept(tiny_models):
    photo, camera = _flash_photo(_homogeneous((0.5, 0.05, 0.05), 0.04, 0.3), fov=50.0)
    for mode in ("grey", "rgb"):
        problem = build_problem(photo, camera, tile=32, working_side=160, specular=mode, **SETUP)
        assert problem.specular == mode and problem.choices["specular"]["reason"] == "given"
    with pytest.raises(ValueError, match="specular must be"):
        build_problem(photo, camera, tile=32, working_side=160, specular="gold", **SETUP)


def _tiles(rng, count=2, size=4):
    """Tiles whose pixel values are well apart (no near ties in any sorted projection)."""
    values = rng.permutation(count * size * size * 3).reshape(count, size, size, 3)
    return 0.05 + 0.8 * values / values.size


def test_the_colour_term_gradient_matches_finite_differences():
    rng = np.random.default_rng(3)
    photo, x = _tiles(rng), _tiles(rng) * 0.9 + 0.02
    term = ColourTerm(photo, TileTransform(photo).gain, low_frequency_weight=0.7)
    losses, grad, parts = term(x)
    assert losses.shape == (2,) and parts["distribution"] > 0 and parts["low_frequency"] > 0
    for _ in range(3):
        v = rng.standard_normal(x.shape)
        eps = 1e-7
        numeric = (term(x + eps * v)[0].sum() - term(x - eps * v)[0].sum()) / (2 * eps)
        assert float(np.sum(grad * v)) == pytest.approx(numeric, rel=1e-4)


def test_the_colour_term_is_zero_at_the_photo_and_blind_to_where_pixels_are():
    rng = np.random.default_rng(4)
    photo = _tiles(rng, size=8)
    term = ColourTerm(photo, TileTransform(photo).gain, low_frequency_weight=0.0)
    assert np.allclose(term(photo)[0], 0.0)
    shuffled = photo.reshape(2, 64, 3)[:, rng.permutation(64)].reshape(photo.shape)
    assert np.allclose(term(shuffled)[0], 0.0)                  # the distribution part ignores the layout
    with_shading = ColourTerm(photo, TileTransform(photo).gain, low_frequency_weight=1.0)
    assert with_shading(shuffled)[2]["low_frequency"] > 0.0     # the low-frequency part does not


def test_the_colour_term_penalises_a_dropped_material():
    teal, gold = np.array([0.05, 0.30, 0.28]), np.array([0.8, 0.55, 0.2])
    photo = np.where((np.arange(16)[:, None] // 4 + np.arange(16)[None, :] // 4)[None, :, :, None] % 2 == 0,
                     teal, gold) * np.ones((1, 16, 16, 3))
    term = ColourTerm(photo, TileTransform(photo).gain)
    all_teal = np.broadcast_to(teal, photo.shape)
    assert term(all_teal)[0].sum() > 0.5
