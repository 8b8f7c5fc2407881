"""``svbrdf twoshot``: the command line end to end, on a synthetic pair and on the real towel pair."""

import json

import numpy as np
import pytest

from server import cli
from server.export import read_maps
from server.material import Camera
from server.synth import MATERIALS, synth_capture, write_capture

QUICK = ["--tile", "64", "--initial-iterations", "3", "--final-iterations", "2", "--no-progress"]


@pytest.fixture(scope="module")
def pair_folder(tmp_path_factory):
    shape = (384, 512)                                       # the smallest pair the capture checks accept
    material = MATERIALS["bumpy_plastic"](shape, rng=4, feature_px=16.0)
    capture = synth_capture(material, camera=Camera.from_focal_35mm(shape[1], shape[0]), rng=4, n_heldout=0)
    folder = tmp_path_factory.mktemp("pair")
    write_capture(capture, folder)
    return folder


def test_cli_writes_the_result_folder(pair_folder, tmp_path, capsys):
    out = tmp_path / "result"
    status = cli.main(["twoshot", str(pair_folder / "flash.jpg"), str(pair_folder / "noflash.jpg"), "-o", str(out),
                       "--working-side", "256", "--exr", *QUICK])
    printed = capsys.readouterr().out
    assert status == 0 and "maps written to" in printed
    for name in ("diffuse.png", "normal.png", "anisotropy.png", "confidence.png", "confidence.exr",
                 "material.gltf", "material.glb", "preview_relight.png", "result.zip", "master_tile/diffuse.png"):
        assert (out / name).is_file(), name
    maps = read_maps(out)
    assert maps.shape == (384, 512)                          # the photo's size, though fitted at 192 x 256
    text = (out / "svbrdf.json").read_text()
    manifest = json.loads(text)
    # file names only: neither the input's folder nor the result's reaches the manifest
    assert str(pair_folder) not in text and str(tmp_path) not in text
    assert [p["name"] for p in manifest["capture"]["flash"]] == ["flash.jpg"]
    assert manifest["capture"]["guide"]["name"] == "noflash.jpg"
    method = manifest["method"]
    assert method["name"] == "twoshot" and method["tiling"]["working_shape"] == [192, 256]
    assert "final_fit_s" in manifest["timings"] and "confidence" in manifest["extras"]
    assert "master_tile" in manifest["extras"]


def test_cli_bad_input_is_one_line(tmp_path, capsys, pair_folder):
    status = cli.main(["twoshot", str(tmp_path / "missing.jpg"), str(pair_folder / "noflash.jpg"), "-o",
                       str(tmp_path / "out")])
    assert status == cli.EXIT_BAD_INPUT and "does not exist" in capsys.readouterr().err
    status = cli.main(["twoshot", str(pair_folder / "flash.jpg"), str(pair_folder / "noflash.jpg"), "-o",
                       str(tmp_path / "out"), "--tile", "8", "--no-progress"])
    assert status == cli.EXIT_BAD_INPUT and "tile" in capsys.readouterr().err


def test_real_towel_pair_runs_end_to_end(tmp_path, real_data):
    folder = real_data / "flash_pair_towel"
    out = tmp_path / "towel"
    status = cli.main(["twoshot", str(folder / "point.jpg"), str(folder / "ambient.jpg"), "-o", str(out),
                       "--working-side", "320", *QUICK])
    assert status == 0
    maps = read_maps(out)
    assert maps.shape == (600, 800)
    assert np.all(np.isfinite(maps.diffuse)) and maps.diffuse[..., 1].mean() > maps.diffuse[..., 2].mean()  # green
    assert (out / "preview_relight.png").is_file()
