"""Forward rendering: analytic cases, shapes, robustness, argument checks."""

import warnings

import numpy as np
import pytest

from server.material import (BRDF_MODELS, SVBRDF, Camera, PointLight, brdf, flash_light, render,
                             render_flash, render_jacobian, render_vjp)

from .conftest import random_geometry, random_svbrdf


@pytest.mark.parametrize("model", sorted(BRDF_MODELS))
def test_head_on_flash_of_flat_diffuse_is_lambert(model):
    cam = Camera.from_fov(7, 6, 70.0)
    rho = np.array([0.2, 0.5, 0.8])
    m = SVBRDF.constant((6, 7), diffuse=rho, specular=0.0, roughness=0.4, model=model)
    img = render_flash(m, cam, intensity=2.0, dtype=np.float64)
    rho = m.diffuse.astype(np.float64)
    p = cam.surface_points().astype(np.float64)
    r2 = p[..., 0] ** 2 + p[..., 1] ** 2 + 1.0
    cos = 1.0 / np.sqrt(r2)
    np.testing.assert_allclose(img, rho / np.pi * (2.0 * cos / r2)[..., None], rtol=1e-12)


def test_output_shapes_and_dtypes(rng):
    m = random_svbrdf(rng, "ggx")
    points, eye, lights = random_geometry(rng, n_lights=3)
    assert render(m, points, eye, lights).shape == (3, 6, 7, 3)
    assert render(m, points, eye, lights).dtype == np.float32
    assert render(m, points, eye, lights[0]).shape == (6, 7, 3)
    assert render(m, points, eye, tuple(lights), dtype=np.float64).dtype == np.float64
    np.testing.assert_allclose(render(m, points, eye, lights)[1], render(m, points, eye, lights[1]), rtol=1e-6)


def test_model_argument_overrides_svbrdf_model(rng):
    m = random_svbrdf(rng, "ggx")
    points, eye, lights = random_geometry(rng, n_lights=1)
    np.testing.assert_array_equal(render(m, points, eye, lights, model="model_a"),
                                  render(m.replace(model="model_a"), points, eye, lights))


def test_model_a_with_exponent_two_is_beckmann():
    """a = 2: D = exp(-tan^2 / alpha^2) / (pi alpha^2 cos^4); check one configuration."""
    m = SVBRDF.constant((1, 1), diffuse=0.0, specular=1.0, roughness=0.5, model="model_a")
    th = 0.3
    wi = np.array([np.sin(2 * th), 0.0, np.cos(2 * th)])
    f = brdf(m, wi, np.array([0.0, 0.0, 1.0]), dtype=np.float64)
    a = 0.25
    d = np.exp(-np.tan(th) ** 2 / a**2) / (np.pi * a**2 * np.cos(th) ** 4)
    np.testing.assert_allclose(f[0, 0], d / 4, rtol=1e-12)


@pytest.mark.parametrize("model", sorted(BRDF_MODELS))
def test_back_facing_grazing_and_smooth_are_finite(model):
    """Lights/eyes below the plane, grazing light, roughness 0, a sideways normal: no NaN, no warning."""
    rows, cols = 3, 4
    normal = np.tile([0.0, 0.0, 1.0], (rows, cols, 1))
    normal[0, 0] = [1.0, 0.0, 1e-6]      # almost in the plane, along the anisotropy tangent
    normal[0, 1] = [0.0, 0.0, 0.0]       # degenerate
    m = SVBRDF(diffuse=np.full((rows, cols, 3), 0.5), specular=np.full((rows, cols, 3), 0.04),
               roughness=np.zeros((rows, cols)), normal=normal, anisotropy=np.full((rows, cols), 0.5),
               model=model)
    points = Camera.from_fov(cols, rows, 60.0).surface_points()
    lights = [PointLight((0.0, 0.0, -1.0)), PointLight((10.0, 0.0, 1e-8)), PointLight((0.0, 0.0, 1.0)),
              PointLight(tuple(points[1, 1]))]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for eye in ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]):
            img = render(m, points, eye, lights, dtype=np.float64)
            _, grads = render_vjp(m, points, eye, lights, np.ones_like(img))
            jacs = [render_jacobian(m, points, eye, light)[1] for light in lights]
            assert np.all(np.isfinite(img)) and np.all(img >= 0)
            assert all(np.all(np.isfinite(g)) for g in grads.values())
            assert all(np.all(np.isfinite(j)) for jac in jacs for j in jac.values())
    assert not render(m, points, [0.0, 0.0, 1.0], lights[0]).any()         # light below the plane
    assert not render(m, points, [0.0, 0.0, -1.0], lights[2]).any()        # eye below the plane
    _, grads = render_vjp(m, points, [0.0, 0.0, -1.0], lights[2], np.ones((rows, cols, 3)))
    assert not any(g.any() for g in grads.values())


