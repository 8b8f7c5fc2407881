"""Step 4: the final fit from the initial one, and the Laplace-approximation confidence."""

import numpy as np
import pytest

from server.material import parameters
from server.material.uncertainty import TOLERANCES
from server.synth import MATERIALS
from server.twoshot.final_fit import confidence, final_fit
from server.twoshot.initial_fit import TileFit, initial_fit
from test_twoshot_initial_fit import CAMERA, LIGHT, exact_stack


@pytest.fixture(scope="module")
def problem():
    truth = MATERIALS["bumpy_plastic"]((24, 24), rng=5, feature_px=6.0)
    stack = exact_stack(truth)
    rng = np.random.default_rng(0)
    noisy = stack.values * (1 + 0.02 * rng.standard_normal(stack.values.shape)).astype(np.float32)
    stack = type(stack)(noisy, stack.points, stack.weights)
    first = initial_fit(stack, eye=CAMERA.position, light=LIGHT, iterations=3)
    return truth, stack, first


def test_final_fit_continues_from_the_initial_fit(problem):
    truth, stack, first = problem
    fit, unc = final_fit(stack, first, eye=CAMERA.position, light=LIGHT, iterations=4)
    assert fit.report["cost_end"] <= fit.report["cost_start"]
    assert fit.priors.smoothness["slope"] == pytest.approx(2 * first.priors.smoothness["slope"])
    angle = lambda m: np.degrees(np.arccos(np.clip(np.sum(m.normal * truth.normal, -1), -1, 1))).mean()
    assert angle(fit.svbrdf) <= angle(first.svbrdf) + 0.5
    assert unc.confidence.shape == (24, 24) and 0 <= unc.confidence.min() <= unc.confidence.max() <= 1
    summary = fit.report["confidence"]
    assert summary["chi2"] > 0 and summary["median_normal_std_deg"] > 0


def test_confidence_falls_where_the_data_is_missing(problem):
    _, stack, first = problem
    weights = stack.weights.copy()
    weights[1:, :12, :12] = 0                        # the top-left quarter is seen in one tile only
    sparse = type(stack)(stack.values, stack.points, weights)
    unc = confidence(sparse, first.theta, eye=CAMERA.position, light=LIGHT, priors=first.priors)
    seen_once, seen_all = unc.normal_std_deg[2:10, 2:10], unc.normal_std_deg[14:22, 14:22]
    assert np.median(seen_once) > 2 * np.median(seen_all)
    assert np.median(unc.confidence[2:10, 2:10]) < np.median(unc.confidence[14:22, 14:22])
    assert set(TOLERANCES) == {"normal_deg", "diffuse_rel", "roughness"}


def test_a_metals_free_diffuse_does_not_sink_its_confidence():
    # beside F0 ~ 0.9 the photos leave log rho_d of a metal almost free (a standard deviation of about 2 here);
    # relative to the pixel's whole albedo its diffuse is known to about 12 % (the marginal of the pixel's
    # covariance, its trade-off with the specular included, inflated by the residual of a 3-iteration fit)
    truth = MATERIALS["brushed_metal"]((24, 24), rng=5, feature_px=8.0, streak_px=24.0)
    stack = exact_stack(truth)
    first = initial_fit(stack, eye=CAMERA.position, light=LIGHT, iterations=3)
    unc = confidence(stack, first.theta, eye=CAMERA.position, light=LIGHT, priors=first.priors)
    assert np.median(unc.diffuse_rel_std) < 0.75 * TOLERANCES["diffuse_rel"]
    assert np.median(unc.confidence) > 0.5


def test_final_fit_arguments(problem):
    _, stack, first = problem
    with pytest.raises(ValueError, match="TileFit"):
        final_fit(stack, first.theta, eye=CAMERA.position, light=LIGHT)
    small = TileFit(first.svbrdf.crop(slice(0, 12), slice(0, 12)), first.theta[:12, :12], {}, first.priors)
    with pytest.raises(ValueError, match="stack tiles"):
        final_fit(stack, small, eye=CAMERA.position, light=LIGHT)
    assert parameters.n_params(first.anisotropic) == first.theta.shape[-1]
