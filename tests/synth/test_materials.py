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


def test_registry_lists_the_nine_families():
    assert set(MATERIALS) == {"bumpy_plastic", "leather", "woven_fabric", "brushed_metal", "ceramic_tiles",
                              "wood_grain", "paint", "periodic_mosaic"}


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
    assert set(m.metadata["params"]) & {"feature_px", "period_px"}      # the main texture scale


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


def _materials_of(m):
    """The distinct (diffuse, specular, roughness) materials of the map's tessera plateaus (rounded)."""
    flat = m.normal[..., 2] > 0.9999
    keys = np.round(np.concatenate([m.diffuse, m.specular], axis=-1)[flat], 1)
    return np.unique(keys, axis=0)


@pytest.mark.parametrize("pattern", ["scales", "squares"])
def test_periodic_mosaic_has_three_materials_one_a_coloured_metal(pattern):
    m = MATERIALS["periodic_mosaic"](SHAPE, rng=0, pattern=pattern, period_px=32.0)
    spec = np.unique(np.round(m.specular.reshape(-1, 3), 3), axis=0)
    metal = spec[np.argmax(spec.min(axis=1))]
    assert metal.min() > 0.2 and np.ptp(metal) > 0.5                     # gold: (1.0, 0.71, 0.29)
    assert m.diffuse[np.all(np.isclose(m.specular, metal, atol=1e-3), axis=-1)].max() < 0.03
    assert len({tuple(k[3:]) for k in _materials_of(m)}) >= 2            # dielectric F0 and the gold
    assert len(_materials_of(m)) >= 3
    fractions = m.metadata["material_fractions"]
    assert len(fractions) == 3 and min(fractions) > 0.15
    assert (sum(fractions) == pytest.approx(1.0)) == (pattern == "scales")   # squares: the rest is grout


