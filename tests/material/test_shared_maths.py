"""The shared helpers every method uses: the roughness variable, isotropic Smith Lambda, plausible albedo."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from server.material import plausible_albedo
from server.material.microfacet import (MIN_ROUGHNESS, roughness_from_logit, roughness_logit, smith_lambda,
                                        smith_lambda_isotropic)


def test_roughness_variable_round_trips_and_stays_in_range():
    roughness = np.linspace(MIN_ROUGHNESS + 1e-3, 1.0 - 1e-3, 101)
    assert_allclose(roughness_from_logit(roughness_logit(roughness)), roughness, rtol=1e-12)
    z = np.linspace(-40.0, 40.0, 81)
    r = roughness_from_logit(z)
    assert r.min() >= MIN_ROUGHNESS and r.max() <= 1.0 and np.all(np.diff(r) >= 0)


def test_roughness_variable_derivative_is_as_documented():
    z, step = np.linspace(-6.0, 6.0, 25), 1e-6
    q = 0.5 * (1.0 + np.tanh(0.5 * z))
    numeric = (roughness_from_logit(z + step) - roughness_from_logit(z - step)) / (2 * step)
    assert_allclose(numeric, (1.0 - MIN_ROUGHNESS) * q * (1.0 - q), rtol=1e-6)


@pytest.mark.parametrize("eps", [1e-3, 1e-6])
def test_roughness_logit_is_finite_at_the_ends(eps):
    z = roughness_logit(np.array([0.0, MIN_ROUGHNESS, 1.0, 2.0]), eps=eps)
    assert np.all(np.isfinite(z))
    assert_allclose(np.abs(z), np.log((1.0 - eps) / eps))


def test_isotropic_lambda_matches_the_local_frame_lambda():
    theta = np.radians(np.linspace(0.0, 89.0, 90))
    w = np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)], axis=-1)
    for alpha in (0.01, 0.3, 1.0):
        assert_allclose(smith_lambda_isotropic(np.cos(theta), alpha), smith_lambda(w, alpha, alpha),
                        rtol=1e-12, atol=1e-15)


def test_isotropic_lambda_clips_below_the_horizon():
    assert smith_lambda_isotropic(-0.5, 0.3) == smith_lambda_isotropic(1e-6, 0.3)


def test_plausible_albedo_scales_down_only():
    bright = np.linspace(0.0, 2.0, 1001).reshape(1, -1, 1).repeat(3, axis=-1)
    scaled, factor = plausible_albedo(bright)
    assert_allclose(factor, 1.0 / np.percentile(bright, 99.5))
    assert scaled.min() == 0.0 and scaled.max() == 1.0
    dim = 0.5 * bright
    same, factor = plausible_albedo(dim)
    assert factor == 1.0 and np.array_equal(same, dim)


def test_plausible_albedo_scales_maps_together_and_keeps_dtype():
    diffuse = np.full((4, 4, 3), 0.5, np.float32)
    specular = np.full((4, 4, 3), 4.0, np.float32)
    d, s, factor = plausible_albedo(diffuse, specular)
    assert factor == pytest.approx(0.25)
    assert d.dtype == np.float32 and s.dtype == np.float32
    assert_allclose(d, 0.125)
    assert_allclose(s, 1.0)
    zero, factor = plausible_albedo(np.zeros((2, 2)))
    assert factor == 1.0 and not zero.any()
