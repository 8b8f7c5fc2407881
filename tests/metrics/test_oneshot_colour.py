"""tools/oneshot_colour.py on hand-made one-shot result folders (a tile, its manifest, the photo it explains)."""

import json
import sys

import cv2
import numpy as np
import pytest

from server.export import export_result
from server.material import SVBRDF, Camera, PointLight, render
from server.metrics import tile_to_shape

SIDE, TILE = 64, 16
OFFSET = (0.05, -0.03)
INTENSITY = 1.3


def _tile():
    rng = np.random.default_rng(1)
    return SVBRDF(diffuse=rng.uniform(0.2, 0.6, (TILE, TILE, 3)), specular=np.full((TILE, TILE, 3), 0.04),
                  roughness=rng.uniform(0.3, 0.6, (TILE, TILE)))


def _result(root, name, *, tint=(1.0, 1.0, 1.0), method_extra=None):
    """A photo made by the tile under the fitted flash (times ``tint``), and a result folder of that tile."""
    camera = Camera.from_focal_35mm(SIDE, SIDE, 43.46)
    tile = _tile()
    eye = np.array([OFFSET[0], OFFSET[1], camera.distance], np.float32)
    image = render(tile_to_shape(tile, (SIDE, SIDE)), camera.surface_points(), eye, PointLight(tuple(eye), INTENSITY))
    image = np.clip(image * np.asarray(tint), 0.0, 1.0)
    photo = root / f"{name}.png"
    cv2.imwrite(str(photo), np.round(image[..., ::-1] * 65535).astype(np.uint16))
    method = {"name": "oneshot", "tiles": [{"row": 16, "col": 16}, {"row": 32, "col": 0}, {"row": 0, "col": 48}],
              "tile_size": TILE, "working_size": [SIDE, SIDE], "working_scale": 1.0,
              "highlight": {"row": 30.0, "col": 33.0, "world_offset": list(OFFSET)}, "light_intensity": INTENSITY,
              "levels": [{"data_end": 0.2}, {"data_end": 0.0312}], **(method_extra or {})}
    export_result(tile, root / "out" / name, photo=image, camera=camera, formats=("png16", "exr"), zip=False,
                  manifest_extra={"method": method, "timings": {"fit_s": 41.25}})
    return photo


def test_delta_e2000_of_known_colours():
    from server.metrics import delta_e2000

    assert delta_e2000([0.2, 0.3, 0.4], [0.2, 0.3, 0.4]) == 0.0
    # sRGB white against black is 100 L* units apart; ΔE2000 of that pair is 100
    assert delta_e2000([1.0, 1.0, 1.0], [0.0, 0.0, 0.0]) == pytest.approx(100.0, abs=0.01)
    assert delta_e2000([2.0, 2.0, 2.0], [1.0, 1.0, 1.0]) == pytest.approx(0.0, abs=1e-9)  # clipped


def test_manifest_figures_reads_what_is_there_and_none_else(oneshot_colour):
    manifest = {"method": {"levels": [{"data_end": 0.5}, {"data_end": 0.04}],
                           "tile_choice": {"tile": 96, "working_side": 328, "reason": "..."},
                           "specular_choice": {"mode": "rgb", "reason": "..."},
                           "colour_check": {"delta_e2000": 1.7}}, "timings": {"fit_s": 30.0}}
    assert oneshot_colour.manifest_figures(manifest) == {"fit_s": 30.0, "data_end": 0.04, "tile": 96,
                                                         "working_side": 328, "specular": "rgb", "delta_e2000": 1.7}
    manifest["method"]["timings"] = {"fit_s": 28.0}
    assert oneshot_colour.manifest_figures(manifest)["fit_s"] == 28.0
    assert oneshot_colour.manifest_figures({}) == {"fit_s": None, "data_end": None, "tile": None,
                                                   "working_side": None, "specular": None, "delta_e2000": None}


def test_table_and_sheet_from_the_command_line(oneshot_colour, tmp_path, capsys):
    _result(tmp_path, "a")
    _result(tmp_path, "b", method_extra={"colour_check": {"delta_e2000": 2.5}, "specular_choice": {"mode": "rgb"},
                                         "tile_choice": {"tile": 16, "working_side": 64}})
    (tmp_path / "c.png").write_bytes((tmp_path / "a.png").read_bytes())      # a photo without a result
    sheet = tmp_path / "sheet.png"
    assert oneshot_colour.main([str(tmp_path / "out"), "--photos", str(tmp_path), "--sheet", str(sheet)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "| photo | wall s (fit) | final data loss | tile px | working side px | specular | ΔE2000 |"
    rows = {line.split(" | ")[0][2:]: line.strip("| ").split(" | ") for line in lines[2:]}
    assert rows["a"][1:7] == ["41.2", "0.0312", "-", "-", "-", "-"]
    assert rows["b"][3:7] == ["16", "64", "rgb", "2.5"]
    assert rows["c"][1] == "no result"
    assert sheet.is_file()


def test_the_command_line_it_runs(oneshot_colour, tmp_path):
    command = oneshot_colour.oneshot_command(tmp_path / "p.png", tmp_path / "o", quick=True)
    assert command[:4] == [sys.executable, "-m", "server.cli", "oneshot"]
    assert command[4:] == [str(tmp_path / "p.png"), "--linear", "--focal35", "43.46", "-o", str(tmp_path / "o"),
                           "--no-progress", "--quick"]
    assert [p.name for p in oneshot_colour.photos()][:2] == ["IMG_20180104_210434.png", "IMG_20180104_230238.png"]
    assert json.dumps(oneshot_colour.FOCAL_35MM) == "43.46"
