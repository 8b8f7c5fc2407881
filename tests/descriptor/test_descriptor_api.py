"""The numpy API over the sessions (on the tiny exported models)."""

import subprocess
import sys

import numpy as np
import pytest

from server import descriptor
from server.descriptor import get_session, gram_layers, gram_loss_grad, gram_matrices, lpips_distance, model_info


def test_import_is_cheap():
    code = ("import sys, server.descriptor, server.texsynth; "
            "print(any(m in sys.modules for m in ('onnxruntime', 'onnx', 'scipy')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_public_api_is_declared():
    assert set(descriptor.__all__) <= set(dir(descriptor))
    assert "gram_loss_grad" in descriptor.__all__


def test_gram_and_loss_grad_round_trip(tiny_models):
    rng = np.random.default_rng(0)
    tiles = rng.random((3, 32, 48, 3), dtype=np.float32)
    layers = gram_layers(model_dir=tiny_models)
    assert layers == ["relu1_1", "pool1", "pool2", "pool3", "pool4"]
    grams = gram_matrices(tiles, model_dir=tiny_models)
    assert [grams[n].shape for n in layers] == [(3, 4, 4), (3, 4, 4), (3, 6, 6), (3, 8, 8), (3, 8, 8)]
    for padding in ("zero", "circular"):
        own = gram_matrices(tiles, padding=padding, model_dir=tiny_models)
        loss, grad = gram_loss_grad(tiles, own, padding=padding, model_dir=tiny_models)
        assert loss.shape == (3,) and grad.shape == tiles.shape and np.abs(loss).max() < 1e-6
    loss, grad = gram_loss_grad(tiles[0], {n: g[1] for n, g in grams.items()}, model_dir=tiny_models,
                                layer_weights={"pool4": 2.0})
    assert loss.shape == (1,) and loss[0] > 0 and grad.shape == tiles[0].shape
    weighted, _ = gram_loss_grad(tiles[0], {n: g[1] for n, g in grams.items()}, model_dir=tiny_models,
                                 layer_weights=[1, 1, 1, 1, 2])
    np.testing.assert_allclose(weighted, loss, rtol=1e-6)


def test_sessions_are_cached(tiny_models):
    first = get_session("gram_zero", model_dir=tiny_models, threads=1)
    assert get_session("gram_zero", model_dir=tiny_models, threads=1) is first
    assert get_session("gram_zero", model_dir=tiny_models, threads=2) is not first
    assert first.get_providers()[-1] == "CPUExecutionProvider"
    assert get_session("lpips_vgg", model_dir=tiny_models, provider="cpu").get_providers() == ["CPUExecutionProvider"]


def test_lpips_distance(tiny_models):
    rng = np.random.default_rng(1)
    a = rng.random((32, 32, 3), dtype=np.float32)
    assert lpips_distance(a, a, model_dir=tiny_models) == pytest.approx(0.0, abs=1e-6)
    assert lpips_distance(a, a[::-1], model_dir=tiny_models) > 0
    assert lpips_distance(a[None], a[None], model_dir=tiny_models).shape == (1,)


def test_bad_arguments(tiny_models, tmp_path):
    grams = gram_matrices(np.zeros((1, 32, 32, 3), np.float32), model_dir=tiny_models)
    with pytest.raises(ValueError, match="tiles must be"):
        gram_matrices(np.zeros((32, 32)), model_dir=tiny_models)
    with pytest.raises(ValueError, match="multiples of 16"):
        gram_matrices(np.zeros((1, 40, 32, 3)), model_dir=tiny_models)
    with pytest.raises(ValueError, match="padding"):
        gram_matrices(np.zeros((1, 32, 32, 3)), padding="wrap", model_dir=tiny_models)
    with pytest.raises(ValueError, match="targets must have exactly the layers"):
        gram_loss_grad(np.zeros((1, 32, 32, 3)), {"pool1": grams["pool1"]}, model_dir=tiny_models)
    with pytest.raises(ValueError, match=r"targets\['pool2'\] must be"):
        gram_loss_grad(np.zeros((2, 32, 32, 3)), {**grams, "pool2": np.zeros((3, 6, 6))}, model_dir=tiny_models)
    with pytest.raises(ValueError, match="layer_weights must give 5"):
        gram_loss_grad(np.zeros((1, 32, 32, 3)), grams, layer_weights=[1, 2], model_dir=tiny_models)
    with pytest.raises(ValueError, match="unknown layers"):
        gram_loss_grad(np.zeros((1, 32, 32, 3)), grams, layer_weights={"relu9": 1}, model_dir=tiny_models)
    with pytest.raises(ValueError, match="same shape"):
        lpips_distance(np.zeros((32, 32, 3)), np.zeros((48, 32, 3)), model_dir=tiny_models)
    with pytest.raises(ValueError, match="name must be one of"):
        get_session("vgg", model_dir=tiny_models)
    with pytest.raises(ValueError, match="threads"):
        get_session("gram_zero", model_dir=tiny_models, threads=0)
    with pytest.raises(ValueError, match="provider"):
        get_session("gram_zero", model_dir=tiny_models, provider="tpu")
    with pytest.raises(FileNotFoundError, match="svbrdf export-models"):
        model_info(model_dir=tmp_path)
