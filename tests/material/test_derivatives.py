"""render_jacobian, render_vjp and render_with_vjp against central finite differences, for every model."""

import numpy as np
import pytest

from server.material import MAP_NAMES, render, render_jacobian, render_vjp, render_with_vjp
from server.material.svbrdf import MAP_CHANNELS

from .conftest import random_geometry, random_svbrdf

CASES = [
    ("ggx", True, None), ("ggx", False, None),
    ("blinn_phong", False, None), ("blinn_phong", True, None),
    ("model_a", True, None), ("model_a", True, 1.5), ("model_a", False, 3.0),
]
IDS = [f"{m}-{'aniso' if a else 'iso'}-{e}" for m, a, e in CASES]
STEP = 1e-4


def _perturbed(svbrdf, name, channel, delta):
    """A copy of svbrdf with map ``name`` (channel ``channel``) shifted by ``delta``; also the actual step."""
    arr = getattr(svbrdf, name).astype(np.float64)
    moved = arr.copy()
    if arr.ndim == 2:
        moved += delta
    else:
        moved[..., channel] += delta
    moved = moved.astype(np.float32)
    actual = (moved.astype(np.float64) - arr)
    actual = actual if arr.ndim == 2 else actual[..., channel]
    return svbrdf.replace(**{name: moved}), actual


def _fd_jacobian(svbrdf, points, eye, light, name, channel):
    """Central difference of the (texel-local) rendering, all texels at once: (H, W, 3)."""
    plus, step_p = _perturbed(svbrdf, name, channel, STEP)
    minus, step_m = _perturbed(svbrdf, name, channel, -STEP)
    rp = render(plus, points, eye, light, dtype=np.float64)
    rm = render(minus, points, eye, light, dtype=np.float64)
    return (rp - rm) / (step_p - step_m)[..., None]


def _assert_close(analytic, numeric, what):
    scale = np.max(np.abs(numeric)) + 1e-12
    err = np.max(np.abs(analytic - numeric)) / scale
    assert err < 1e-4, f"{what}: relative error {err:.2e} (scale {scale:.3g})"


@pytest.mark.parametrize("model,aniso,exponent", CASES, ids=IDS)
def test_jacobian_matches_finite_differences(rng, model, aniso, exponent):
    svbrdf = random_svbrdf(rng, model, anisotropic=aniso, exponent=exponent)
    points, eye, lights = random_geometry(rng, n_lights=2)
    for light in lights:
        rad, jac = render_jacobian(svbrdf, points, eye, light, dtype=np.float64)
        np.testing.assert_allclose(rad, render(svbrdf, points, eye, light, dtype=np.float64), rtol=1e-12)
        assert list(jac) == list(svbrdf.maps())
        for name, j in jac.items():
            assert j.shape == svbrdf.shape + (3, MAP_CHANNELS[name])
            for c in range(MAP_CHANNELS[name]):
                fd = _fd_jacobian(svbrdf, points, eye, light, name, c)
                _assert_close(j[..., c], fd, f"{model} d/d{name}[{c}]")


@pytest.mark.parametrize("model,aniso,exponent", CASES, ids=IDS)
def test_vjp_is_contracted_jacobian(rng, model, aniso, exponent):
    svbrdf = random_svbrdf(rng, model, anisotropic=aniso, exponent=exponent)
    points, eye, lights = random_geometry(rng, n_lights=3)
    grad_out = rng.normal(size=(3,) + svbrdf.shape + (3,))
    rad, grads = render_vjp(svbrdf, points, eye, lights, grad_out, dtype=np.float64)
    np.testing.assert_allclose(rad, render(svbrdf, points, eye, lights, dtype=np.float64), rtol=1e-12)
    expected = {}
    for i, light in enumerate(lights):
        _, jac = render_jacobian(svbrdf, points, eye, light, dtype=np.float64)
        for name, j in jac.items():
            expected[name] = expected.get(name, 0.0) + np.einsum("hwk,hwkc->hwc", grad_out[i], j)
    assert list(grads) == list(svbrdf.maps())
    for name, g in grads.items():
        assert g.shape == getattr(svbrdf, name).shape
        want = expected[name][..., 0] if g.ndim == 2 else expected[name]
        np.testing.assert_allclose(g, want, rtol=1e-9, atol=1e-12 * np.max(np.abs(want)))


