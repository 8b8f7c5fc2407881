"""The parts of the multi-flash fit: parameters and residuals, start, clusters and priors, shared unknowns."""

import numpy as np
import pytest

from server.material import SVBRDF, PointLight, parameters, render
from server.material.microfacet import roughness_from_logit, roughness_logit
from server.material.uncertainty import Noise
from server.multiflash._fit_model import CHROMA_BASIS, Layout, TexelProblem
from server.multiflash._fit_priors import (ONE_PHOTO_GAIN, Clusters, assign, cluster_statistics, diffuse_features,
                                           find_clusters, guide_chroma, prior_arrays)
from server.multiflash._fit_shared import OFFSET_RANGE, SharedState, cluster_step, shared_step, total_cost
from server.multiflash._fit_start import flat_geometry, start_diffuse, start_exposures, start_specular
from test_multiflash_fit import EXPOSURES, OFFSET, synthetic


def _problem(obs, layout, *, exposures=EXPOSURES, offset=OFFSET, log_colour=None):
    n = obs.shape[0] * obs.shape[1]
    state = SharedState(np.array(exposures, np.float64), obs.eyes, obs.rotations, np.array(offset, np.float64),
                        obs.lights)
    problem = TexelProblem(layout, obs.images.reshape(obs.count, n, 3), obs.seen.reshape(obs.count, n),
                           obs.clipped.reshape(obs.count, n), obs.points().reshape(n, 3), obs.eyes, state.lights(),
                           state.exposures, Noise(), log_colour)
    return problem, state


def _truth_unknowns(truth, layout, log_colour=None):
    theta = parameters.encode_svbrdf(truth, anisotropic=layout.anisotropic).reshape(-1, layout.matrix.shape[0])
    return layout.reduce(theta, log_colour)


@pytest.fixture(scope="module")
def small():
    """A 28 x 52 crop of the synthetic capture (both materials, two highlights), exact, nothing clipped or hidden."""
    obs, truth = synthetic(noise=0.0, clip=False, border=False)
    crop = (slice(6, 34), slice(6, 58))
    obs.images, obs.seen, obs.clipped = (a[:, crop[0], crop[1]].copy() for a in (obs.images, obs.seen, obs.clipped))
    keep = SVBRDF(diffuse=truth.diffuse[crop], specular=truth.specular[crop], roughness=truth.roughness[crop],
                  normal=truth.normal[crop])
    # texel positions of the crop in the full map's frame: shift the eyes and lights instead
    full = np.zeros(3)
    full[0] = (crop[1].start + (52 - 1) / 2 - (64 - 1) / 2) * obs.texel_size
    full[1] = -((crop[0].start + (28 - 1) / 2) - (48 - 1) / 2) * obs.texel_size
    obs.eyes, obs.lights = obs.eyes - full, obs.lights - full
    return obs, keep


def test_chroma_basis_and_layout_round_trip():
    assert np.allclose(CHROMA_BASIS.T @ CHROMA_BASIS, np.eye(2)) and np.allclose(CHROMA_BASIS.sum(axis=0), 0)
    rng = np.random.default_rng(0)
    for free, aniso in ((True, False), (False, False), (False, True)):
        layout = Layout(free_colour=free, anisotropic=aniso)
        assert layout.size == 7 + 2 * free + 2 * aniso and len(layout.names) == layout.size
        x = rng.normal(0, 0.3, (10, layout.size))
        colour = None if free else np.log(rng.uniform(0.3, 1.0, (10, 3)))
        theta = layout.expand(x, colour)
        assert theta.shape == (10, parameters.n_params(aniso))
        assert np.allclose(layout.reduce(theta, colour), x)
        assert np.allclose(theta[:, 0:3].mean(axis=1), x[:, 0])              # d0: mean log diffuse
    tied = Layout(free_colour=False, anisotropic=False)
    colour = np.log(np.array([[1.0, 0.7, 0.3]]))
    theta = tied.expand(np.array([[0, 0, 0, np.log(0.8), 0, 0, 0]]), colour)
    assert np.allclose(np.exp(theta[0, 3:6]), [0.8, 0.56, 0.24])             # F0 = exp(s0) * colour


