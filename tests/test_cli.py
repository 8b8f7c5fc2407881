"""The ``svbrdf`` command line, end to end on small synthetic captures."""

import argparse
import json

import numpy as np
import pytest
from PIL import Image

from server.cli import main
from server.command_line import parse_size
from server.export import read_maps
from server.synth import read_capture


@pytest.fixture(scope="module")
def capture_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli") / "capture"
    assert main(["synth", "woven_fabric", "-o", str(folder), "--size", "96x64", "--seed", "3", "--heldout", "2"]) == 0
    return folder


def test_synth_writes_a_capture_folder(capture_dir):
    capture = read_capture(capture_dir)
    assert capture.flash.shape == (64, 96, 3) and len(capture.heldout) == 2
    assert capture.material.is_anisotropic


def test_export_then_read_back_gives_the_ground_truth(capture_dir, tmp_path, capsys):
    assert main(["export", str(capture_dir), "-o", str(tmp_path)]) == 0
    assert "exported" in capsys.readouterr().out
    truth, back = read_capture(capture_dir).material, read_maps(tmp_path)
    for name, values in truth.maps().items():
        np.testing.assert_allclose(getattr(back, name), values, atol=1e-6, err_msg=name)
    assert (tmp_path / "material.gltf").is_file() and (tmp_path / "result.zip").is_file()


def test_render_writes_an_image_under_the_given_light(capture_dir, tmp_path):
    out = tmp_path / "relit.png"
    assert main(["render", str(capture_dir), "-o", str(out), "--light", "0.5,0.2,1"]) == 0
    image = np.asarray(Image.open(out))
    assert image.shape == (64, 96, 3) and image.max() > 0


def test_info_describes_photos_captures_and_results(capture_dir, tmp_path, capsys):
    assert main(["info", str(capture_dir / "flash.jpg")]) == 0
    photo = json.loads(capsys.readouterr().out)
    assert photo["kind"] == "photo" and photo["exif"]["focal_length_35mm"] == pytest.approx(28)
    assert main(["info", str(capture_dir)]) == 0
    assert json.loads(capsys.readouterr().out)["kind"] == "synthetic capture"


def test_demo_runs_end_to_end(tmp_path):
    assert main(["demo", "-o", str(tmp_path), "--size", "64x48", "--family", "paint"]) == 0
    assert (tmp_path / "result" / "preview_relight.png").is_file()
    assert (tmp_path / "capture" / "flash.jpg").is_file()


@pytest.mark.parametrize("argv, message", [
    (["synth", "velvet", "-o", "x"], "unknown material family"),
    (["info", "/definitely/not/here.jpg"], "does not exist"),
    (["render", "/definitely/not/here", "-o", "x.png"], "not a folder of maps"),
])
def test_bad_input_gives_one_line_and_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_garbage_photo_gives_a_clear_message(tmp_path, capsys):
    junk = tmp_path / "photo.jpg"
    junk.write_bytes(b"\xff\xd8\xff\x00 not really a jpeg")
    assert main(["info", str(junk)]) == 2
    assert "photo.jpg" in capsys.readouterr().err


def test_bad_option_values_exit_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["render", "x", "-o", "y.png", "--light", "1,2"])
    assert exit_info.value.code == 2
    assert "three comma-separated numbers" in capsys.readouterr().err


@pytest.mark.parametrize("text, options, size", [
    ("1024x768", {}, (1024, 768)),
    ("64X48", {}, (64, 48)),
    ("1x1", {"minimum": 1}, (1, 1)),
    ("256", {"square": True}, (256, 256)),
    ("48x32", {"minimum": 32, "multiple": 16}, (48, 32)),
])
def test_parse_size_reads_width_by_height(text, options, size):
    assert parse_size(text, **options) == size


@pytest.mark.parametrize("text, options, message", [
    ("1024", {}, "expected WIDTHxHEIGHT"),
    ("10x20x30", {}, "expected WIDTHxHEIGHT"),
    ("wide x high", {}, "expected WIDTHxHEIGHT"),
    ("big", {"square": True}, "expected N or WIDTHxHEIGHT"),
    ("8x64", {}, "at least 16x16"),
    ("0x5", {"minimum": 1}, "at least 1x1"),
    ("40x32", {"multiple": 16}, "multiples of 16"),
])
def test_parse_size_rejects_other_text(text, options, message):
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        parse_size(text, **options)
