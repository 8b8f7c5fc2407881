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


def _tilted(tilt_deg):
    """Unit normals (2, 2, 3) tilted by ``tilt_deg`` toward +x, +y, -x and -y (the monitor is toward -y)."""
    t = np.radians(tilt_deg)
    az = np.radians([0, 90, 180, 270])
    return np.stack([np.sin(t) * np.cos(az), np.sin(t) * np.sin(az), np.full(4, np.cos(t))], -1).reshape(2, 2, 3)


def _specular_error(rig, roughness, tilt_deg):
    """Largest error at any frequency (4,) and the DC (4,) of specular texels (F0 0.8, no diffuse)."""
    m = SVBRDF.constant((2, 2), diffuse=0.0, specular=0.8, roughness=roughness)
    m.normal[:] = _tilted(tilt_deg)
    pts, z = _texels(rig, m)
    pred = model.predict(model.prepare(rig, pts, FREQUENCIES), from_svbrdf(m).reshape(4, -1)).reshape(z.shape)
    return np.abs(pred - z)[..., 1].reshape(4, -1).max(axis=1), np.abs(z[..., 0, 1]).ravel()


@pytest.mark.parametrize("roughness", [0.1, 0.3, 0.6, 0.8])
def test_specular_model_matches_the_integral(rig, roughness):
    """Per roughness and tilt, against the simulator: the error at any frequency, relative to the lobe's DC.

    The reference is the DC of the same lobe on a flat texel (its mirror direction near the monitor's
    centre): a tilted lobe leaving the screen has a DC that tends to zero, and relative to it the
    error does not (docs/fourier.md, "Forward model", has both). Within 1.1% up to 20 degrees at
    any roughness, 2.5% at 30 degrees (0.3% below roughness 0.3); the affine slope-to-screen map
    alone is 3-7% off flat and up to 98% tilted.
    """
    err, flat = _specular_error(rig, roughness, 0.0)
    assert np.all(err <= 0.01 * flat)
    for tilt, tol in ((10.0, 0.011), (20.0, 0.011), (30.0, 0.025 if roughness > 0.3 else 0.003)):
        err, _ = _specular_error(rig, roughness, tilt)
        assert np.all(err <= tol * flat), (tilt, err / flat)


def test_slope_mixture_is_ggx():
    """The four slope Gaussians integrate to ~1 and follow the GGX density's transform k K1(k)."""
    from scipy.special import k1
    k = np.linspace(1e-6, 14, 500)
    approx = sum(beta * np.exp(-0.5 * (w * k) ** 2) for beta, w in model.SLOPE_MIXTURE)
    assert np.max(np.abs(approx - k * k1(k))) < 0.005
    assert model.KURTOSIS_EXPONENTS[0] == 0 and model.KURTOSIS_EXPONENTS[-1] == 1


def _random_texels(rig, seed=2):
    rng = np.random.default_rng(seed)
    prep = model.prepare(rig, sample_points((2, 3), 0.05), FREQUENCIES)
    u = np.column_stack([rng.uniform(0.1, 0.8, (6, 6)), rng.uniform(0.1, 0.7, 6), rng.normal(0, 0.1, (6, 2)),
                         rng.normal(0, 0.1, 6)])
    return prep, u


def test_lobe_derivatives_match_differences_at_fixed_nodes(rig, monkeypatch):
    """The analytic derivatives of the lobes' cumulants are those of their quadrature with the nodes held.

    The nodes follow the affine proposal (:func:`model._proposal`); held at the base point's, central
    differences of :func:`model.lobes` must equal the analytic derivatives (float64, to 1e-6).
    """
    prep, u = _random_texels(rig)
    q, r, k = u[:, model.SLOPES], u[:, model.ROUGHNESS], u[:, model.KURTOSIS]
    base, grads = model.lobes(prep, q, r, k, derivatives=True)
    n = model.normals(q)
    sd = (np.array([w for _, w in model.SLOPE_MIXTURE])[:, None] * np.maximum(r * r, 1e-3)
          * np.exp(k * model.KURTOSIS_EXPONENTS[:, None]))
    held = model._proposal(prep, n, model._dot(n, prep.wo), sd, slice(None))
    monkeypatch.setattr(model, "_proposal", lambda *args: held)
    h = 1e-6
    for slot in range(4):
        dq = np.zeros_like(q)
        if slot < 2:
            dq[:, slot] = h
        plus = model.lobes(prep, q + dq, r + (slot == 2) * h, k + (slot == 3) * h)
        minus = model.lobes(prep, q - dq, r - (slot == 2) * h, k - (slot == 3) * h)
        numeric = [(np.log(plus[0]) - np.log(minus[0])) / (2 * h)] + [(a - b) / (2 * h) for a, b in
                                                                        zip(plus[1:], minus[1:])]
        for name, num, ana in zip(("log amp", "mean", "cov", "skew"), numeric, grads):
            scale = np.max(np.abs(ana[slot]))
            assert np.max(np.abs(num - ana[slot])) <= 1e-6 * scale + 1e-9, (slot, name)


def test_jacobian_matches_central_differences(rig):
    """Albedo columns exactly; the lobe columns to the quadrature's error (its nodes move with the parameters)."""
    prep, u = _random_texels(rig)
    pred, jac = model.predict_jacobian(prep, u)
    np.testing.assert_allclose(pred, model.predict(prep, u), rtol=1e-12, atol=1e-15)
    scale = np.max(np.abs(jac), axis=(1, 2))
    for p in range(len(model.PARAMS)):
        du = np.zeros_like(u)
        du[:, p] = 1e-3        # the model computes in single precision: smaller steps resolve its rounding
        numeric = (model.predict(prep, u + du) - model.predict(prep, u - du)) / 2e-3
        err = np.max(np.abs(numeric - jac[..., p]), axis=(1, 2))
        tol = 1e-3 if p < model.ROUGHNESS else 0.1
        assert np.all(err <= tol * np.maximum(scale[:, p], 1e-12) + 1e-9), model.PARAMS[p]


def test_frozen_parameters_have_zero_columns(rig):
    prep = model.prepare(rig, sample_points((1, 2), 0.05), FREQUENCIES[:5])
    u = np.tile([0.5, 0.5, 0.5, 0.04, 0.04, 0.04, 0.3, 0.0, 0.0, 0.0], (2, 1))
    free = np.ones(len(model.PARAMS), bool)
    free[model.KURTOSIS] = False
    _, jac = model.predict_jacobian(prep, u, free=free)
    assert np.all(jac[..., model.KURTOSIS] == 0) and np.any(jac[..., model.ROUGHNESS] != 0)
