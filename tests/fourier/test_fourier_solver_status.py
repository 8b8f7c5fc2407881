"""The solver's convergence (settled texels, plain-words status), its prior restriction, the new samples
and the benchmark's trivial answers and stage split."""

import numpy as np
import pytest
import scipy.sparse as sp

from server import lm
from server.fourier import SAMPLES, default_rig, sample_points, simulate_measurements, solve
from server.fourier import _lm, model
from server.fourier.bench import round_trip, stage_split, trivial_answers
from server.material import SVBRDF


@pytest.fixture(scope="module")
def rig():
    return default_rig()


@pytest.fixture(scope="module")
def dots(rig):
    truth = SAMPLES["glossy_dots"]((16, 16), rng=2)
    return truth, simulate_measurements(truth, rig, sample_points(truth.shape, 0.0125), rng=1)


def test_the_default_budget_converges(rig, dots):
    _, meas = dots
    res = solve(meas, rig, coarse_size=8)
    assert res.info["status"] == 0 and res.info["message"] == "converged"
    last = res.info["levels"][-1]["stages"][-1]
    assert last["status"] == "converged" and last["unsettled"] == 0
    assert last["active"][0] == 256 and last["active"][-1] < 256       # texels froze as they settled


def test_a_short_budget_says_how_far_it_got(rig, dots):
    _, meas = dots
    res = solve(meas, rig, coarse_size=8, stages=((4, 1),), final_stages=((None, 1),))
    assert res.info["status"] == 1
    message = res.info["message"]
    assert message.startswith("stopped at the iteration budget, change below ") and "texels" in message
    assert "iteration limit" not in message


def test_the_intermediate_budget_decides_nothing(rig):
    """A 32 x 32 mix from 8 x 8 (levels 8, 16, 32): the intermediate level's budget (``fine_stages``, 60)
    leaves a few of its 256 texels unsettled (110 iterations settle them all), and four times the budget
    gives the same finest maps: the finest level settles them."""
    truth = SAMPLES["mix"]((32, 32), rng=1)
    meas = simulate_measurements(truth, rig, sample_points(truth.shape, 0.05), rng=1, read_noise=2.5e-4,
                                 shot_noise=2.5e-5)
    res = solve(meas, rig, coarse_size=8)
    more = solve(meas, rig, coarse_size=8, fine_stages=((None, 240),))
    middle, longer = res.info["levels"][1], more.info["levels"][1]
    assert middle["shape"] == [16, 16] and middle["stages"][-1]["unsettled"] <= 5
    assert longer["stages"][-1]["status"] == "converged"
    assert res.info["status"] == more.info["status"] == 0
    for name in ("diffuse", "specular", "roughness", "normal"):
        a, b = getattr(res.svbrdf, name), getattr(more.svbrdf, name)
        assert np.sqrt(np.mean((a - b) ** 2)) < 2e-3, name
    assert np.sqrt(np.mean((res.svbrdf.diffuse - truth.diffuse) ** 2)) < 0.07


def test_restricted_prior_keeps_the_cost_of_the_active_blocks():
    """Rows on the kept blocks with the others folded into the targets: R_A x_A - b' == (R x - b) on those rows."""
    rng = np.random.default_rng(0)
    count, npar = 6, 2
    matrix = sp.random(15, count * npar, density=0.3, random_state=1, format="csr")
    target = rng.normal(size=15)
    x = rng.normal(size=(count, npar))
    keep = np.array([True, False, True, True, False, False])
    columns, shifted = _lm._restricted_prior(matrix.tocsc(), target, x, keep, npar)
    full = matrix @ x.ravel() - target
    rows = np.flatnonzero(np.diff(matrix[:, np.repeat(keep, npar)].tocsr().indptr) > 0)
    np.testing.assert_allclose(columns @ x[keep].ravel() - shifted, full[rows])


