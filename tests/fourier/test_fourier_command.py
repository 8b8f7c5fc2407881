"""``svbrdf rig simulate`` / ``solve``: end to end on a tiny sample, and one-line errors."""

import json

from server import cli


def test_simulate_then_solve(tmp_path, capsys):
    data = tmp_path / "data" / "mix.npz"
    assert cli.main(["rig", "simulate", str(data), "--size", "16", "--truth", str(tmp_path / "truth")]) == 0
    assert data.is_file() and (data.parent / "rig.json").is_file() and (tmp_path / "truth" / "diffuse.png").is_file()
    assert cli.main(["rig", "solve", str(data), "-o", str(tmp_path / "result")]) == 0
    manifest = json.loads((tmp_path / "result" / "svbrdf.json").read_text())
    assert manifest["method"]["name"] == "fourier"
    assert manifest["conventions"]["albedo_scale"]["calibrated"] is True and "scale" not in manifest
    assert "metres" in manifest["conventions"]["units"]
    assert (tmp_path / "result" / "confidence.png").is_file() and (tmp_path / "result" / "result.zip").is_file()
    assert "solved in" in capsys.readouterr().out


def test_bad_input_is_one_line(tmp_path, capsys):
    assert cli.main(["rig", "solve", str(tmp_path / "missing.npz"), "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "Traceback" not in err and not (tmp_path / "r").exists()
    assert cli.main(["rig", "simulate", str(tmp_path / "x.npz"), "--sample", "velvet"]) == 2
    assert "unknown sample" in capsys.readouterr().err