@pytest.mark.parametrize("free, aniso", [(True, False), (False, False), (False, True)])
def test_residual_jacobian_matches_finite_differences(small, free, aniso):
    obs, truth = small
    layout = Layout(free_colour=free, anisotropic=aniso)
    rng = np.random.default_rng(1)
    n = truth.shape[0] * truth.shape[1]
    colour = None if free else np.log(rng.uniform(0.4, 1.0, (n, 3)))
    problem, _ = _problem(obs, layout, log_colour=colour)
    x = _truth_unknowns(truth, layout, colour) + rng.normal(0, 0.05, (n, layout.size))
    if aniso:
        x[:, layout.index["w0"]] += 0.3
    x = problem.project(x)
    (_, e, jac), = problem.residuals(x, True)
    (_, e_last, jac_last), = problem.linearised(None, True)                 # the last Jacobian, replayed
    assert e_last is e and jac_last is jac and next(problem.linearised(None, False))[2] is None
    step = 1e-3                              # the maps are float32 (SVBRDF): a smaller step measures their rounding
    for k in range(layout.size):
        up, down = x.copy(), x.copy()
        up[:, k] += step
        down[:, k] -= step
        (_, e_up, _), = problem.residuals(up, False)
        (_, e_down, _), = problem.residuals(down, False)
        numeric = (e_up - e_down) / (2 * step)
        assert np.abs(jac[:, :, k] - numeric).max() < 2e-3 * np.abs(numeric).max() + 1e-6, layout.names[k]


def test_clipped_observations_are_one_sided(small):
    obs, truth = small
    layout = Layout(free_colour=False, anisotropic=False)
    problem, _ = _problem(obs, layout)
    x = _truth_unknowns(truth, layout)
    theta = problem.theta(x)
    _, e, _, _ = problem.photo(0, theta, jacobian=False)
    problem.clipped = problem.clipped.copy()                              # a view of the shared fixture's
    problem.clipped[0, :] = True
    problem.images[0] *= 0.5                                              # the rendering exceeds the bound
    _, e_bound, jac, active = problem.photo(0, theta, jacobian=True)
    assert np.all(e_bound == 0) and np.all(jac == 0) and np.all(active == 0)
    problem.images[0] *= 4.0                                              # the rendering falls short of it
    _, e_short, jac, _ = problem.photo(0, theta, jacobian=True)
    assert np.all(e_short < 0) and np.any(jac != 0)
    problem.scale[1] = 0.0                                                # a photo seeing nothing adds nothing
    _, e_unseen, _, _ = problem.photo(1, theta, jacobian=False)
    assert np.all(e_unseen == 0) and np.abs(e).max() < 1.0


def test_offset_derivative_predicts_a_small_move(small):
    obs, truth = small
    layout = Layout(free_colour=False, anisotropic=False)
    problem, state = _problem(obs, layout)
    theta = problem.theta(_truth_unknowns(truth, layout))
    i, move = 1, np.array([0.004, -0.003])
    derivative = problem.offset_derivative(i, theta, state.rotations[i], 1e-4)
    _, e0, _, _ = problem.photo(i, theta, jacobian=False)
    state.offset[:2] += move
    problem.lights = state.lights()
    _, e1, _, _ = problem.photo(i, theta, jacobian=False)
    predicted = derivative @ move
    assert np.abs(e1 - e0 - predicted).max() < 0.1 * np.abs(e1 - e0).max()


def test_flat_geometry_of_a_camera_straight_above():
    points = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    eye = np.array([[0.0, 0.0, 2.0]])
    gain, half = flat_geometry(points, eye, eye)
    assert np.isclose(gain[0, 0], 1 / (np.pi * 4)) and half[0, 0] == 0
    r = np.hypot(0.5, 2.0)
    assert np.isclose(gain[0, 1], (2.0 / r) / (np.pi * r * r)) and np.isclose(half[0, 1], np.degrees(np.arctan(0.25)))
    gain, _ = flat_geometry(points, eye, np.array([[3.0, 0.0, -1.0]]))                 # a light below the plane
    assert np.all(gain == 0)


