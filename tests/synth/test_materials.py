"""Procedural families: valid maps, determinism, stationarity, integrable normals."""

import numpy as np
import pytest

from server.material import SVBRDF
from server.synth import MATERIALS, scale_params, standard_benchmark_set

SHAPE = (96, 128)
FAMILIES = sorted(MATERIALS)


@pytest.fixture(scope="module", params=FAMILIES)
def family(request):
    """(name, maps at seed 0) for every family; built once per module."""
    return request.param, MATERIALS[request.param](SHAPE, rng=0)


def test_registry_lists_the_seven_families():
    assert set(MATERIALS) == {"bumpy_plastic", "leather", "woven_fabric", "brushed_metal", "ceramic_tiles",
                              "wood_grain", "paint"}


def test_maps_are_valid(family):
    name, m = family
    assert isinstance(m, SVBRDF) and m.shape == SHAPE and m.model == "ggx"
    for key, arr in m.maps().items():
        assert arr.dtype == np.float32, key
        assert np.all(np.isfinite(arr)), key
    for key in ("diffuse", "specular"):
        assert m.maps()[key].min() >= 0 and m.maps()[key].max() <= 1, key
    assert m.roughness.min() > 0 and m.roughness.max() <= 1
    np.testing.assert_allclose(np.linalg.norm(m.normal, axis=-1), 1.0, atol=1e-5)
    assert m.normal[..., 2].min() > 0.2
    assert m.normal[..., :2].std() > 1e-3, "flat normal map"
    if m.is_anisotropic:
        assert 0 <= m.anisotropy.min() and m.anisotropy.max() <= 1
        assert 0 <= m.anisotropy_rotation.min() and m.anisotropy_rotation.max() < np.pi
    assert m.metadata["family"] == name and m.metadata["seed"] == 0
    assert set(m.metadata["params"]) >= {"feature_px"}


def test_anisotropic_families():
    assert {n for n in FAMILIES if MATERIALS[n](SHAPE, rng=0).is_anisotropic} == {"woven_fabric", "brushed_metal"}


def test_brushed_metal_is_metallic_and_tangent_crosses_the_brushing():
    m = MATERIALS["brushed_metal"](SHAPE, rng=0, brushing_deg=30.0)
    assert m.specular.mean() > 0.8 and m.diffuse.max() < 0.05
    assert np.median(m.anisotropy) > 0.6
    np.testing.assert_allclose(np.median(m.anisotropy_rotation), np.radians(120.0), atol=1e-6)


def test_same_seed_same_maps_other_seed_other_maps(family):
    name, m = family
    again = MATERIALS[name](SHAPE, rng=0)
    other = MATERIALS[name](SHAPE, rng=1)
    for key, arr in m.maps().items():
        np.testing.assert_array_equal(arr, again.maps()[key])
    assert not np.array_equal(m.normal, other.normal)


def test_generator_rng_is_accepted_and_seed_not_recorded():
    m = MATERIALS["paint"](SHAPE, rng=np.random.default_rng(5))
    assert m.metadata["seed"] is None
    np.testing.assert_array_equal(m.diffuse, MATERIALS["paint"](SHAPE, rng=np.random.default_rng(5)).diffuse)


