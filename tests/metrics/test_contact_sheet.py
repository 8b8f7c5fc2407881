"""tools/contact_sheet.py on result folders written by server.export (tiny maps)."""

import re

import numpy as np
from PIL import Image

from server.export import export_result
from server.material import SVBRDF


def _result(folder, *, overlay):
    rng = np.random.default_rng(0)
    svbrdf = SVBRDF(diffuse=rng.uniform(0.1, 0.6, (32, 32, 3)).astype(np.float32),
                    specular=np.full((32, 32, 3), 0.04, np.float32), roughness=np.full((32, 32), 0.4, np.float32))
    extra = {"overlay": rng.uniform(0, 1, (32, 66, 3)).astype(np.float32)} if overlay else None
    method = {"name": "oneshot", "warnings": [{"code": "weak_highlight", "severity": "warning", "message": "m"}]}
    export_result(svbrdf, folder, photo=svbrdf.diffuse, formats=("png8",), zip=False, extra_images=extra,
                  manifest_extra={"method": method, "timings": {"checks_s": 1.0, "fit_s": 40.0, "export_s": 1.0}})
    return folder


def test_rows_stack_with_captions(contact_sheet, tmp_path):
    first = _result(tmp_path / "first", overlay=True)
    second = _result(tmp_path / "second", overlay=False)
    # the exporter records its own export time, so the total is 41 s and a little
    assert re.fullmatch(r"first  \|  oneshot  \|  4\d s  \|  warnings: weak_highlight", contact_sheet.caption(first))
    rows = [contact_sheet.result_row(f, row_height=64) for f in (first, second)]
    assert all(r.height == 64 + contact_sheet.CAPTION_PX + contact_sheet.GAP_PX for r in rows)
    assert contact_sheet.main([str(tmp_path / "sheet.png"), str(first), str(second), "--row-height", "64"]) == 0
    with Image.open(tmp_path / "sheet.png") as sheet:
        assert sheet.size == (max(r.width for r in rows), sum(r.height for r in rows))


def test_a_folder_that_is_not_a_result_is_a_clear_error(contact_sheet, tmp_path, capsys):
    assert contact_sheet.main([str(tmp_path / "sheet.png"), str(tmp_path)]) == 2
    assert "is not a result folder: missing svbrdf.json" in capsys.readouterr().err
    assert not (tmp_path / "sheet.png").exists()
