"""The Gaussian forward model: against the brute-force simulator, and its Jacobian against differences."""

import numpy as np
import pytest

from server.fourier import FREQUENCIES, default_rig, sample_points, simulate
from server.fourier import model
from server.fourier.solve import from_svbrdf
from server.material import SVBRDF


@pytest.fixture(scope="module")
def rig():
    return default_rig()


def _texels(rig, material):
    pts = sample_points(material.shape, 0.05)
    z, _ = simulate(material, rig, pts)
    return pts, z


@pytest.mark.parametrize("normal", [(0.0, 0.0), (0.15, -0.1)])
def test_diffuse_model_matches_the_integral(rig, normal):
    m = SVBRDF.constant((2, 2), diffuse=0.8, specular=0.0, roughness=1.0)
    n = np.array([normal[0], normal[1], 1.0])
    m.normal[:] = n / np.linalg.norm(n)
    pts, z = _texels(rig, m)
    pred = model.predict(model.prepare(rig, pts, FREQUENCIES), from_svbrdf(m).reshape(4, -1)).reshape(z.shape)
    assert np.max(np.abs(pred - z)) < 0.005 * np.max(np.abs(z))


@pytest.mark.parametrize("roughness, tol", [(0.08, 0.01), (0.2, 0.03)])   # rough, tilted lobes: see docs/fourier.md
def test_specular_model_matches_the_integral(rig, roughness, tol):
    m = SVBRDF.constant((2, 2), diffuse=0.0, specular=0.8, roughness=roughness)
    n = np.array([0.05, 0.08, 1.0])
    m.normal[:] = n / np.linalg.norm(n)
    pts, z = _texels(rig, m)
    pred = model.predict(model.prepare(rig, pts, FREQUENCIES), from_svbrdf(m).reshape(4, -1)).reshape(z.shape)
    assert np.max(np.abs(pred - z)) < tol * np.max(np.abs(z))


def test_slope_mixture_is_ggx():
    """The four slope Gaussians integrate to ~1 and follow the GGX density's transform k K1(k)."""
    from scipy.special import k1
    k = np.linspace(1e-6, 14, 500)
    approx = sum(beta * np.exp(-0.5 * (w * k) ** 2) for beta, w in model.SLOPE_MIXTURE)
    assert np.max(np.abs(approx - k * k1(k))) < 0.005
    assert model.KURTOSIS_EXPONENTS[0] == 0 and model.KURTOSIS_EXPONENTS[-1] == 1


def test_jacobian_matches_central_differences(rig):
    rng = np.random.default_rng(2)
    pts = sample_points((2, 3), 0.05)
    prep = model.prepare(rig, pts, FREQUENCIES)
    u = np.column_stack([rng.uniform(0.1, 0.8, (6, 6)), rng.uniform(0.1, 0.5, 6), rng.normal(0, 0.1, (6, 2)),
                         rng.normal(0, 0.1, 6)])
    pred, jac = model.predict_jacobian(prep, u)
    np.testing.assert_allclose(pred, model.predict(prep, u), rtol=1e-12, atol=1e-15)
    scale = np.max(np.abs(jac), axis=(1, 2))
    for p in range(len(model.PARAMS)):
        du = np.zeros_like(u)
        du[:, p] = 1e-3        # the model computes in single precision: smaller steps resolve its rounding
        numeric = (model.predict(prep, u + du) - model.predict(prep, u - du)) / 2e-3
        err = np.max(np.abs(numeric - jac[..., p]), axis=(1, 2))
        assert np.all(err <= 1e-3 * np.maximum(scale[:, p], 1e-12) + 1e-9), model.PARAMS[p]


def test_frozen_parameters_have_zero_columns(rig):
    prep = model.prepare(rig, sample_points((1, 2), 0.05), FREQUENCIES[:5])
    u = np.tile([0.5, 0.5, 0.5, 0.04, 0.04, 0.04, 0.3, 0.0, 0.0, 0.0], (2, 1))
    free = np.ones(len(model.PARAMS), bool)
    free[model.KURTOSIS] = False
    _, jac = model.predict_jacobian(prep, u, free=free)
    assert np.all(jac[..., model.KURTOSIS] == 0) and np.any(jac[..., model.ROUGHNESS] != 0)