def _quadrant_means(arr):
    rows, cols = arr.shape[:2]
    return np.array([arr[r:r + rows // 2, c:c + cols // 2].mean()
                     for r in (0, rows // 2) for c in (0, cols // 2)])


def test_stationary_quadrant_statistics():
    """Quadrant means of albedo (relative), roughness and slopes (absolute) agree."""
    for name in FAMILIES:
        m = MATERIALS[name]((192, 256), rng=2)
        albedo = _quadrant_means(m.diffuse.mean(-1))
        assert np.ptp(albedo) < 0.15 * albedo.mean(), (name, albedo)
        assert np.ptp(_quadrant_means(m.roughness)) < 0.08, name
        assert np.ptp(_quadrant_means(1.0 - m.normal[..., 2])) < 0.02, name


def test_quadrant_check_rejects_a_gradient():
    """Control: a ramp across the map is not stationary."""
    ramp = np.linspace(0.2, 0.8, 256)[None, :].repeat(192, 0)
    assert np.ptp(_quadrant_means(ramp)) > 0.15 * ramp.mean()


def test_normals_are_integrable(family):
    """The slope field (p, q) = (-nx/nz, -ny/nz) has zero discrete curl dp/dy - dq/dx."""
    _, m = family
    n = m.normal.astype(np.float64)
    p, q = -n[..., 0] / n[..., 2], -n[..., 1] / n[..., 2]
    dp_drow = np.gradient(p, axis=0)
    dq_dcol = np.gradient(q, axis=1)
    curl = -dp_drow - dq_dcol            # y runs against rows
    scale = np.abs(dp_drow).mean() + np.abs(dq_dcol).mean()
    assert np.abs(curl).max() < 1e-4 * max(scale, 1e-3) + 1e-5


def test_curl_check_rejects_a_random_slope_field():
    """Control for the curl test: a random (non-gradient) slope field fails it."""
    rng = np.random.default_rng(0)
    p, q = rng.normal(size=(2, 32, 32))
    curl = -np.gradient(p, axis=0) - np.gradient(q, axis=1)
    assert np.abs(curl).max() > 0.1


def test_feature_size_sets_the_texture_scale():
    fine = MATERIALS["ceramic_tiles"](SHAPE, rng=0, feature_px=16.0)
    coarse = MATERIALS["ceramic_tiles"](SHAPE, rng=0, feature_px=48.0)
    grout = lambda m: (m.roughness > 0.5).mean()
    assert grout(fine) > 2 * grout(coarse)


@pytest.mark.parametrize("name, kwargs, match", [
    ("leather", {"feature_px": 0}, "feature_px"),
    ("bumpy_plastic", {"color": (2.0, 0.0, 0.0)}, "color"),
    ("woven_fabric", {"weave": "satin"}, "weave"),
    ("ceramic_tiles", {"grout_px": 80.0}, "grout_px"),
    ("brushed_metal", {"anisotropy": 1.5}, "anisotropy"),
    ("paint", {"roughness": -0.1}, "roughness"),
])
def test_bad_parameters_raise(name, kwargs, match):
    with pytest.raises(ValueError, match=match):
        MATERIALS[name](SHAPE, rng=0, **kwargs)


@pytest.mark.parametrize("shape", [(1, 10), (10,), "ab"])
def test_bad_shape_raises(shape):
    with pytest.raises(ValueError, match="shape"):
        MATERIALS["leather"](shape, rng=0)


def test_bad_rng_raises():
    with pytest.raises(ValueError, match="rng"):
        MATERIALS["leather"](SHAPE, rng="seed")


def test_unknown_parameter_is_rejected():
    with pytest.raises(TypeError):
        MATERIALS["leather"](SHAPE, rng=0, colour=(1, 0, 0))


def test_scale_params_scales_lengths_and_densities():
    p = scale_params("brushed_metal", {"feature_px": 40.0}, 0.5)
    assert p["feature_px"] == 20.0 and p["streak_px"] == 80.0 and p["scratch_density"] == pytest.approx(4e-3)
    with pytest.raises(ValueError, match="name"):
        scale_params("marble", {}, 0.5)


def test_standard_benchmark_set_covers_all_families():
    cases = standard_benchmark_set()
    assert {c.material_fn.__name__ for c in cases} == set(MATERIALS)
    assert len({c.name for c in cases}) == len(cases) and len({c.seed for c in cases}) == len(cases)
    small = standard_benchmark_set((96, 128))
    assert small[0].params["feature_px"] == pytest.approx(cases[0].params.get("feature_px", 24.0) / 8)
    name, fn, params, seed = small[2]
    assert fn((96, 128), rng=seed, **params).shape == (96, 128)
    with pytest.raises(ValueError, match="size"):
        standard_benchmark_set((5,))
