"""The shared fit parameterisation (server.material.parameters): round trip, ranges and chain rule."""

import numpy as np
import pytest

from server.material import Camera, flash_light, parameters, render, render_jacobian
from server.material.microfacet import MIN_ROUGHNESS

CAMERA = Camera.from_focal_35mm(96, 72)
LIGHT = flash_light(CAMERA)


def random_theta(shape, rng, anisotropic=True):
    n = parameters.n_params(anisotropic)
    theta = np.zeros(shape + (n,))
    theta[..., 0:3] = np.log(rng.uniform(0.1, 0.6, shape + (3,)))
    theta[..., 3:6] = np.log(rng.uniform(0.02, 0.3, shape + (3,)))
    theta[..., 6] = rng.normal(0, 1, shape)
    theta[..., 7:9] = rng.normal(0, 0.2, shape + (2,))
    if anisotropic:
        theta[..., 9:11] = rng.normal(0, 0.3, shape + (2,))
    return theta


def test_encode_decode_round_trip():
    rng = np.random.default_rng(0)
    theta = parameters.project(random_theta((5, 6), rng))
    maps = parameters.decode(theta)
    assert maps.is_anisotropic and maps.roughness.min() >= MIN_ROUGHNESS
    assert np.allclose(parameters.encode_svbrdf(maps), theta, atol=2e-5)
    iso = parameters.decode(random_theta((5, 6), rng, anisotropic=False))
    assert not iso.is_anisotropic and parameters.encode_svbrdf(iso, anisotropic=False).shape == (5, 6, 9)
    assert len(parameters.NAMES_ANISOTROPIC) == parameters.n_params(True) == 11
    assert len(parameters.NAMES_ISOTROPIC) == parameters.n_params(False) == 9


def test_projection_keeps_the_ranges():
    rng = np.random.default_rng(2)
    theta = random_theta((4, 5), rng) * 40.0
    out = parameters.project(theta.copy())
    low, high = parameters.LOG_DIFFUSE_RANGE
    assert out[..., 0:3].min() >= low and out[..., 0:3].max() <= high
    assert out[..., 3:6].max() <= 0.0 and np.abs(out[..., 7:9]).max() <= parameters.SLOPE_MAX
    assert parameters.decode(out).anisotropy.max() <= parameters.S_MAX + 1e-6
    flat = parameters.flatten_slopes(out.copy())
    assert np.allclose(flat[..., 7:9].mean(axis=(0, 1)), 0.0)
    big = parameters.resized(out, (8, 10))
    assert big.shape == (8, 10, 11) and np.abs(big[..., 7:9]).max() <= parameters.SLOPE_MAX


@pytest.mark.parametrize("model", ["ggx", "model_a"])
def test_chain_rule_matches_finite_differences(model):
    rng = np.random.default_rng(1)
    theta = random_theta((3, 4), rng)
    points = CAMERA.surface_points(slice(20, 23), slice(60, 64))

    def radiance(t):
        return render(parameters.decode(t, model=model), points, CAMERA.position, LIGHT, dtype=np.float64)

    _, jac = render_jacobian(parameters.decode(theta, model=model), points, CAMERA.position, LIGHT, dtype=np.float64)
    analytic = parameters.chain(theta, jac)
    step = 1e-3                              # maps are stored as float32
    for k in range(theta.shape[-1]):
        up, down = theta.copy(), theta.copy()
        up[..., k] += step
        down[..., k] -= step
        numeric = (radiance(up) - radiance(down)) / (2 * step)
        assert np.allclose(analytic[..., k], numeric, rtol=2e-3, atol=2e-5), parameters.NAMES_ANISOTROPIC[k]