def test_damping_carries_over_between_calls():
    """Two per-block calls of 2 iterations, the second starting from the first's damping, equal one call of 4."""
    t = np.array([[1.0, -2.0], [0.5, 3.0], [2.0, 1.0]])

    def residuals(x, jacobian):
        e = np.concatenate([x - t, 0.3 * (x - t) ** 2], axis=1)
        jac = np.concatenate([np.broadcast_to(np.eye(2), (3, 2, 2)), 0.6 * (x - t)[:, :, None] * np.eye(2)], axis=1)
        yield slice(None), e, jac if jacobian else None

    x0 = np.zeros((3, 2))
    once = lm.levenberg_marquardt(residuals, x0, damping="per_block", max_iter=4, tol=0.0)
    first = lm.levenberg_marquardt(residuals, x0, damping="per_block", max_iter=2, tol=0.0)
    second = lm.levenberg_marquardt(residuals, first.x, damping="per_block", damping0=first.damping, max_iter=2,
                                    tol=0.0)
    np.testing.assert_allclose(second.x, once.x)
    np.testing.assert_allclose(second.damping, once.damping)
    with pytest.raises(ValueError, match="damping0"):
        lm.levenberg_marquardt(residuals, x0, damping="global", damping0=np.ones(3))


def test_prepared_take_selects_texels(rig):
    prep = model.prepare(rig, sample_points((2, 3), 0.05), np.array([[0.0, 0.0], [4.0, 0.0]]))
    u = np.tile([0.5, 0.4, 0.3, 0.04, 0.04, 0.04, 0.3, 0.05, -0.02, 0.0], (2, 1))
    idx = np.array([4, 1])
    np.testing.assert_allclose(model.predict(prep.take(idx), u), model.predict(prep, u, index=idx))


@pytest.mark.parametrize("name", ["metal_stripe", "glossy_dots"])
def test_new_samples(name):
    m = SAMPLES[name]((64, 48), rng=3)
    assert m.shape == (64, 48) and m.model == "ggx"
    metal = m.specular.mean(-1) > 0.3
    assert 0.02 < metal.mean() < 0.4                                   # the stripe or the steel dots
    base = m.specular.mean(-1) < 0.0401
    assert base.mean() > 0.5 and np.allclose(m.specular[base], 0.04)       # a dielectric base of F0 0.04
    slopes = np.hypot(m.normal[..., 0], m.normal[..., 1]) / m.normal[..., 2]
    assert 0.06 < np.sqrt(np.mean(slopes[base] ** 2)) < 0.25            # bumpy


def test_trivial_answers_and_stage_split(tmp_path):
    est = SVBRDF.constant((4, 4), diffuse=(0.5, 0.4, 0.3), specular=0.04, roughness=0.3)
    est = est.replace(normal=np.broadcast_to(np.array([0.6, 0.0, 0.8], np.float32), (4, 4, 3)).copy())
    answers = trivial_answers(est)
    assert np.all(answers["flat_normals"].normal[..., 2] == 1)
    assert np.allclose(answers["homogeneous"].normal, [0.6, 0.0, 0.8], atol=1e-6)
    report = round_trip(size=16, simulate_size=8, sample="metal_stripe", out=tmp_path)
    names = [name for name, _ in report["stages"]]
    assert names[0] == "prepare" and names[-3:] == ["covariance and confidence", "export", "total solve"]
    assert "level 16x16: LM" in names and "level 16x16: restarts" in names
    assert "| stage | wall (s) |" in (tmp_path / "bench.md").read_text()
    assert set(report["figures"]["trivial"]) == {"flat_normals", "homogeneous"}
    assert stage_split(report["solve"]) == [row for row in report["stages"] if row[0] != "export"]


def test_bench_command_prints_the_stage_split(tmp_path, capsys):
    from server import cli

    out = tmp_path / "bench"
    assert cli.main(["rig", "bench", "-o", str(out), "--size", "16", "--simulate-size", "8",
                     "--sample", "glossy_dots"]) == 0
    printed = capsys.readouterr().out
    assert "s CPU (load" in printed and "  prepare: " in printed and "  level 16x16: LM: " in printed
    assert (out / "bench.md").is_file()
