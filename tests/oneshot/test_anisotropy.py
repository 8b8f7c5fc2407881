"""Anisotropic one-shot: the anisotropy channels' gradients, the isotropic / anisotropic decision and a short fit."""

import numpy as np
import pytest

from server.capture import Capture, Photo
from server.material import Camera
from server.oneshot import _fit, fit, method
from server.oneshot._anisotropy import choose_anisotropy, highlight_elongation
from server.oneshot._homogeneous import homogeneous_fit
from server.oneshot._maps import Layout, anisotropy_of, anisotropy_vector
from server.oneshot._problem import build_problem

RNG = np.random.default_rng(7)
SHAPE = (96, 128)


def _capture(material, seed):
    from server.synth import synth_capture

    camera = Camera.from_focal_35mm(material.shape[1], material.shape[0])
    capture = synth_capture(material, camera=camera, rng=seed, degrade=False, n_heldout=0)
    return np.asarray(capture.flash, np.float32), camera


def _brushed(brushing_deg, seed=4, shape=SHAPE):
    from server.synth import MATERIALS

    return _capture(MATERIALS["brushed_metal"](shape, rng=seed, brushing_deg=brushing_deg), seed)


def _plastic(seed=5):
    from server.synth import MATERIALS

    return _capture(MATERIALS["bumpy_plastic"](SHAPE, rng=seed), seed)


def _angle_between(a_deg, b_deg):
    """Distance of two axes (degrees, modulo 180)."""
    d = abs(a_deg - b_deg) % 180.0
    return min(d, 180.0 - d)


def test_the_anisotropy_vector_maps_to_strength_and_rotation_and_back():
    strength, rotation, roughness = np.array([0.0, 0.3, 0.85, 0.99]), np.array([0.0, 0.4, 2.0, 3.1]), 0.3
    s, phi = anisotropy_of(anisotropy_vector(strength, rotation, roughness), roughness)
    np.testing.assert_allclose(s, strength, atol=1e-9)
    np.testing.assert_allclose(phi[1:], rotation[1:], atol=1e-9)
    s, phi = anisotropy_of(RNG.standard_normal((2, 1000)) * 50, RNG.uniform(0.03, 1.0, 1000))
    assert np.all((s >= 0) & (s <= 1)) and np.all((phi >= 0) & (phi < np.pi))
    small = anisotropy_of(np.array([1e-3, 0.0]), 0.3)[0] ** 2      # alpha_t / alpha_b = 1 + e near the isotropic point
    assert (0.09 + 0.91 * small) / 0.09 == pytest.approx(1.001, rel=1e-4)


@pytest.mark.parametrize("specular_channels", [3, 1])
def test_the_layout_gradient_with_anisotropy_matches_finite_differences(specular_channels):
    layout = Layout(8, specular_channels, anisotropic=True)
    assert layout.channels == 7 + specular_channels and layout.groups[-2:] == ["anisotropy"] * 2
    names = (("diffuse", (8, 8, 3)), ("specular", (8, 8, 3)), ("roughness", (8, 8)), ("normal", (8, 8, 3)),
             ("anisotropy", (8, 8)), ("anisotropy_rotation", (8, 8)))
    weights = {name: RNG.standard_normal(shape) for name, shape in names}
    prior_weights = RNG.standard_normal((layout.channels + 1, 8, 8))

    def function(u):
        maps, prior = layout.svbrdf(u, model="ggx")
        value = sum(np.sum(weights[n] * getattr(maps, n).astype(np.float64)) for n in weights)
        return value + np.sum(prior_weights * prior), layout.backward(u, maps, weights, prior_weights)

    u = 0.3 * RNG.standard_normal((layout.channels, 8, 8))
    u[-2:] += 1.5
    value, grad = function(u)
    for _ in range(3):
        v = RNG.standard_normal(u.shape)
        numeric = (function(u + 1e-3 * v)[0] - function(u - 1e-3 * v)[0]) / 2e-3
        assert float(np.sum(grad * v)) == pytest.approx(numeric, rel=1e-3)        # the SVBRDF stores float32
    maps, prior = layout.svbrdf(u, model="ggx")
    assert maps.is_anisotropic and prior.shape[0] == layout.channels + 1
    start = layout.channels_of(maps)
    np.testing.assert_allclose(anisotropy_of(start[-2:], maps.roughness)[0], maps.anisotropy, atol=1e-5)


