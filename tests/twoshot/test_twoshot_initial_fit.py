"""Step 2: the parametrisation, the priors, the Levenberg-Marquardt solver and the initial fit."""

import numpy as np
import pytest

from server.material import SVBRDF, Camera, flash_light, render
from server.material.microfacet import roughness_from_logit
from server.synth import MATERIALS
from server.twoshot import _lm
from server.twoshot.initial_fit import ROUGHNESS_GRID, initial_fit, initial_guess
from server.twoshot.tiling import plan_tiles
from server.twoshot.transport import Stack

CAMERA = Camera.from_focal_35mm(96, 72)
LIGHT = flash_light(CAMERA)


def exact_stack(tile_maps, tile=24):
    """Observations of ``tile_maps`` placed at every tile of the 72 x 96 photo: a perfect transport."""
    tiling = plan_tiles((CAMERA.height, CAMERA.width), tile=tile)
    points = CAMERA.surface_points()
    layout = np.stack([points[tiling.window(t)] for t in range(tiling.n_tiles)])
    values = np.stack([render(tile_maps, p, CAMERA.position, LIGHT) for p in layout])
    return Stack(values, layout, np.ones(values.shape[:3], np.float32))


def test_prior_rows_vanish_on_their_ideal():
    shape = (6, 7)
    priors = _lm.Priors(pointwise={}, specular_chroma=None)
    R, b = _lm.prior_system(shape, 11, priors)
    theta = np.zeros(shape + (11,))
    theta[...] = np.arange(11)                                   # constant maps: no smoothness cost
    assert np.allclose(R @ theta.ravel() - b, 0)
    # slopes of a height field h: p = -dh/dx, q = -dh/dy (x = col, y = up the rows): curl-free
    rows, cols = np.mgrid[0:6, 0:7].astype(float)
    h = 0.02 * rows * cols + 0.01 * cols ** 2 - 0.03 * rows ** 2
    theta = np.zeros(shape + (11,))
    theta[:-1, :-1, 7] = -np.diff(h, axis=1)[:-1]
    theta[:-1, :-1, 8] = np.diff(h, axis=0)[:, :-1]
    curl_only = _lm.Priors(pointwise={}, smoothness={}, specular_chroma=None)
    R, b = _lm.prior_system(shape, 11, curl_only)
    assert R.shape[0] == 5 * 6
    assert np.abs(R @ theta.ravel() - b)[np.ravel_multi_index(np.mgrid[0:4, 0:5].reshape(2, -1), (5, 6))].max() < 1e-9
    theta[..., 7], theta[..., 8] = -0.05 * rows, -0.05 * cols     # a rotational field: curl 0.1 per cell
    assert np.abs(R @ theta.ravel()).min() > 0.1
    assert _lm.prior_system(shape, 11, _lm.Priors(scale=0.0))[0].shape == (0, 6 * 7 * 11)


def test_priors_validation_and_centring():
    with pytest.raises(ValueError, match="unknown prior groups"):
        _lm.Priors(smoothness={"gloss": 1.0})
    with pytest.raises(ValueError, match="scale"):
        _lm.Priors(scale=-1)
    centred = _lm.Priors().centred(specular=0.1, roughness=0.3)
    assert centred.pointwise["specular"][0] == pytest.approx(np.log(0.1))
    assert roughness_from_logit(centred.pointwise["roughness"][0]) == pytest.approx(0.3, abs=1e-6)


def test_start_finds_the_tile_roughness():
    maps = SVBRDF.constant((24, 24), diffuse=(0.4, 0.3, 0.2), specular=0.05, roughness=0.3)
    theta, info = initial_guess(exact_stack(maps), eye=CAMERA.position, light=LIGHT)
    assert info["roughness"] == min(ROUGHNESS_GRID, key=lambda r: abs(r - 0.3))
    assert np.allclose(info["specular"], 0.05, rtol=0.3)
    assert np.allclose(np.exp(theta[..., 0:3]), (0.4, 0.3, 0.2), rtol=0.1)


def test_fit_recovers_maps_from_exact_observations():
    truth = MATERIALS["bumpy_plastic"]((24, 24), rng=3, feature_px=6.0)
    stack = exact_stack(truth)
    weak = _lm.Priors().scaled(0.01)
    fit = initial_fit(stack, eye=CAMERA.position, light=LIGHT, anisotropic=False, priors=weak, iterations=15)
    assert fit.report["cost_end"] < 0.05 * fit.report["cost_start"]
    est = fit.svbrdf
    angle = np.degrees(np.arccos(np.clip(np.sum(est.normal * truth.normal, axis=-1), -1, 1)))
    assert angle.mean() < 3.0
    assert np.abs(est.diffuse - truth.diffuse).mean() < 0.03
    assert np.abs(est.roughness - truth.roughness).mean() < 0.1
    assert not est.is_anisotropic


def test_unknown_model():
    maps = SVBRDF.constant((24, 24))
    with pytest.raises(ValueError, match="model"):
        initial_fit(exact_stack(maps), eye=CAMERA.position, light=LIGHT, model="phong")
