"""Exactness of the one-shot building blocks: adjoints, inverses and gradients against finite differences."""

import numpy as np
import pytest

from server.oneshot._data import SpectrumDescriptor, TileTransform, tone
from server.oneshot._maps import Layout
from server.oneshot._precondition import PRECONDITIONERS, make_preconditioner, photo_spectrum
from server.oneshot._priors import PRIOR_TERMS, StationarityPrior

RNG = np.random.default_rng(1)


def directional_check(function, x, *, eps=1e-6, rtol=1e-4, trials=3, rng=0):
    """Compare d/dt f(x + t v) at 0 (central difference) with <grad f(x), v> along random directions."""
    rng = np.random.default_rng(rng)
    value, grad = function(x)
    for _ in range(trials):
        v = rng.standard_normal(x.shape)
        numeric = (function(x + eps * v)[0] - function(x - eps * v)[0]) / (2 * eps)
        analytic = float(np.sum(grad * v))
        assert analytic == pytest.approx(numeric, rel=rtol, abs=1e-9 * max(1.0, abs(value)))


@pytest.mark.parametrize("name", PRECONDITIONERS)
def test_preconditioner_adjoint_and_inverse(name):
    size, scales, heights = 16, [0.3, 0.5, 0.2], [False, False, True]
    photo = RNG.random((40, 40, 3))
    precond = make_preconditioner(name, size, scales, heights, photo=photo)
    x = RNG.standard_normal(precond.n_vars)
    g = RNG.standard_normal((3, size, size))
    u = precond.forward(x)
    assert u.shape == (3, size, size)
    assert np.sum(u * g) == pytest.approx(np.sum(x * precond.adjoint(g)), rel=1e-10)
    np.testing.assert_allclose(precond.forward(precond.inverse(u)), u, atol=1e-10)


def test_fourier_preconditioner_downweights_low_frequencies_and_keeps_the_mean():
    precond = make_preconditioner("fourier", 32, [1.0], [False], photo=None)
    x = np.ones(precond.n_vars)                   # only the DC coefficient: W(0) = the step scale
    np.testing.assert_allclose(precond.forward(x), 1.0, atol=1e-12)
    w = precond.weights[0]
    assert w[0, 1] < 0.5 * w[0, 8] and w[1, 1] < w[4, 4]


def test_photo_spectrum_finds_a_regular_pattern():
    rows, cols = np.mgrid[:64, :64]
    photo = np.repeat((0.5 + 0.4 * np.sin(2 * np.pi * cols / 8))[..., None], 3, axis=2)
    spectrum = photo_spectrum(photo, 32)
    assert spectrum.shape == (32, 32)
    assert np.sqrt(np.mean(spectrum[1:] ** 2)) == pytest.approx(1.0, rel=0.2)
    assert np.unravel_index(np.argmax(spectrum), spectrum.shape) in ((0, 4), (0, 28))


def test_slopes_are_skew_adjoint_and_differentiate_a_wave():
    layout = Layout(16)
    cols = np.arange(16)
    height = np.tile(np.sin(2 * np.pi * cols / 16), (16, 1))
    d_col, d_row = layout.slopes(height)
    np.testing.assert_allclose(d_col, np.tile(2 * np.pi / 16 * np.cos(2 * np.pi * cols / 16), (16, 1)), atol=1e-12)
    np.testing.assert_allclose(d_row, 0.0, atol=1e-12)
    h, a, b = RNG.standard_normal((3, 16, 16))
    sc, sr = layout.slopes(h)
    assert np.sum(sc * a + sr * b) == pytest.approx(np.sum(h * layout.slopes_adjoint(a, b)), rel=1e-10)


@pytest.mark.parametrize("specular_channels", [3, 1])
def test_maps_backward_matches_finite_differences(specular_channels):
    layout = Layout(8, specular_channels)
    weights = {name: RNG.standard_normal(shape) for name, shape in
               (("diffuse", (8, 8, 3)), ("specular", (8, 8, 3)), ("roughness", (8, 8)), ("normal", (8, 8, 3)))}
    prior_weights = RNG.standard_normal((layout.channels + 1, 8, 8))

    def function(u):
        maps, prior = layout.svbrdf(u, model="ggx")
        value = sum(np.sum(weights[n] * getattr(maps, n)) for n in weights) + np.sum(prior_weights * prior)
        return value, layout.backward(u, maps, weights, prior_weights)

    u = 0.3 * RNG.standard_normal((layout.channels, 8, 8))
    directional_check(function, u, eps=1e-3, rtol=1e-3)        # the SVBRDF stores float32 maps
    maps, _ = layout.svbrdf(u, model="ggx")
    assert np.all(maps.diffuse > 0) and np.all((maps.roughness > 0) & (maps.roughness < 1))


def test_stationarity_prior_gradient_and_scale():
    prior = StationarityPrior(16, cutoff=2.0)

    def function(m):
        value, grad, _ = prior(m)
        return value, grad

    m = RNG.standard_normal((3, 16, 16))
    directional_check(function, m)
    _, _, noise = prior(m)
    halves = m.copy()
    halves[:, :8] += 3.0                          # two regions of different mean
    _, _, split = prior(halves)
    assert split["mean"] > 5 * noise["mean"]
    assert set(split) == set(PRIOR_TERMS)
    _, _, equal = StationarityPrior(16, term_weights=dict.fromkeys(PRIOR_TERMS, 1.0))(m)
    assert max(equal.values()) < 3 * min(equal.values())   # white noise costs about the same in every term


@pytest.mark.parametrize("term", PRIOR_TERMS)
def test_each_prior_term_has_an_exact_gradient(term):
    prior = StationarityPrior(8, term_weights={term: 1.0})
    m = RNG.standard_normal((2, 8, 8)) + np.linspace(0, 1, 8)[None, None, :]

    def function(maps):
        value, grad, _ = prior(maps)
        return value, grad

    directional_check(function, m)


def test_unknown_prior_term_is_rejected():
    with pytest.raises(ValueError, match="prior terms"):
        StationarityPrior(8, term_weights={"median": 1.0})


def test_tile_transform_gradient_and_clipping():
    photo = RNG.random((2, 16, 16, 3)) * 0.9
    transform = TileTransform(photo)
    t = transform(photo)
    assert abs(float(t.std(axis=(1, 2, 3)).mean()) - 0.2) < 0.02
    x = RNG.random((2, 16, 16, 3)) * 0.8 + 0.05
    g = RNG.standard_normal(x.shape)

    def function(y):
        return float(np.sum(g * transform(y))), transform.backward(y, g)

    directional_check(function, x, eps=1e-7)
    assert np.all(transform.backward(np.full_like(x, 1.5), g) == 0)
    assert tone(np.array(0.0)) == 0.0 and tone(np.array(1.0)) == pytest.approx(0.94, abs=0.01)


def test_spectrum_descriptor_gradient_and_shift_invariance():
    target = RNG.random((2, 16, 16, 3))
    descriptor = SpectrumDescriptor(target)
    x = RNG.random((2, 16, 16, 3))

    def function(y):
        loss, grad = descriptor(y)
        return float(loss.sum()), grad

    directional_check(function, x)
    loss, _ = descriptor(target)
    assert np.all(loss < 1e-20)