def test_start_recovers_a_lambertian_sample(small):
    obs, truth = small
    n = truth.shape[0] * truth.shape[1]
    matte = SVBRDF(diffuse=truth.diffuse, specular=np.zeros(truth.shape + (3,)), roughness=truth.roughness)
    lights = obs.eyes + np.einsum("nki,k->ni", obs.rotations, OFFSET)
    points = obs.points()
    images = np.stack([e * render(matte, points, eye, PointLight(light), dtype=np.float64)
                       for e, eye, light in zip(EXPOSURES, obs.eyes, lights)]).reshape(obs.count, n, 3)
    usable = np.ones((obs.count, n), bool)
    gain, half = flat_geometry(points.reshape(n, 3).astype(np.float64), obs.eyes, lights)
    exposures = start_exposures(images, usable, gain, half, np.ones(obs.count))
    assert exposures[0] == 1 and np.allclose(exposures, EXPOSURES, rtol=1e-3)
    usable[1:, :10] = False                                       # seen by the first photo only
    usable[:, 10] = False                                         # seen by none
    diffuse, known = start_diffuse(images, usable, gain, half, exposures)
    assert not known[10] and known[:10].all() and np.allclose(diffuse[known], truth.diffuse.reshape(n, 3)[known],
                                                              rtol=1e-3)
    few = start_exposures(images[:, :5], usable[:, :5], gain[:, :5], half[:, :5], np.array(EXPOSURES) * 2)
    assert np.allclose(few, EXPOSURES)                            # too few common texels: the given ratios


def test_start_finds_specular_and_roughness():
    obs, _ = synthetic(noise=0.0, clip=False, border=False)
    shape = obs.shape
    truth = SVBRDF.constant(shape, diffuse=(0.4, 0.3, 0.2), specular=0.05, roughness=0.3)
    n = shape[0] * shape[1]
    points = obs.points().reshape(n, 3).astype(np.float64)
    lights = obs.eyes + np.einsum("nki,k->ni", obs.rotations, OFFSET)
    images = np.stack([e * render(truth, obs.points(), eye, PointLight(light), dtype=np.float64)
                       for e, eye, light in zip(EXPOSURES, obs.eyes, lights)]).reshape(obs.count, n, 3)
    usable, seen = np.ones((obs.count, n), bool), np.ones((obs.count, n))
    gain, half = flat_geometry(points, obs.eyes, lights)
    diffuse, _ = start_diffuse(images, usable, gain, half, np.array(EXPOSURES))
    start, f0, rough, anisotropy, _, gain = start_specular(images, usable, seen, points, obs.eyes, lights,
                                                           np.array(EXPOSURES), diffuse, gain, Noise(), shape)
    assert np.all(anisotropy == 0) and np.all(gain == 0)
    assert abs(np.median(rough) - 0.3) < 0.11 and 0.02 < np.median(f0) < 0.12
    assert np.allclose(np.median(start, axis=0), (0.4, 0.3, 0.2), rtol=0.1)         # the level refitted, the colour kept


def test_clusters_of_one_and_two_materials():
    rng = np.random.default_rng(2)
    one = np.clip(rng.normal([0.5, 0.3, 0.2], 0.01, (500, 3)), 0, None)
    assert len(find_clusters(diffuse_features(one), np.ones(500))) == 1
    two = np.concatenate([one, np.clip(rng.normal([0.1, 0.2, 0.45], 0.01, (300, 3)), 0, None)])
    features = diffuse_features(two)
    centres = find_clusters(features, np.ones(800))
    labels = assign(features, centres)
    assert len(centres) == 2 and len(set(labels[:500])) == 1 and len(set(labels[500:])) == 1
    assert labels[0] != labels[-1]
    assert np.array_equal(centres, find_clusters(features, np.ones(800)))                  # deterministic
    hidden = np.ones(800)
    hidden[500:] = 0                                                  # unseen texels are no material
    assert len(find_clusters(features, hidden)) == 1
    assert find_clusters(features, np.zeros(800)).shape == (1, 3)


