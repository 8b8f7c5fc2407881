"""Texture synthesis on the tiny exported models (fast); the real-network runs are in the report."""

import json

import numpy as np
import pytest
from PIL import Image

from server.descriptor import gram_matrices
from server.texsynth import synthesize, tile_preview
from server.texsynth.command import add_arguments, main


@pytest.fixture
def exemplar():
    rows, cols = np.mgrid[0:48, 0:40]
    stripes = 0.5 + 0.4 * np.sin(rows * 0.8)[:, :, None] * np.array([1.0, 0.6, 0.3])
    return (stripes + 0.0 * cols[:, :, None]).astype(np.float32)


def test_synthesis_lowers_the_loss_and_tiles(tiny_models, exemplar):
    calls = []
    image, curve = synthesize(exemplar, size=(32, 48), iterations=8, rng=0, model_dir=tiny_models,
                              progress=lambda i, loss: calls.append(i))
    assert image.shape == (32, 48, 3) and image.dtype == np.float32
    assert 0.0 <= image.min() and image.max() <= 1.0
    assert curve[-1] < 0.5 * curve[0] and len(curve) == len(calls) + 1 and calls[0] == 1
    again, _ = synthesize(exemplar, size=(32, 48), iterations=8, rng=0, model_dir=tiny_models)
    np.testing.assert_array_equal(again, image)
    # periodic descriptor: a shifted copy of the result is as good a texture
    grams = gram_matrices(image, padding="circular", model_dir=tiny_models)
    shifted = gram_matrices(np.roll(image, (16, 16), axis=(0, 1)), padding="circular", model_dir=tiny_models)
    np.testing.assert_allclose(shifted["pool4"], grams["pool4"], rtol=1e-4, atol=1e-6)
    assert tile_preview(image).shape == (64, 96, 3)


def test_synthesis_rejects_bad_arguments(tiny_models, exemplar):
    with pytest.raises(ValueError, match="size must be multiples of 16"):
        synthesize(exemplar, size=40, model_dir=tiny_models)
    with pytest.raises(ValueError, match="exemplar must be an"):
        synthesize(exemplar[:, :, 0], model_dir=tiny_models)
    with pytest.raises(ValueError, match="at least 32"):
        synthesize(exemplar[:16], model_dir=tiny_models)
    with pytest.raises(ValueError, match="float"):
        synthesize((exemplar * 255).astype(np.uint8), model_dir=tiny_models)
    with pytest.raises(ValueError, match="iterations"):
        synthesize(exemplar, iterations=0, model_dir=tiny_models)


def test_command_line(tiny_models, exemplar, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SVBRDF_ONNX_MODELS", str(tiny_models))
    source = tmp_path / "exemplar.png"
    Image.fromarray(np.round(exemplar * 255).astype(np.uint8)).save(source)
    out = tmp_path / "out" / "texture.png"
    assert main([str(source), "-o", str(out), "--size", "48x32", "--iterations", "3", "--preview"]) == 0
    with Image.open(out) as written, Image.open(tmp_path / "out" / "texture_tiled.png") as tiled:
        assert written.size == (48, 32) and tiled.size == (96, 64)
    assert len(json.loads((tmp_path / "out" / "texture_loss.json").read_text())["loss"]) >= 2
    assert "tileable texture" in capsys.readouterr().out
    assert main([str(tmp_path / "missing.png"), "-o", str(out)]) == 2
    assert "texture-synth:" in capsys.readouterr().err
    parser = add_arguments(__import__("argparse").ArgumentParser())
    with pytest.raises(SystemExit):
        parser.parse_args([str(source), "-o", str(out), "--size", "50"])
