"""The generic block-sparse Levenberg-Marquardt of server.lm: assembly, convergence, loss, damping, errors."""

import numpy as np
import pytest
import scipy.sparse as sp

from server import lm


def _chain_prior(count, p, weight):
    """Rows ``weight (x_i - x_{i+1})`` for every parameter between consecutive blocks."""
    rows = (count - 1) * p
    r = np.arange(rows)
    i, k = np.divmod(r, p)
    data = np.concatenate([np.full(rows, weight), np.full(rows, -weight)])
    return sp.csr_matrix((data, (np.concatenate([r, r]), np.concatenate([i * p + k, (i + 1) * p + k]))),
                         shape=(rows, count * p))


def _exp_model(a, y):
    """Blocks of 2 parameters, residuals ``a_j exp(x_0 + x_1 t_j) - y_j``, split into two pieces per call."""

    def residuals(x, jacobian):
        for cols in (slice(0, 3), slice(3, None)):
            t = np.linspace(-1, 1, a.shape[1])[cols]
            model = a[:, cols] * np.exp(x[:, :1] + x[:, 1:] * t)
            jac = np.stack([model, model * t], axis=-1) if jacobian else None
            yield np.arange(len(x)), model - y[:, cols], jac

    return residuals


def _energy(residuals, x, prior, target, loss, scale):
    cost = lm.normal_equations(residuals, x, loss=loss, loss_scale=scale, jacobian=False)[0].sum()
    r = prior @ x.ravel() - target
    return cost + 0.5 * r @ r


@pytest.mark.parametrize("loss", lm.LOSSES)
def test_gradient_matches_finite_differences(loss):
    rng = np.random.default_rng(0)
    count, m = 5, 7
    a, y = rng.uniform(0.5, 2.0, (count, m)), rng.normal(0, 2.0, (count, m))
    residuals = _exp_model(a, y)
    prior = _chain_prior(count, 2, 0.7)
    target = rng.normal(size=prior.shape[0])
    x = rng.normal(0, 0.3, (count, 2))
    _, hess, grad = lm.normal_equations(residuals, x, loss=loss, loss_scale=1.5)
    grad = grad + (prior.T @ (prior @ x.ravel() - target)).reshape(count, 2)
    step = 1e-6
    numeric = np.zeros_like(x)
    for i in range(count):
        for k in range(2):
            d = np.zeros_like(x)
            d[i, k] = step
            numeric[i, k] = (_energy(residuals, x + d, prior, target, loss, 1.5)
                             - _energy(residuals, x - d, prior, target, loss, 1.5)) / (2 * step)
    assert np.allclose(grad, numeric, rtol=1e-6, atol=1e-6)
    # the Gauss-Newton blocks are J^T W J, assembled across the pieces
    e = np.concatenate([piece[1] for piece in residuals(x, False)], axis=1)
    jac = np.concatenate([piece[2] for piece in residuals(x, True)], axis=1)
    w = np.ones_like(e) if loss == "linear" else 1.0 / (1.0 + e * e / 1.5 ** 2)
    assert np.allclose(hess, np.einsum("nmp,nm,nmq->npq", jac, w, jac))


def _rosenbrock(x, jacobian):
    """Per block (a, b): residuals 10 (b - a^2) and 1 - a; minimum 0 at (1, 1)."""
    a, b = x[:, 0], x[:, 1]
    e = np.stack([10 * (b - a * a), 1 - a], axis=1)
    jac = None
    if jacobian:
        jac = np.zeros((len(x), 2, 2))
        jac[:, 0, 0], jac[:, 0, 1], jac[:, 1, 0] = -20 * a, 10.0, -1.0
    yield slice(None), e, jac


@pytest.mark.parametrize("damping", lm.DAMPING)
def test_rosenbrock_blocks_coupled_by_a_prior_reach_the_optimum(damping):
    count = 40
    rng = np.random.default_rng(1)
    x0 = np.column_stack([rng.uniform(-1.5, -0.8, count), rng.uniform(0.5, 1.5, count)])
    res = lm.levenberg_marquardt(_rosenbrock, x0, prior=_chain_prior(count, 2, 0.1), damping=damping,
                                 max_iter=200, tol=1e-14, cg_maxiter=200, cg_rtol=1e-10)
    assert np.allclose(res.x, 1.0, atol=1e-5)
    assert res.cost[-1] < 1e-10 and all(b <= a for a, b in zip(res.cost, res.cost[1:]))
    assert res.status in (0, 2) and res.message == lm.STATUS_MESSAGES[res.status]
    assert res.iterations >= 1 and len(res.cg_iterations) >= res.iterations