@pytest.mark.parametrize("model,aniso,exponent", CASES, ids=IDS)
@pytest.mark.parametrize("n_lights", [1, 3])
def test_render_with_vjp_equals_render_vjp(rng, model, aniso, exponent, n_lights):
    svbrdf = random_svbrdf(rng, model, anisotropic=aniso, exponent=exponent)
    points, eye, lights = random_geometry(rng, n_lights=n_lights)
    lights = lights[0] if n_lights == 1 else lights
    rad, vjp = render_with_vjp(svbrdf, points, eye, lights, dtype=np.float64)
    np.testing.assert_allclose(rad, render(svbrdf, points, eye, lights, dtype=np.float64), rtol=1e-12)
    for _ in range(2):                       # the product can be taken more than once
        grad_out = rng.normal(size=rad.shape)
        _, want = render_vjp(svbrdf, points, eye, lights, grad_out, dtype=np.float64)
        got = vjp(grad_out)
        assert list(got) == list(want)
        for name in want:
            np.testing.assert_array_equal(got[name], want[name])
    with pytest.raises(ValueError, match="grad_out must have shape"):
        vjp(np.zeros((2,) + rad.shape))


@pytest.mark.parametrize("model", ["ggx", "blinn_phong", "model_a"])
def test_vjp_matches_finite_difference_of_loss(rng, model):
    """Directional derivative of a scalar loss along a random map perturbation."""
    svbrdf = random_svbrdf(rng, model)
    points, eye, lights = random_geometry(rng, n_lights=2)
    target = rng.uniform(0, 0.3, (2,) + svbrdf.shape + (3,))

    def loss(m):
        return 0.5 * np.sum((render(m, points, eye, lights, dtype=np.float64) - target) ** 2)

    rad, grads = render_vjp(svbrdf, points, eye, lights,
                            render(svbrdf, points, eye, lights, dtype=np.float64) - target, dtype=np.float64)
    direction = {name: rng.normal(size=arr.shape) for name, arr in svbrdf.maps().items()}
    eps = 1e-4
    plus = svbrdf.replace(**{k: getattr(svbrdf, k) + eps * v for k, v in direction.items()})
    minus = svbrdf.replace(**{k: getattr(svbrdf, k) - eps * v for k, v in direction.items()})
    # the float32 maps round the step; use the realised steps in the analytic directional derivative
    analytic = sum(np.sum(grads[k] * (getattr(plus, k).astype(np.float64) - getattr(minus, k))) for k in direction)
    numeric = loss(plus) - loss(minus)
    assert abs(analytic - numeric) < 1e-4 * abs(numeric)


def test_map_names_cover_jacobian_keys(rng):
    svbrdf = random_svbrdf(rng, "ggx")
    points, eye, lights = random_geometry(rng, n_lights=1)
    _, jac = render_jacobian(svbrdf, points, eye, lights[0])
    assert tuple(jac) == MAP_NAMES
    assert all(j.dtype == np.float32 for j in jac.values())


def test_blinn_phong_ignores_anisotropy(rng):
    svbrdf = random_svbrdf(rng, "blinn_phong")
    points, eye, lights = random_geometry(rng, n_lights=1)
    _, jac = render_jacobian(svbrdf, points, eye, lights[0])
    assert not jac["anisotropy"].any() and not jac["anisotropy_rotation"].any()
    iso = svbrdf.replace(anisotropy=None, anisotropy_rotation=None)
    np.testing.assert_array_equal(render(svbrdf, points, eye, lights), render(iso, points, eye, lights))