@pytest.mark.parametrize("pattern, period", [("scales", 32), ("squares", 32), ("scales", 48), ("squares", 24)])
def test_periodic_mosaic_period_is_the_one_asked_for(pattern, period):
    """The F0 map (no per-tessera variation) repeats after exactly ``period`` texels, and after no shorter shift."""
    m = MATERIALS["periodic_mosaic"]((144, 192), rng=0, pattern=pattern, period_px=float(period))
    spec = m.specular[..., 0]

    def repeats(d_row, d_col):
        return np.array_equal(spec[d_row:, d_col:], spec[:spec.shape[0] - d_row, :spec.shape[1] - d_col])

    assert repeats(period, 0) and repeats(0, period) and repeats(period, period)
    shorter = [(dr, dc) for dr in range(0, period + 1) for dc in range(-period, period + 1)
               if 0 < max(abs(dr), abs(dc)) < period and (dr > 0 or dc > 0) and dc >= 0 and repeats(dr, dc)]
    assert shorter == []
    # the autocorrelation of the centred F0 peaks again at one period
    centred = spec - spec.mean()
    corr = np.fft.irfft2(np.abs(np.fft.rfft2(centred)) ** 2, s=spec.shape)
    row = corr[0, 1:spec.shape[1] // 2]
    assert np.argmax(row[period // 2:]) + period // 2 + 1 == period


def test_periodic_mosaic_layout_checks():
    fn = MATERIALS["periodic_mosaic"]
    with pytest.raises(ValueError, match="repeats within the period"):
        fn(SHAPE, rng=0, pattern="squares", layout=((0, 1, 2),) * 3)
    with pytest.raises(ValueError, match="every material"):
        fn(SHAPE, rng=0, pattern="squares", layout=((0, 1), (1, 0)))
    with pytest.raises(ValueError, match="shape"):
        fn(SHAPE, rng=0, pattern="scales", layout=((0, 1), (2, 0)))
    with pytest.raises(ValueError, match="three or more"):
        fn(SHAPE, rng=0, diffuse=((0.1, 0.1, 0.1), (0.5, 0.5, 0.5)))
    with pytest.raises(ValueError, match="one entry per material"):
        fn(SHAPE, rng=0, roughness=(0.2, 0.3))
    with pytest.raises(ValueError, match=r"specular\[1\]"):
        fn(SHAPE, rng=0, specular=(0.04, (1.2, 0.7, 0.3), 0.04))
    with pytest.raises(ValueError, match="pattern"):
        fn(SHAPE, rng=0, pattern="hexagons")
    with pytest.raises(ValueError, match="grout_px"):
        fn(SHAPE, rng=0, pattern="squares", period_px=16.0, grout_px=9.0)
    custom = fn(SHAPE, rng=0, pattern="scales", layout=[[0, 1], [2, 2], [0, 2], [1, 2]])
    assert custom.metadata["material_fractions"][2] == pytest.approx(0.5, abs=0.05)


def test_periodic_mosaic_anisotropic_foil():
    m = MATERIALS["periodic_mosaic"](SHAPE, rng=0, anisotropy=(0.0, 0.5, 0.0), anisotropy_deg=30.0)
    assert m.is_anisotropic
    gold = m.specular[..., 0] > 0.5
    assert np.median(m.anisotropy[gold]) == pytest.approx(0.5) and m.anisotropy[~gold].max() == 0.0
    np.testing.assert_allclose(m.anisotropy_rotation, np.radians(30.0), atol=1e-6)


def test_fine_bumps_is_a_rough_uniform_dielectric_with_fine_relief():
    case = {c.name: c for c in standard_benchmark_set((128, 128))}["plaster_fine_bumps"]
    m = case.material_fn((128, 128), rng=0, **dict(case.params, feature_px=3.0, bump_height=0.4))
    assert m.specular.max() == pytest.approx(0.04) and 0.55 < m.roughness.mean() < 0.75
    assert m.diffuse.std(axis=(0, 1)).max() < 0.05 * m.diffuse.mean()
    spectrum = np.abs(np.fft.fft2(1.0 - m.normal[..., 2])) ** 2
    freq = np.hypot(*np.meshgrid(np.fft.fftfreq(128), np.fft.fftfreq(128), indexing="ij"))
    spectrum[0, 0] = 0.0
    assert (spectrum * freq).sum() / spectrum.sum() > 1 / 16        # relief finer than 16 px
    assert np.degrees(np.arccos(m.normal[..., 2])).mean() > 5.0


@pytest.mark.parametrize("name, params", [
    ("periodic_mosaic", {"period_px": 64.0, "pattern": "squares"}),
    ("bumpy_plastic", {"feature_px": 8.0, "bump_height": 0.4, "mottle_scale": 2.0}),
])
def test_scale_params_for_the_new_families(name, params):
    half = scale_params(name, params, 0.5)
    key = "period_px" if name == "periodic_mosaic" else "feature_px"
    assert half[key] == params[key] / 2
    if name == "periodic_mosaic":
        assert half["grout_px"] == 1.5 and half["relief"] == 0.5 and half["bevel_px"] == 1.0
        assert half["pattern"] == "squares"
    else:
        assert half["bump_height"] == pytest.approx(0.2) and half["mottle_scale"] == 2.0   # lengths halve
    big, small = MATERIALS[name]((96, 128), rng=0, **params), MATERIALS[name]((48, 64), rng=0, **half)
    mean_slope = lambda m: np.mean(np.degrees(np.arccos(m.normal[..., 2])))
    assert mean_slope(small) == pytest.approx(mean_slope(big), rel=0.35)   # same slopes at half the size


def test_benchmark_set_has_the_mosaics_and_the_fine_bumps():
    cases = {c.name: c for c in standard_benchmark_set()}
    assert cases["mosaic_gold_scales"].params["period_px"] == 192.0
    assert cases["mosaic_glass_squares"].params["period_px"] == 150.0
    small = {c.name: c for c in standard_benchmark_set((192, 256))}
    for name in ("mosaic_gold_scales", "mosaic_glass_squares", "plaster_fine_bumps"):
        case = small[name]
        m = case.material_fn((192, 256), rng=case.seed, **case.params)
        assert m.shape == (192, 256)
    assert small["mosaic_gold_scales"].params["period_px"] == 48.0
    assert len(_materials_of(small["mosaic_glass_squares"].material_fn(
        (192, 256), rng=802, **small["mosaic_glass_squares"].params))) >= 4