def test_per_block_damping_lets_each_block_keep_its_own_factor():
    # half the blocks start at the optimum of a quadratic, half far out on the Rosenbrock valley
    count = 20
    x0 = np.where(np.arange(count)[:, None] < count // 2, [[1.0, 1.0]], [[-1.2, 1.0]])
    per_block = lm.levenberg_marquardt(_rosenbrock, x0, damping="per_block", max_iter=3, tol=0.0)
    glob = lm.levenberg_marquardt(_rosenbrock, x0, damping="global", max_iter=3, tol=0.0)
    assert per_block.damping.shape == (count,) and np.isscalar(glob.damping)
    easy, hard = per_block.damping[: count // 2], per_block.damping[count // 2:]
    assert not np.allclose(easy, hard)                  # the blocks were judged one by one
    assert np.array_equal(per_block.x[: count // 2], x0[: count // 2])
    assert per_block.accepted > glob.accepted           # counted per block
    cost, _, _ = lm.normal_equations(_rosenbrock, per_block.x, jacobian=False)
    np.testing.assert_allclose(per_block.data_cost, cost, rtol=1e-12)   # tracked at the solution
    assert glob.data_cost is None


def test_cauchy_loss_downweights_outliers():
    rng = np.random.default_rng(2)
    count, m, truth = 30, 25, 0.5
    obs = truth + 0.1 * rng.standard_normal((count, m))
    obs[:, :4] += 20.0                                   # four gross outliers per block

    def residuals(x, jacobian):
        yield slice(None), (x - obs) / 0.1, np.full((count, m, 1), 10.0) if jacobian else None

    x0 = np.zeros((count, 1))
    plain = lm.levenberg_marquardt(residuals, x0, max_iter=50, tol=1e-12)
    robust = lm.levenberg_marquardt(residuals, x0, loss="cauchy", loss_scale=2.5, max_iter=50, tol=1e-12)
    assert np.all(np.abs(plain.x - truth) > 2.0)         # least squares follows the outliers
    assert np.all(np.abs(robust.x - truth) < 0.1)


def test_covariance_is_the_inverse_of_own_data_and_pointwise_priors():
    rng = np.random.default_rng(3)
    count, m, p = 4, 9, 3
    jac = rng.normal(size=(count, m, p))
    jac[:, :, 2] = 0.0                                   # a parameter no data or prior constrains
    y = rng.normal(size=(count, m))

    def residuals(x, jacobian):
        yield slice(None), np.einsum("nmp,np->nm", jac, x) - y, jac if jacobian else None

    point = sp.csr_matrix((np.full(count, 2.0), (np.arange(count), np.arange(count) * p)), shape=(count, count * p))
    prior = sp.vstack([point, _chain_prior(count, p, 5.0)])
    x = lm.levenberg_marquardt(residuals, np.zeros((count, p)), prior=prior, max_iter=10,
                               cg_rtol=1e-12, cg_maxiter=100).x
    cov, chi2, cost = lm.block_covariance(residuals, x, prior=prior)
    for i in range(count):
        a = jac[i, :, :2].T @ jac[i, :, :2]
        a[0, 0] += 4.0                                   # the pointwise row; the chain rows are left out
        dof = m - 2
        expected = max(1.0, 2 * cost[i] / dof)
        assert chi2[i] == pytest.approx(expected)
        assert np.allclose(cov[i, :2, :2], expected * np.linalg.inv(a), rtol=1e-6)
        assert np.all(cov[i, 2] == 0) and np.all(cov[i, :, 2] == 0)
    res = lm.levenberg_marquardt(residuals, x, prior=prior, max_iter=1, covariance=True)
    assert np.allclose(res.covariance, lm.block_covariance(residuals, res.x, prior=prior)[0])


def test_prior_shares_add_up_to_the_prior_cost():
    rng = np.random.default_rng(4)
    count, p = 6, 2
    prior = sp.vstack([sp.identity(count * p), _chain_prior(count, p, 1.3)])
    target = rng.normal(size=prior.shape[0])
    system = lm.PriorSystem(prior, target, (count, p))
    x = rng.normal(size=(count, p))
    r = prior @ x.ravel() - target
    assert system.local_cost(x).sum() == pytest.approx(0.5 * r @ r)
    assert np.allclose(system.unary_blocks, np.eye(p))


def _linear(x, jacobian):
    yield slice(None), x - 1.0, np.broadcast_to(np.eye(x.shape[1]), x.shape + (x.shape[1],)) if jacobian else None


@pytest.mark.parametrize("kwargs, match", [
    ({"x0": np.zeros(3)}, "x0 must be a non-empty"),
    ({"x0": np.zeros((0, 2))}, "x0 must be a non-empty"),
    ({"loss": "huber"}, "loss must be one of"),
    ({"damping": "local"}, "damping must be one of"),
    ({"loss_scale": 0.0}, "loss_scale must be positive"),
    ({"damping0": -1.0}, "damping0 must be positive"),
    ({"cg_rtol": np.nan}, "cg_rtol must be positive"),
    ({"tol": -1e-3}, "tol must be non-negative"),
    ({"max_iter": 0}, "max_iter must be at least 1"),
    ({"max_retries": 0}, "max_retries must be at least 1"),
    ({"cg_maxiter": 0}, "cg_maxiter must be at least 1"),
    ({"prior": sp.identity(5)}, "prior must have 6 columns"),
    ({"prior": sp.identity(6), "prior_target": np.zeros(5)}, "prior_target must have 6 entries"),
    ({"prior": lm.PriorSystem(None, None, (2, 3))}, "prior is for blocks"),
])
def test_bad_arguments(kwargs, match):
    kwargs = {"x0": np.zeros((3, 2)), **kwargs}
    with pytest.raises(ValueError, match=match):
        lm.levenberg_marquardt(_linear, **kwargs)
