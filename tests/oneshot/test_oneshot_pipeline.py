"""The one-shot method through server.reconstruct and the ``svbrdf oneshot`` command, and on the real network."""

import json

import cv2
import numpy as np

from server.capture import Capture, Photo
from server.cli import main
from server.export import read_maps
from server.methods import METHODS
from server.reconstruct import reconstruct


def _capture(photo, camera):
    """The Capture a photo method gets: one flash photo (an array or a Photo) and its camera."""
    return Capture(photo if isinstance(photo, Photo) else Photo.from_array(photo), camera=camera)


FAST = {"tile": 32, "n_tiles": 5, "levels": 1, "iterations": 3, "working_side": 96}


def _write_linear_png(path, image):
    codes = np.round(np.clip(image, 0, 1) * 65535).astype(np.uint16)
    cv2.imwrite(str(path), codes[..., ::-1])
    return path


def test_registered_as_a_tile_method():
    spec = METHODS["oneshot"]
    assert spec.module == "server.oneshot.method" and spec.kind == "tile" and spec.photos.guide == "unused"


def test_reconstruct_writes_the_tile_the_expansion_and_the_overlay(synthetic_capture, tiny_models, tmp_path,
                                                                   monkeypatch):
    monkeypatch.setenv("SVBRDF_ONNX_MODELS", str(tiny_models))
    photo, camera, _ = synthetic_capture
    stages = []
    result, written = reconstruct("oneshot", Photo.from_array(photo), output=tmp_path / "out", focal_35mm=36.0,
                                  options=dict(FAST, expand=(64, 64)),
                                  progress=lambda stage, fraction, **d: stages.append(stage))
    assert {"overlay.png", "svbrdf.json", "result.zip", "expanded/diffuse.png", "material.gltf"} <= set(written)
    manifest = json.loads((tmp_path / "out" / "svbrdf.json").read_text())
    assert manifest["tileable"] is True and manifest["method"]["name"] == "oneshot"
    assert len(manifest["method"]["loss_curve"]) == manifest["method"]["iterations"] + 1
    assert manifest["extras"]["expanded"]["folder"] == "expanded"
    gltf = json.loads((tmp_path / "out" / "material.gltf").read_text())
    assert {s["wrapS"] for s in gltf["samplers"]} == {10497}            # REPEAT: the tile is seamless
    assert read_maps(tmp_path / "out" / "expanded").shape == (64, 64)
    assert read_maps(tmp_path / "out").shape == (32, 32)
    assert {"checks", "setup", "fit", "export", "done"} <= set(stages)


def test_command_line_end_to_end(synthetic_capture, tiny_models, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SVBRDF_ONNX_MODELS", str(tiny_models))
    photo, _, _ = synthetic_capture
    path = _write_linear_png(tmp_path / "flash.png", photo)
    status = main(["oneshot", str(path), "-o", str(tmp_path / "out"), "--linear", "--tile", "32", "--levels", "1",
                   "--iterations", "2", "--tiles", "5", "--working-side", "96", "--model", "blinn_phong",
                   "--expand", "48x40", "--no-progress", "--focal35", "40"])
    out = capsys.readouterr().out
    assert status == 0, out
    assert "oneshot: 32 x 32 tile from 5 photo tiles" in out
    manifest = json.loads((tmp_path / "out" / "svbrdf.json").read_text())
    assert manifest["method"]["settings"]["model"] == "blinn_phong" and manifest["model"] == "ggx"
    assert read_maps(tmp_path / "out" / "expanded").shape == (40, 48)


def test_command_line_bad_input_is_one_line(tiny_models, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SVBRDF_ONNX_MODELS", str(tiny_models))
    flat = np.full((128, 128, 3), 0.4, np.float32) * (0.9 + 0.1 * np.random.default_rng(0).random((128, 128, 1)))
    path = _write_linear_png(tmp_path / "flat.png", flat)
    assert main(["oneshot", str(path), "-o", str(tmp_path / "out"), "--linear", "--no-progress"]) == 2
    assert "no flash highlight" in capsys.readouterr().err
    assert main(["oneshot", str(tmp_path / "missing.png"), "-o", str(tmp_path / "out")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["oneshot", str(path), "-o", str(tmp_path / "out"), "--prior", "-1"]) == 2
    assert "option 'prior_weight': -1.0 is less than the minimum of 0" in capsys.readouterr().err


def test_short_fit_with_the_real_network(real_photo, real_models):
    from server.oneshot import fit

    photo, camera = real_photo
    result = fit(_capture(photo, camera), tile=32, n_tiles=4, levels=1, iterations=6, working_side=128,
                 model_dir=real_models)
    curve = result.info["loss_curve"]
    assert curve[-1] < 0.8 * curve[0]
    assert result.svbrdf.shape == (32, 32) and np.all(np.isfinite(result.svbrdf.normal))
    assert result.info["highlight"]["contrast"] > 0.25