def test_the_objective_gradient_with_anisotropy_matches_finite_differences(tiny_models):
    photo, camera = _brushed(35.0)
    settings = method._check_options({"tile": 32, "n_tiles": 4, "levels": 1, "iterations": 4, "working_side": 96})
    problem = build_problem(photo, camera, tile=32, n_tiles=4, spacing=0.75, working_side=96, model="ggx",
                            highlight="fit", anisotropic="on")
    level = _fit._make_level(problem, 1, settings, {"model_dir": tiny_models})
    assert level.layout.anisotropic
    objective = _fit.Objective(level, problem, model="ggx", prior_weight=0.5, colour_weight=0.5)
    x = _fit._start(level, problem, np.random.default_rng(0), 0.5)
    _, grad = objective(x)
    v = np.random.default_rng(1).standard_normal(x.shape)
    eps = 1e-3 / np.linalg.norm(v) * np.sqrt(v.size)
    numeric = (objective(x + eps * v)[0] - objective(x - eps * v)[0]) / (2 * eps)
    assert float(grad @ v) == pytest.approx(numeric, rel=2e-2)


@pytest.mark.parametrize("brushing_deg", [0.0, 35.0])
def test_brushed_metal_is_anisotropic_with_the_tangent_across_the_grooves(brushing_deg):
    photo, camera = _brushed(brushing_deg)
    material, offset, _ = homogeneous_fit(photo, camera, model="ggx")
    elongation, axis = highlight_elongation(photo, camera, material, offset)
    tangent = brushing_deg + 90.0                    # the highlight streaks across the grooves, along the tangent
    assert elongation > 1.5 and _angle_between(np.degrees(axis), tangent) < 15
    fitted, choice = choose_anisotropy(photo, camera, material, offset, model="ggx")
    assert choice.mode == "anisotropic", choice.reason
    assert _angle_between(choice.rotation_deg, tangent) < 15 and choice.strength > 0.5
    assert fitted.is_anisotropic and fitted.anisotropy[0, 0] == pytest.approx(choice.strength, rel=1e-5)
    assert fitted.roughness[0, 0] < material.roughness[0, 0]      # the isotropic lobe widened to cover the streak


def test_isotropic_plastic_stays_isotropic_and_the_mode_can_be_given():
    photo, camera = _plastic()
    material, offset, _ = homogeneous_fit(photo, camera, model="ggx")
    fitted, choice = choose_anisotropy(photo, camera, material, offset, model="ggx")
    assert choice.mode == "isotropic" and fitted is material and not fitted.is_anisotropic, choice.reason
    assert choice.cost_ratio > 0.9
    assert choose_anisotropy(photo, camera, material, offset, model="ggx", mode="on")[1].mode == "anisotropic"
    assert choose_anisotropy(photo, camera, material, offset, model="ggx", mode="off")[1].reason == "given"
    assert choose_anisotropy(photo, camera, material, offset, model="blinn_phong", mode="on")[1].mode == "isotropic"
    with pytest.raises(ValueError, match="anisotropic"):
        choose_anisotropy(photo, camera, material, offset, model="ggx", mode="yes")


def test_an_isotropic_fit_has_no_anisotropy_map(tiny_models):
    photo, camera = _plastic()
    result = fit(Capture(Photo.from_array(photo), camera=camera), model_dir=tiny_models, tile=32, n_tiles=4,
                 levels=1, iterations=2, working_side=96)
    assert result.info["anisotropy_choice"]["mode"] == "isotropic"
    assert not result.svbrdf.is_anisotropic and not result.extra_results["expanded"].is_anisotropic


def test_a_short_fit_of_brushed_metal_gives_an_anisotropic_tile_along_the_tangent(tiny_models, tmp_path,
                                                                                    monkeypatch):
    import json

    from server.reconstruct import reconstruct

    monkeypatch.setenv("SVBRDF_ONNX_MODELS", str(tiny_models))
    photo, camera = _brushed(35.0, shape=(128, 160))                  # the capture checks want 128 px
    result, written = reconstruct("oneshot", Photo.from_array(photo), output=tmp_path / "out", focal_35mm=28.0,
                                  options={"tile": 32, "n_tiles": 4, "levels": 1, "iterations": 6,
                                           "working_side": 96, "expand": (64, 64)})
    tile = result.svbrdf
    assert result.info["anisotropy_choice"]["mode"] == "anisotropic"
    assert tile.is_anisotropic and float(tile.anisotropy.mean()) > 0.2
    doubled = 2 * tile.anisotropy_rotation.astype(np.float64)          # the mean axis, weighted by strength
    axis = 0.5 * np.degrees(np.arctan2(np.sum(tile.anisotropy * np.sin(doubled)),
                                       np.sum(tile.anisotropy * np.cos(doubled))))
    assert _angle_between(axis, 125.0) < 15
    assert result.info["loss_curve"][-1] < result.info["loss_curve"][0]
    assert {"anisotropy.png", "expanded/anisotropy.png"} <= set(written)
    gltf = json.loads((tmp_path / "out" / "material.gltf").read_text())
    assert "KHR_materials_anisotropy" in gltf["extensionsUsed"]