def test_bad_points_shape(rng):
    m = random_svbrdf(rng, "ggx")
    points, eye, lights = random_geometry(rng, n_lights=1)
    with pytest.raises(ValueError, match="points must have shape"):
        render(m, points[:, :-1], eye, lights)


def test_unknown_model_name(rng):
    m = random_svbrdf(rng, "ggx")
    points, eye, lights = random_geometry(rng, n_lights=1)
    with pytest.raises(ValueError, match="model must be one of"):
        render(m, points, eye, lights, model="phong")
    with pytest.raises(ValueError, match="model must be one of"):
        render(m.replace(model="cook"), points, eye, lights)


def test_mismatched_grad_shape(rng):
    m = random_svbrdf(rng, "ggx")
    points, eye, lights = random_geometry(rng, n_lights=2)
    with pytest.raises(ValueError, match="grad_out must have shape"):
        render_vjp(m, points, eye, lights, np.zeros((6, 7, 3)))
    with pytest.raises(ValueError, match="grad_out must have shape"):
        render_vjp(m, points, eye, lights[0], np.zeros((1, 6, 7, 3)))


def test_bad_eye(rng):
    m = random_svbrdf(rng, "ggx")
    points, _, lights = random_geometry(rng, n_lights=1)
    with pytest.raises(ValueError, match="eye must be"):
        render(m, points, [0.0, 1.0], lights)


@pytest.mark.parametrize("lights", [[], None, [(0.0, 0.0, 1.0)]])
def test_bad_lights(rng, lights):
    m = random_svbrdf(rng, "ggx")
    points, eye, _ = random_geometry(rng, n_lights=1)
    with pytest.raises(ValueError, match="lights must be"):
        render(m, points, eye, lights)


def test_jacobian_takes_one_light(rng):
    m = random_svbrdf(rng, "ggx")
    points, eye, lights = random_geometry(rng, n_lights=2)
    with pytest.raises(ValueError, match="light must be a single PointLight"):
        render_jacobian(m, points, eye, lights)


def test_bad_dtype(rng):
    m = random_svbrdf(rng, "ggx")
    points, eye, lights = random_geometry(rng, n_lights=1)
    with pytest.raises(ValueError, match="dtype must be"):
        render(m, points, eye, lights, dtype=np.int32)


def test_bad_svbrdf(rng):
    points, eye, lights = random_geometry(rng, n_lights=1)
    with pytest.raises(ValueError, match="svbrdf must be an SVBRDF"):
        render({"diffuse": 0.5}, points, eye, lights)


@pytest.mark.parametrize("value", [0.0, -1.0, "steep", float("nan")])
def test_bad_model_a_exponent(rng, value):
    m = random_svbrdf(rng, "model_a")
    m.metadata["model_a_exponent"] = value
    points, eye, lights = random_geometry(rng, n_lights=1)
    with pytest.raises(ValueError, match="model_a_exponent"):
        render(m, points, eye, lights)


def test_render_flash_camera_must_match_maps():
    m = SVBRDF.constant((6, 7))
    with pytest.raises(ValueError, match="camera is 7 x 6 pixels"):
        render_flash(m, Camera.from_fov(6, 7, 60.0))
    with pytest.raises(ValueError, match="camera must be a Camera"):
        render_flash(m, (7, 6))


def test_flash_offset_moves_the_light():
    cam = Camera.from_fov(7, 6, 60.0)
    m = SVBRDF.constant((6, 7), specular=0.5, roughness=0.3)
    offset = (0.1, 0.0, 0.0)
    np.testing.assert_array_equal(
        render_flash(m, cam, offset=offset),
        render(m, cam.surface_points(), cam.position, flash_light(cam, 1.0, offset)))


def test_brdf_direction_shape_is_checked():
    m = SVBRDF.constant((2, 3))
    with pytest.raises(ValueError, match="wi must broadcast"):
        brdf(m, np.zeros((3, 2, 3)), [0.0, 0.0, 1.0])
