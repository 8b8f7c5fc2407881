"""Physical properties of the models: energy, reciprocity, non-negativity (hypothesis)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from server.material import BRDF_MODELS, SVBRDF, brdf


def _hemisphere(n_theta=384, n_phi=1024):
    """Midpoint quadrature of the upper hemisphere: directions (n_theta, n_phi, 3) and solid-angle weights."""
    th = (np.arange(n_theta) + 0.5) * (np.pi / 2 / n_theta)
    ph = (np.arange(n_phi) + 0.5) * (2 * np.pi / n_phi)
    th, ph = np.meshgrid(th, ph, indexing="ij")
    w = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    return w, np.sin(th) * (np.pi / 2 / n_theta) * (2 * np.pi / n_phi)


def _albedo(model, wo, **material):
    wi, dw = _hemisphere()
    m = SVBRDF.constant(wi.shape[:2], model=model, **material)
    f = brdf(m, wi, wo, dtype=np.float64)
    return np.sum(f * (wi[..., 2] * dw)[..., None], axis=(0, 1))


def _direction(theta_deg, phi_deg=30.0):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])


@pytest.mark.parametrize("theta_o", [0.0, 85.0])
def test_diffuse_albedo_is_rho(theta_o):
    albedo = _albedo("ggx", _direction(theta_o), diffuse=1.0, specular=0.0, roughness=1.0)
    # F0 = 0 still reflects Schlick's grazing term, so drop the lobe by comparing with a zero lobe
    spec = _albedo("ggx", _direction(theta_o), diffuse=0.0, specular=0.0, roughness=1.0)
    np.testing.assert_allclose(albedo - spec, 1.0, atol=2e-4)


@pytest.mark.parametrize("roughness,anisotropy", [(1.0, None), (0.6, None), (0.3, None), (0.6, 0.7), (0.3, 0.7)])
@pytest.mark.parametrize("theta_o", [0.0, 70.0, 85.0])
def test_ggx_specular_albedo_at_most_one(roughness, anisotropy, theta_o):
    """F0 = 1: the single-scattering GGX lobe never reflects more than it receives.

    (With diffuse albedo 1 as well the sum exceeds 1: f_r = rho_d / pi + lobe has
    no energy coupling between the two terms, as glTF's and docs/conventions.md's model.)
    """
    albedo = _albedo("ggx", _direction(theta_o), diffuse=0.0, specular=1.0, roughness=roughness,
                     anisotropy=anisotropy, anisotropy_rotation=0.4)
    assert np.all(albedo <= 1.0 + 1e-4)
    assert np.all(albedo > 0.25)        # alpha = 1 loses ~70 % head-on to missing multiple scattering


def test_ggx_smooth_lobe_head_on_albedo_near_one():
    """Nearly no masking loss for a smooth surface seen head-on (a resolution check of the quadrature)."""
    albedo = _albedo("ggx", _direction(0.0), diffuse=0.0, specular=1.0, roughness=0.3)
    np.testing.assert_allclose(albedo, 0.9907, atol=2e-4)   # importance-sampled reference, 4e5 samples


DETERMINISTIC = settings(max_examples=50, derandomize=True, deadline=None, database=None)
"""A deterministic hypothesis profile for this file only (like scipy's conftest profile)."""

directions = st.tuples(st.floats(0.0, 1.45), st.floats(-np.pi, np.pi))
materials = st.fixed_dictionaries({
    "model": st.sampled_from(sorted(BRDF_MODELS)),
    "roughness": st.floats(0.0, 1.0),
    "anisotropy": st.one_of(st.none(), st.floats(0.0, 1.0)),
    "rotation": st.floats(-np.pi, np.pi),
    "tilt": st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6)),
    "specular": st.floats(0.0, 1.0),
    "diffuse": st.floats(0.0, 1.0),
    "exponent": st.floats(1.2, 4.0),
})


def _material(p):
    aniso = None if p["anisotropy"] is None else np.full((1, 1), p["anisotropy"])
    rot = None if aniso is None else np.full((1, 1), p["rotation"])
    m = SVBRDF(diffuse=np.full((1, 1, 3), p["diffuse"]), specular=np.full((1, 1, 3), p["specular"]),
               roughness=np.full((1, 1), p["roughness"]),
               normal=np.array([[[p["tilt"][0], p["tilt"][1], 1.0]]]), anisotropy=aniso,
               anisotropy_rotation=rot, model=p["model"])
    m.metadata["model_a_exponent"] = p["exponent"]
    return m


def _world(d):
    theta, phi = d
    return _direction(np.degrees(theta), np.degrees(phi))


@DETERMINISTIC
@given(materials, directions, directions)
def test_reciprocity(p, d_i, d_o):
    m = _material(p)
    wi, wo = _world(d_i), _world(d_o)
    a = brdf(m, wi, wo, dtype=np.float64)
    b = brdf(m, wo, wi, dtype=np.float64)
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-300)


@DETERMINISTIC
@given(materials, directions, directions)
def test_non_negative_and_finite(p, d_i, d_o):
    m = _material(p)
    f = brdf(m, _world(d_i), _world(d_o), dtype=np.float64)
    assert np.all(np.isfinite(f)) and np.all(f >= 0)