def test_cluster_statistics_decide_metals_and_colours():
    n = 200
    labels = np.repeat([0, 1], n // 2)
    diffuse = np.where(labels[:, None] == 0, [0.5, 0.3, 0.2], [0.01, 0.01, 0.01])
    gold = np.array([1.0, 0.71, 0.29]) * 0.9
    rng = np.random.default_rng(3)
    log_f0 = np.log(np.where(labels[:, None] == 0, 0.04, gold) * np.exp(rng.normal(0, 0.05, (n, 3))))
    z = np.where(labels == 0, roughness_logit(0.4), roughness_logit(0.2)) + rng.normal(0, 0.05, n)
    seen = np.ones(n, bool)
    precision = np.ones(n)
    centres = np.zeros((2, 3))
    coloured = cluster_statistics(centres, labels, seen, diffuse, log_f0, z, precision, coloured=True)
    assert isinstance(coloured, Clusters) and coloured.metal.tolist() == [False, True]
    assert np.allclose(coloured.colour[0], 1) and np.allclose(coloured.colour[1], gold / 0.9, atol=0.05)
    assert np.isclose(np.exp(coloured.specular[1]), 0.9, rtol=0.05) and np.isclose(np.exp(coloured.specular[0]),
                                                                                   0.04, rtol=0.1)
    assert np.allclose(roughness_from_logit(coloured.roughness), [0.4, 0.2], atol=0.02)
    assert np.allclose(coloured.share, 0.5)
    grey = cluster_statistics(centres, labels, seen, diffuse, log_f0, z, precision, coloured=False)
    assert np.allclose(grey.colour, 1) and grey.metal[1]
    listed = coloured.as_dict(roughness_from_logit)
    assert listed[1]["metal"] and abs(listed[0]["roughness"] - 0.4) < 0.02


def test_prior_weights_grow_where_few_photos_see():
    layout = Layout(free_colour=False, anisotropic=True)
    clusters = Clusters(np.zeros((2, 3)), np.array([0.5, 0.5]), np.log([0.04, 0.8]), np.array([0.0, -1.0]),
                        np.ones((2, 3)), np.array([False, True]), np.full((2, 3), 0.3))
    labels, usable = np.array([0, 1, 1]), np.array([1.0, 1.0, 6.0])
    weight, target = prior_arrays(layout, 3, priors=1.0, clusters=clusters, labels=labels, usable=usable)
    s0, z = layout.index["s0"], layout.index["z"]
    assert np.allclose(target[:, s0], np.log([0.04, 0.8, 0.8])) and np.allclose(target[:, z], [0.0, -1.0, -1.0])
    assert np.isclose(weight[0, s0] / weight[2, s0], np.sqrt(ONE_PHOTO_GAIN / (1 + (ONE_PHOTO_GAIN - 1)
                                                                                * np.exp(-5.0))))
    assert weight[0, layout.index["d0"]] == 0 and weight[0, layout.index["w0"]] > 0
    start, start_target = prior_arrays(Layout(free_colour=True, anisotropic=False), 3, priors=4.0,
                                       guide=(np.ones((3, 2)), np.array([1.0, 0.0, 0.25])))
    assert np.isclose(start_target[0, 3], np.log(0.04)) and start[0, 4] > 0            # colour toward grey
    assert start[0, 1] == 2 * start[2, 1] and start[1, 1] == 0 and np.allclose(start_target[:, 1:3], 1)
    assert not np.any(prior_arrays(layout, 3, priors=0.0)[0])


def test_guide_chroma_removes_the_room_light():
    rng = np.random.default_rng(4)
    diffuse = rng.uniform(0.1, 0.7, (24, 32, 3))
    specular = np.full((24, 32, 3), 0.04)
    room = np.array([1.0, 0.8, 0.55]) * np.exp(0.2 * np.linspace(-1, 1, 32))[None, :, None]
    guide = room * (diffuse + specular)
    start = np.full_like(diffuse, 0.3)                                 # the room light comes from the maps' mean
    target, weight = guide_chroma(guide, None, start, specular)
    error = target - np.log(diffuse) @ CHROMA_BASIS
    assert np.all(weight == 1) and np.abs(error - np.median(error, axis=(0, 1))).max() < 0.2
    target, _ = guide_chroma(guide, None, diffuse, specular)           # with the right maps: exact
    assert np.abs(target - np.log(diffuse) @ CHROMA_BASIS)[4:-4, 4:-4].max() < 0.02
    dark = guide.copy()
    dark[0, 0] = 0.0
    assert guide_chroma(dark, np.full((24, 32), 0.5), diffuse, specular)[1][0, 0] == 0


def test_shared_step_recovers_exposures_and_the_flash_offset(small):
    obs, truth = small
    layout = Layout(free_colour=False, anisotropic=False)
    problem, state = _problem(obs, layout, exposures=(1.0, 0.8, 1.0, 1.2, 1.0), offset=(0.0, 0.0, 0.0))
    x = _truth_unknowns(truth, layout)
    weight, _ = prior_arrays(layout, len(x), priors=1.0)
    target = x.copy()                                                 # the start's weights, about the truth
    before = total_cost(problem, x, weight, target)
    for _ in range(4):
        x, (start, end) = shared_step(problem, x, weight, target, state, fit_offset=True)
        assert end <= start
    assert total_cost(problem, x, weight, target) < 0.2 * before
    assert np.allclose(state.exposures, EXPOSURES, rtol=0.01) and np.allclose(state.offset[:2], OFFSET[:2], atol=2e-3)
    assert np.allclose(problem.lights, state.lights())


def _radii(count, shape, rng):
    """Radii (count, H, W) of the grid's texels in photos centred at random places (half-diagonals, up to ~0.9)."""
    rows, cols = shape
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    centres = rng.uniform([0, 0], [rows, cols], (count, 2))
    half = 0.5 * np.hypot(rows, cols) * 1.2
    return np.stack([np.hypot(r - a, c - b) / half for a, b in centres]).astype(np.float32)


def test_shared_step_recovers_the_vignetting(small):
    obs, truth = small
    radii = _radii(obs.count, obs.shape, np.random.default_rng(4))
    n = obs.shape[0] * obs.shape[1]
    layout = Layout(free_colour=False, anisotropic=False)
    problem, state = _problem(obs, layout, exposures=(1.0, 0.8, 1.0, 1.2, 1.0))
    lens = 1.0 - 0.3 * radii.reshape(obs.count, n) ** 2
    vignetted = TexelProblem(layout, problem.images * lens[..., None], obs.seen.reshape(obs.count, n),
                             obs.clipped.reshape(obs.count, n), problem.points, obs.eyes, state.lights(),
                             state.exposures, Noise(), radii=radii.reshape(obs.count, n))
    state.vignetting = 0.0
    x = _truth_unknowns(truth, layout)
    weight, _ = prior_arrays(layout, len(x), priors=1.0)
    for _ in range(4):
        x, (start, end) = shared_step(vignetted, x, weight, x.copy(), state, fit_offset=False)
        assert end <= start
    assert abs(state.vignetting - 0.3) < 0.01 and np.allclose(state.exposures, EXPOSURES, rtol=0.01)
    assert np.isclose(vignetted.vignetting, state.vignetting) and not state.vignetting_at_limit()
    plain, plain_state = _problem(obs, layout)                        # no radii: nothing to fit, nothing changes
    plain_state.vignetting = 0.0
    shared_step(plain, x, weight, x.copy(), plain_state, fit_offset=False)
    assert plain_state.vignetting == 0.0 and plain.lens is None


def test_shared_state_lights_and_offset_range():
    eyes = np.array([[0.0, 0.0, 1.0], [0.3, 0.0, 1.0]])
    rotations = np.stack([np.diag([1.0, -1.0, -1.0])] * 2)
    state = SharedState(np.ones(2), eyes, rotations, np.array([0.01, 0.02, 0.0]), eyes + 5.0)
    assert np.allclose(state.lights(), eyes + [0.01, -0.02, 0.0])     # camera y is down: world -y
    state.offset[:2] = [1.0, -0.001]
    assert state.clip_offset() and np.isclose(state.offset[0], OFFSET_RANGE * state.distance)
    assert state.offset[1] == -0.001
    state.offset[0] = 0.03
    assert not state.clip_offset() and state.offset[0] == 0.03
    state.offset = None
    assert np.allclose(state.lights(), eyes + 5.0)                    # the given flash positions


def test_cluster_step_fits_the_material(small):
    obs, truth = small
    layout = Layout(free_colour=False, anisotropic=False)
    problem, _ = _problem(obs, layout)
    x = _truth_unknowns(truth, layout)
    labels = (truth.roughness.ravel() > 0.4).astype(int)
    weight, target = np.full(x.shape, 1e-3), x.copy()
    start = np.array([[np.log(0.1), roughness_logit(0.6)], [np.log(0.02), roughness_logit(0.3)]])
    values = cluster_step(problem, x, weight, target, labels, start, iterations=8)
    want = [(0.04, 0.3), (0.05, 0.5)]
    for c in range(2):
        if np.any(labels == c):
            assert np.isclose(np.exp(values[c, 0]), want[c][0], rtol=0.1)
            assert abs(roughness_from_logit(values[c, 1]) - want[c][1]) < 0.02

