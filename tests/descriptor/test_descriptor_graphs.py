"""The hand-written adjoint against finite differences, and Gram invariances, on a tiny network.

Finite differences run in float64 through ``onnx.reference`` (onnxruntime's CPU
provider has no float64 Conv); the float32 onnxruntime graphs, built by the
same builder, are compared with the float64 results.
"""

import numpy as np
import onnxruntime
import pytest
from onnx.reference import ReferenceEvaluator

from server.descriptor import DEFAULT_LAYERS, build_gram, build_gram_loss_grad, build_lpips

CHANNELS = {"relu1_1": 4, "pool1": 4, "pool2": 6, "pool3": 8, "pool4": 8}


def _ort(model):
    options = onnxruntime.SessionOptions()
    options.log_severity_level = 3
    return onnxruntime.InferenceSession(model.SerializeToString(), options, providers=["CPUExecutionProvider"])


def _feeds(tiles, targets, weights):
    return {"tiles": tiles, "layer_weights": weights, **{f"target_{n}": targets[n] for n in DEFAULT_LAYERS}}


def _relative_fd_errors(run, x, grad, rng, *, step, directions=3):
    errors = []
    for _ in range(directions):
        v = rng.standard_normal(x.shape)
        fd = (run(x + step * v).sum() - run(x - step * v).sum()) / (2 * step)
        analytic = float((grad * v).sum())
        errors.append(abs(fd - analytic) / abs(analytic))
    return errors


@pytest.mark.parametrize("padding", ["zero", "circular"])
def test_adjoint_matches_finite_differences(tiny_weights, padding):
    rng = np.random.default_rng(0)
    gram = ReferenceEvaluator(build_gram(tiny_weights, padding=padding, dtype=np.float64))
    loss_grad = ReferenceEvaluator(build_gram_loss_grad(tiny_weights, padding=padding, dtype=np.float64))
    x = rng.random((2, 3, 32, 32))
    targets = dict(zip(DEFAULT_LAYERS, gram.run(None, {"tiles": rng.random((2, 3, 32, 32))})))
    weights = np.array([1.0, 0.5, 2.0, 1.5, 3.0])
    feeds = _feeds(x, targets, weights)
    loss, grad = loss_grad.run(None, feeds)
    assert loss.shape == (2,) and grad.shape == x.shape

    def run(tiles):
        return loss_grad.run(["loss"], {**feeds, "tiles": tiles})[0]

    errors = _relative_fd_errors(run, x, grad, rng, step=1e-8)
    assert max(errors) < 1e-3, errors

    # the float32 onnxruntime graph from the same builder agrees with the float64 reference
    ort = _ort(build_gram_loss_grad(tiny_weights, padding=padding))
    loss32, grad32 = ort.run(None, {k: v.astype(np.float32) for k, v in feeds.items()})
    np.testing.assert_allclose(loss32, loss, rtol=1e-4)
    assert np.abs(grad32 - grad).max() < 1e-4 * np.abs(grad).max()


def test_loss_is_the_weighted_gram_distance(tiny_weights):
    rng = np.random.default_rng(1)
    gram = _ort(build_gram(tiny_weights))
    loss_grad = _ort(build_gram_loss_grad(tiny_weights))
    x = rng.random((3, 3, 32, 32), dtype=np.float32)
    own = dict(zip(DEFAULT_LAYERS, gram.run(None, {"tiles": x})))
    other = dict(zip(DEFAULT_LAYERS, gram.run(None, {"tiles": x[::-1].copy()})))
    weights = np.array([1.0, 2.0, 3.0, 4.0, 5.0], np.float32)
    loss, grad = loss_grad.run(None, _feeds(x, own, weights))
    assert np.abs(loss).max() < 1e-6 and np.abs(grad).max() < 1e-6
    loss, _ = loss_grad.run(None, _feeds(x, other, weights))
    expected = sum(w * ((own[n] - other[n]) ** 2).sum(axis=(1, 2)) / CHANNELS[n] ** 2
                   for w, n in zip(weights, DEFAULT_LAYERS))
    np.testing.assert_allclose(loss, expected, rtol=1e-4)
    # one target for all tiles broadcasts
    shared = {n: own[n][:1] for n in DEFAULT_LAYERS}
    loss, _ = loss_grad.run(None, _feeds(x, shared, weights))
    assert loss[0] < 1e-6 and loss[1] > 0


