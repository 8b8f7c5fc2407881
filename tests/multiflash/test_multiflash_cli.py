"""``svbrdf multiflash`` end to end on a small synthetic hand-held capture, and its bad input."""

import json

import pytest

from server.cli import main
from server.synth import MATERIALS, on_table, synth_handheld, write_handheld


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    scene = on_table(MATERIALS["leather"]((64, 64), rng=0, feature_px=6.0), scale=4, rng=0)
    capture = synth_handheld(scene, n_photos=3, rng=2, sample_size_m=0.6, photo_size=(320, 240), guide=False,
                             n_heldout=0)
    folder = tmp_path_factory.mktemp("shots")
    write_handheld(capture, folder, geometry=False)
    return folder


def test_a_folder_of_flash_photos_to_maps_coverage_and_report(shots, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["multiflash", str(shots), "-o", str(out), "--size", "192", "--focal35", "26"]) == 0
    line = capsys.readouterr().out
    assert "maps from 3 photos" in line and "texels seen by 2+ photos" in line
    for name in ("diffuse.png", "normal.png", "roughness.png", "specular.png", "material.glb", "confidence.png",
                 "coverage.png", "photo_share.png", "svbrdf.json"):
        assert (out / name).is_file(), name
    text = (out / "svbrdf.json").read_text()
    manifest = json.loads(text)
    assert str(shots) not in text and str(tmp_path) not in text           # file names only, no folders
    assert [p["name"] for p in manifest["capture"]["flash"]] == ["00.jpg", "01.jpg", "02.jpg"]
    registration = manifest["method"]["registration"]
    assert [p["name"] for p in registration["photos"]] == ["00.jpg", "01.jpg", "02.jpg"]
    assert all(0 <= p["viewing_angle_deg"] < 50 for p in registration["photos"])
    assert registration["photos"][1]["reprojection_rms_px"] < 1.5
    assert manifest["method"]["coverage"]["seen_by_at_least"]["1"] > 0.9
    assert len(manifest["method"]["fit"]["exposures"]) == 3


def test_one_photo_is_refused_in_one_line(shots, tmp_path, capsys):
    assert main(["multiflash", str(shots / "00.jpg"), "-o", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]           # after the progress bar
    assert "takes 2 to 12 flash photos" in error and error.startswith("svbrdf multiflash:")


def test_inconsistent_geometry_is_refused_in_one_line(shots, tmp_path, capsys):
    document = {"sample_size_m": 0.1, "rectified": False,
                "photos": [{"file": "00.jpg", "camera_m": [0, 0, 0.3], "light_m": [0, 0, 0.3]},
                           {"file": "01.jpg", "camera_m": [0, 0, -0.3], "light_m": [0, 0, 0.3]},
                           {"file": "02.jpg", "camera_m": [0, 0.1, 0.3], "light_m": [0, 0.1, 0.3]}]}
    geometry = tmp_path / "capture.json"
    geometry.write_text(json.dumps(document))
    assert main(["multiflash", str(shots), "--geometry", str(geometry), "-o", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert "photos[1] 'camera_m'" in error and "below the sample plane" in error
    assert not (tmp_path / "out").exists()