def test_gram_matches_its_definition(tiny_weights):
    rng = np.random.default_rng(2)
    model = build_gram(tiny_weights, layers=("relu1_1",), dtype=np.float64)
    x = rng.random((1, 3, 16, 16))
    (gram,) = ReferenceEvaluator(model).run(None, {"tiles": x})
    normalised = (x - np.reshape(tiny_weights.mean, (1, 3, 1, 1))) / np.reshape(tiny_weights.std, (1, 3, 1, 1))
    padded = np.pad(normalised, ((0, 0), (0, 0), (1, 1), (1, 1)))
    kernel, bias = tiny_weights.kernels[0].astype(np.float64), tiny_weights.biases[0]
    windows = np.lib.stride_tricks.sliding_window_view(padded[0], (3, 3), axis=(1, 2))  # (3, 16, 16, 3, 3)
    features = np.maximum(np.einsum("ihwab,oiab->ohw", windows, kernel) + bias[:, None, None], 0).reshape(4, -1)
    np.testing.assert_allclose(gram[0], features @ features.T / features.shape[1], rtol=1e-10)


def test_circular_gram_is_shift_invariant(tiny_weights):
    rng = np.random.default_rng(3)
    session = _ort(build_gram(tiny_weights, padding="circular"))
    x = rng.random((1, 3, 64, 48), dtype=np.float32)
    base = session.run(None, {"tiles": x})
    # a shift by multiples of 16 commutes with every pooling: all layers are invariant
    shifted = session.run(None, {"tiles": np.roll(x, (16, -32), axis=(2, 3))})
    for name, g0, g1 in zip(DEFAULT_LAYERS, base, shifted):
        np.testing.assert_allclose(g1, g0, rtol=2e-5, atol=1e-6 * np.abs(g0).max(), err_msg=name)
    # relu1_1 (before any pooling) is invariant to any shift
    odd = session.run(None, {"tiles": np.roll(x, (5, 3), axis=(2, 3))})
    np.testing.assert_allclose(odd[0], base[0], rtol=2e-5, atol=1e-6 * np.abs(base[0]).max())
    # with zero padding the borders break the invariance (the test can fail)
    zero = _ort(build_gram(tiny_weights, padding="zero"))
    g0 = zero.run(None, {"tiles": x})[0]
    g1 = zero.run(None, {"tiles": np.roll(x, (16, -32), axis=(2, 3))})[0]
    assert np.abs(g1 - g0).max() > 1e-3 * np.abs(g0).max()


def test_graphs_take_any_batch_and_tile_size(tiny_weights):
    session = _ort(build_gram_loss_grad(tiny_weights, padding="circular"))
    for n, rows, cols in [(1, 16, 16), (4, 48, 80)]:
        x = np.random.default_rng(n).random((n, 3, rows, cols), dtype=np.float32)
        targets = {f"target_{name}": np.zeros((1, c, c), np.float32) for name, c in CHANNELS.items()}
        loss, grad = session.run(None, {"tiles": x, "layer_weights": np.ones(5, np.float32), **targets})
        assert loss.shape == (n,) and grad.shape == x.shape


def test_lpips_graph(tiny_weights):
    session = _ort(build_lpips(tiny_weights))
    rng = np.random.default_rng(4)
    a = rng.random((2, 3, 32, 32), dtype=np.float32)
    b = np.clip(a + 0.2 * rng.standard_normal(a.shape), 0, 1).astype(np.float32)
    same = session.run(None, {"image0": a, "image1": a})[0]
    diff = session.run(None, {"image0": a, "image1": b})[0]
    back = session.run(None, {"image0": b, "image1": a})[0]
    assert same.shape == (2,) and np.abs(same).max() < 1e-6
    assert (diff > 1e-3).all()
    np.testing.assert_allclose(back, diff, rtol=1e-5)


def test_builder_rejects_bad_options(tiny_weights):
    with pytest.raises(ValueError, match="unknown vgg16 layers"):
        build_gram(tiny_weights, layers=("relu9_1",))
    with pytest.raises(ValueError, match="padding"):
        build_gram(tiny_weights, padding="reflect")
    with pytest.raises(ValueError, match="must not repeat"):
        build_gram_loss_grad(tiny_weights, layers=("pool1", "pool1"))
    with pytest.raises(ValueError, match="LPIPS needs"):
        build_lpips(type(tiny_weights).random("vgg16", widths=(2, 2, 2, 2, 2), rng=0))
